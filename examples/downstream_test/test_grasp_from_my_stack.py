"""What another robot stack's test looks like: our graph runs under /robot1, each node its
own process (as `ros2 run` would start them), and the stack grasps the bottle through the
Grasp action, checking the result against the simulator's ground truth."""

import pytest
from ar601m_grasp_interfaces.action import Grasp
from ar601m_grasp_interfaces.srv import ResetScene

from ar601m_grasp.testing import GraphOptions

NAMESPACE = '/robot1'
TIMEOUT = 60.0  # a reset and the first view of it [s]
GOAL_TIMEOUT = 120.0  # one grasp: a bound on hanging, not an expectation [s]
# The physics lets a held object slip now and then (6 % in the bench): a second goal sees a
# new cloud.
GOALS = 2
MIN_LIFT = 0.10  # OBJECTS.md [m]


@pytest.fixture(scope='module')
def graph_options() -> GraphOptions:
    """The kit's grasp_graph starts our graph like this."""
    return GraphOptions(mode='processes', namespace=NAMESPACE)


def test_my_stack_grasps_the_bottle_through_the_action_under_robot1(grasp_graph):
    assert f'{NAMESPACE}/grasp' in grasp_graph.action_names()
    assert f'{NAMESPACE}/reset_scene' in grasp_graph.service_names()
    client = grasp_graph.client  # a GraspClient in /robot1
    messages = []
    for _ in range(GOALS):
        reset = client.reset(ResetScene.Request(object='bottle'), timeout=TIMEOUT)
        client.wait_for_view(reset, timeout=TIMEOUT)
        outcome = client.grasp(Grasp.Goal(mode=Grasp.Goal.MODE_BEST, lift=True),
                               timeout=GOAL_TIMEOUT)
        truth = client.ground_truth(timeout=TIMEOUT)
        messages.append(outcome.result.message)
        if outcome.result.success:
            assert truth.lifted and truth.lift_height >= MIN_LIFT, truth
            return
    pytest.fail(f'{GOALS} goals failed: {messages}')
