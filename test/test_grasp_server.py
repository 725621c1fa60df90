"""The grasp_server node: the Grasp action through the other nodes, and its faults.

A node that is not running, a region with no handle, an object out of reach and a cancel
mid-motion, all nodes in this process (``graph.start_in_process``, with the parameters of an
unwatched run: the sim as fast as the CPU allows); every goal must end, with a clear message,
within its timeouts. The grasps that succeed (the five objects, both run modes) are in
test_grasp_end_to_end.
"""

import threading
import time

import numpy as np
import pytest
from conftest import spin_until
from test_grasp_end_to_end import check_ended_cleanly

pytest.importorskip('ar601m_grasp_interfaces')

import rclpy  # noqa: E402
from action_msgs.msg import GoalStatus  # noqa: E402
from ar601m_grasp_interfaces.action import Grasp  # noqa: E402
from ar601m_grasp_interfaces.srv import ResetScene  # noqa: E402
from geometry_msgs.msg import Point  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from ar601m_grasp.errors import GraspError  # noqa: E402
from ar601m_grasp.paths import config_path  # noqa: E402
from ar601m_grasp.pipeline import HandleSelection, PipelineConfig  # noqa: E402
from ar601m_grasp.ros.conversions import (  # noqa: E402
    pick_joint_positions,
    point_to_array,
)
from ar601m_grasp.ros.graph import UNWATCHED_PARAMETERS, start_in_process  # noqa: E402
from ar601m_grasp.ros.grasp_client import (  # noqa: E402
    GraspClient,
    GraspOutcome,
    wait_future,
    wait_until,
)
from ar601m_grasp.ros.grasp_server_node import (  # noqa: E402
    GraspServerConfig,
    GraspServerNode,
    selection_of,
)
from ar601m_grasp.ros.parameters import load_yaml_config  # noqa: E402

pytestmark = pytest.mark.slow

FAR = np.array([0.68, 0.25])  # a bottle position beyond the arm's reach, base_link [m]
STARTUP = 30.0  # all nodes up and the first cloud detected [s]
# Goals of the cancel test: one that ends before the arm moves (no plan) is sent again.
CANCEL_TRIES = 3
GRASP_TIMEOUT = 120.0  # one whole goal, a bound on hanging [s]
HELD_STILL_WAIT = 1.0  # wall time the cancelled arm must stay where it stopped [s]


# --- no ROS -----------------------------------------------------------------------------------

def test_the_parameter_file_holds_the_defaults():
    assert load_yaml_config(config_path('grasp_server.yaml'), 'grasp_server',
                            GraspServerConfig) == GraspServerConfig()


def test_the_server_runs_the_sequence_with_the_pipelines_own_config():
    # One config: the sequence's parameters are PipelineConfig itself, not a restatement.
    assert GraspServerConfig().sequence == PipelineConfig()


def test_a_goal_selects_its_handle_as_the_in_process_sequence_does():
    assert selection_of(Grasp.Goal(mode=Grasp.Goal.MODE_BEST)) == HandleSelection()
    assert selection_of(Grasp.Goal(mode=Grasp.Goal.MODE_INDEX, handle_index=2)) == \
        HandleSelection(index=2)
    region = selection_of(Grasp.Goal(mode=Grasp.Goal.MODE_REGION,
                                     region_center=Point(x=0.3, y=-0.2, z=0.0),
                                     region_radius=0.04))
    assert region == HandleSelection(point=(0.3, -0.2, 0.0), radius=0.04)
    with pytest.raises(GraspError, match='goal mode 7 is unknown'):
        selection_of(Grasp.Goal(mode=7))


def _send(executor, client_node, goal: Grasp.Goal, *, timeout: float = GRASP_TIMEOUT):
    """Send a goal, spinning ``executor`` here; (status, result, feedbacks, seconds from
    sending to the result)."""
    action = ActionClient(client_node, Grasp, 'grasp')
    handle = answer = None
    try:
        assert spin_until(executor, action.server_is_ready, 10.0), 'grasp action missing'
        feedbacks: list = []
        started = time.monotonic()
        sent = action.send_goal_async(goal, feedback_callback=lambda m: feedbacks.append(
            m.feedback))
        assert spin_until(executor, sent.done, 10.0)
        handle = sent.result()
        assert handle.accepted
        answer = handle.get_result_async()
        assert spin_until(executor, answer.done, timeout), 'the grasp did not end (hangs?)'
        seconds = time.monotonic() - started
        return answer.result().status, answer.result().result, feedbacks, seconds
    finally:
        if answer is not None and not answer.done():  # a failed test leaves no goal running
            handle.cancel_goal_async()
            spin_until(executor, answer.done, 10.0)
        action.destroy()


def test_a_node_not_running_fails_the_goal_naming_the_missing_service(ros_context,
                                                                     ros_executor):
    # Only grasp_server is up (this test runs before the graph below is built).
    wait = 0.5
    server = GraspServerNode(context=ros_context, parameter_overrides=[
        Parameter('server_wait', value=wait)])
    client = rclpy.create_node('grasp_lonely_client', context=ros_context)
    ros_executor.add_node(server)
    ros_executor.add_node(client)
    status, result, feedbacks, seconds = _send(ros_executor, client, Grasp.Goal(),
                                               timeout=10.0)
    assert status == GoalStatus.STATUS_ABORTED
    assert not result.success
    assert result.failed_stage == 'perceive'
    assert 'detect_handles' in result.message and 'not available' in result.message
    assert wait <= seconds < wait + 3.0
    assert [f.stage for f in feedbacks][:1] in (['perceive'], [])
    assert [t.stage for t in result.timings] == ['perceive']
    assert not result.timings[0].success


@pytest.fixture(scope='module')
def graph():
    """(client, state): every node of the graph in this process, and a client whose node
    keeps the latest joint state in ``state['joints']``."""
    with start_in_process(parameters=UNWATCHED_PARAMETERS) as running:
        node = rclpy.create_node('grasp_test_client', context=running.context)
        state: dict = {}
        node.create_subscription(JointState, 'joint_states',
                                 lambda m: state.__setitem__('joints', m), 10)
        running.add_node(node)
        client = GraspClient(node)
        client.wait_for_servers(STARTUP)
        yield client, state
        client.destroy()


def _reset(client: GraspClient, request: ResetScene.Request | None = None) -> None:
    """The bottle at its default pose (or ``request``'s), the arm home; then wait until the
    detector has a cloud of that scene."""
    reset = client.reset(request or ResetScene.Request(object='bottle'), timeout=STARTUP)
    client.wait_for_view(reset, timeout=STARTUP)


def _print_timings(what: str, outcome: GraspOutcome) -> None:
    result = outcome.result
    print(f'{what}: {result.message}; {outcome.seconds:.1f} s; ' + '; '.join(
        f'{t.stage} {t.seconds:.2f} s ({t.message})' for t in result.timings))


def _arm(state, names) -> np.ndarray:
    return pick_joint_positions(state['joints'], names)


def test_a_region_with_no_handle_fails_at_select(graph):
    client, _ = graph
    _reset(client)
    goal = Grasp.Goal(mode=Grasp.Goal.MODE_REGION, region_center=Point(x=0.6, y=0.25, z=0.0),
                      region_radius=0.05)
    outcome = client.grasp(goal, timeout=GRASP_TIMEOUT)
    result = outcome.result
    assert outcome.status == GoalStatus.STATUS_ABORTED
    assert (result.success, result.failed_stage) == (False, 'select'), result.message
    assert 'no handle centre within 0.050 m' in result.message
    assert [t.stage for t in result.timings] == ['perceive', 'select']
    assert result.timings[0].success and not result.timings[1].success


def test_an_object_out_of_reach_fails_at_target_or_plan(graph):
    client, _ = graph
    # The far left corner of the table: 0.6 m from the right shoulder, which reaches ~0.5 m.
    _reset(client, ResetScene.Request(object='bottle', use_pose=True, x=FAR[0], y=FAR[1]))
    outcome = client.grasp(Grasp.Goal(lift=True), timeout=GRASP_TIMEOUT)
    _print_timings('far', outcome)
    check_ended_cleanly(outcome)
    result = outcome.result
    assert outcome.status == GoalStatus.STATUS_ABORTED
    assert result.failed_stage in ('target', 'plan'), result.message
    assert np.linalg.norm(point_to_array(result.handle.center)[:2] - FAR) < 0.05


def test_cancel_during_the_arm_motion_stops_the_arm(graph, robot_model):
    client, state = graph
    arm = robot_model.arm_joint_names

    def moving(feedbacks) -> bool:
        return any(f.stage == 'approach' for f in feedbacks) and \
            'joints' in state and np.abs(_arm(state, arm)).max() > 0.05

    # The arm must move to be stopped: a goal that ends before it does (the planner is
    # randomised and sometimes finds no plan) is sent again.
    for _ in range(CANCEL_TRIES):
        _reset(client)
        outcome = client.grasp(Grasp.Goal(lift=True), timeout=GRASP_TIMEOUT,
                               cancel_when=moving)
        _print_timings('cancel', outcome)
        check_ended_cleanly(outcome)
        if outcome.status == GoalStatus.STATUS_CANCELED:
            break
    result = outcome.result
    assert outcome.status == GoalStatus.STATUS_CANCELED, result.message
    assert (result.success, result.failed_stage) == (False, 'approach'), result.message
    assert 'canceled' in result.message
    before = _arm(state, arm)
    time.sleep(HELD_STILL_WAIT)
    after = _arm(state, arm)
    assert np.abs(after - before).max() < 0.01, (before, after)


def test_goals_sent_at_once_from_several_threads_get_one_acceptance(graph):
    # The busy check and the taking of the grasp are one step: of goals sent at the same
    # moment exactly one is accepted, the others are rejected (none runs on a changed scene).
    client, _ = graph
    _reset(client)
    node = client.node
    senders = [ActionClient(node, Grasp, 'grasp') for _ in range(4)]
    try:
        for sender in senders:
            wait_until(sender.server_is_ready, STARTUP, 'the grasp action')
        start = threading.Barrier(len(senders))
        handles: list = [None] * len(senders)

        def send(k: int) -> None:
            start.wait()
            # No lift: the accepted goal ends soon after its fingers close.
            handles[k] = wait_future(senders[k].send_goal_async(Grasp.Goal(lift=False)),
                                     STARTUP, 'the goal response')

        threads = [threading.Thread(target=send, args=(k,)) for k in range(len(senders))]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(STARTUP)
        accepted = [h for h in handles if h is not None and h.accepted]
        assert len(accepted) == 1, [h.accepted if h else None for h in handles]
        assert sum(h is not None and not h.accepted for h in handles) == len(senders) - 1
        result = wait_future(accepted[0].get_result_async(), GRASP_TIMEOUT, 'the result')
        assert result.result.failed_stage in ('', 'approach', 'close'), result.result.message
        # Once it has ended, the next goal is accepted again.
        again = wait_future(senders[0].send_goal_async(Grasp.Goal(lift=False)), STARTUP,
                            'the goal response')
        assert again.accepted
        wait_future(again.get_result_async(), GRASP_TIMEOUT, 'the result')
    finally:
        for sender in senders:
            sender.destroy()
