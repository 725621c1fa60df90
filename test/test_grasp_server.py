"""The grasp_server node: the Grasp action through the other nodes, and its faults.

A node that is not running, a region with no handle, a cancel mid-motion and a real grasp of
the bottle at its default pose, all nodes in this process (as ``graph.run_in_process`` runs
them); every goal must end, with a clear message, within its timeouts.
"""

import time

import numpy as np
import pytest
from conftest import spin_until

pytest.importorskip('ar601m_grasp_interfaces')

import rclpy  # noqa: E402
from action_msgs.msg import GoalStatus  # noqa: E402
from ar601m_grasp_interfaces.action import Grasp  # noqa: E402
from ar601m_grasp_interfaces.msg import Handle as HandleMsg  # noqa: E402
from ar601m_grasp_interfaces.msg import HandleArray  # noqa: E402
from ar601m_grasp_interfaces.srv import ResetScene  # noqa: E402
from geometry_msgs.msg import Point  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from ar601m_grasp.paths import config_path  # noqa: E402
from ar601m_grasp.ros.conversions import (  # noqa: E402
    JointTrajectoryArrays,
    msg_to_trajectory,
    pick_joint_positions,
    point_to_array,
    time_to_seconds,
)
from ar601m_grasp.ros.graph import NODES, NodeSpec, create_nodes, params_arguments  # noqa: E402
from ar601m_grasp.ros.grasp_goal import (  # noqa: E402
    STAGES,
    GraspServerConfig,
    GraspStageError,
    choose_handle,
    split_at_goal,
)
from ar601m_grasp.ros.grasp_server_node import GraspServerNode  # noqa: E402
from ar601m_grasp.ros.parameters import load_yaml_config  # noqa: E402

pytestmark = pytest.mark.slow

GRASP_SERVER = NodeSpec('grasp_server', 'ar601m_grasp.ros.grasp_server_node', 'GraspServerNode',
                        'grasp_server.yaml')
SPECS = (*[s for s in NODES if s.name != GRASP_SERVER.name], GRASP_SERVER)
FAR = np.array([0.68, 0.25])  # a bottle position beyond the arm's reach, base_link [m]
STARTUP = 30.0  # all nodes up and the first cloud detected [s]
# Goals per test: the planner is randomised (a plan fails now and then, see the report), and
# the physics lets the bottle slip past 0.02 m in about one grasp in eight.
CANCEL_TRIES = 3
GRASP_TRIES = 2
GRASP_TIMEOUT = 120.0  # one whole goal, a bound on hanging [s]


# --- no ROS -----------------------------------------------------------------------------------

def test_the_parameter_file_holds_the_defaults():
    assert load_yaml_config(config_path('grasp_server.yaml'), 'grasp_server',
                            GraspServerConfig) == GraspServerConfig()


def _handle(x: float, y: float, z: float) -> HandleMsg:
    return HandleMsg(center=Point(x=x, y=y, z=z))


def test_choose_handle_by_mode():
    handles = [_handle(0.3, -0.2, 0.0), _handle(0.5, 0.1, 0.0)]
    assert choose_handle(Grasp.Goal(mode=Grasp.Goal.MODE_BEST), handles)[0] == 0
    assert choose_handle(Grasp.Goal(mode=Grasp.Goal.MODE_INDEX, handle_index=1), handles)[0] == 1
    region = Grasp.Goal(mode=Grasp.Goal.MODE_REGION, region_center=Point(x=0.48, y=0.1),
                        region_radius=0.05)
    assert choose_handle(region, handles)[0] == 1
    with pytest.raises(GraspStageError, match='handle_index 2 asked, but 2 handle'):
        choose_handle(Grasp.Goal(mode=Grasp.Goal.MODE_INDEX, handle_index=2), handles)
    region.region_radius = 0.01
    with pytest.raises(GraspStageError, match='no handle centre within 0.010 m') as caught:
        choose_handle(region, handles)
    assert caught.value.stage == 'select'
    with pytest.raises(GraspStageError, match='no handle was detected'):
        choose_handle(Grasp.Goal(), [])


def test_split_at_goal_cuts_where_the_plan_rests_at_the_grasp():
    rng = np.random.default_rng(0)
    positions = np.cumsum(rng.normal(size=(9, 2)), axis=0)
    positions[5] = positions[4]  # at rest at the grasp: two equal samples
    trajectory = JointTrajectoryArrays(('a', 'b'), np.arange(9) * 0.5, positions)
    approach, lift = split_at_goal(trajectory, ['b', 'a'], positions[4][::-1])
    np.testing.assert_array_equal(approach.positions, positions[:5])
    np.testing.assert_array_equal(approach.times, trajectory.times[:5])
    assert lift is not None
    np.testing.assert_array_equal(lift.positions, positions[4:])
    assert lift.times[0] == 0.0 and lift.times[-1] == pytest.approx(2.0)
    approach, lift = split_at_goal(trajectory, ['a', 'b'], positions[-1])
    assert lift is None and approach.times.size == 9
    with pytest.raises(GraspStageError, match='no sample of the plan equals its goal_state'):
        split_at_goal(trajectory, ['a', 'b'], positions[4] + 0.1)


# --- ROS --------------------------------------------------------------------------------------

def _send(executor, client_node, goal: Grasp.Goal, *, timeout: float = GRASP_TIMEOUT,
          cancel_when=None):
    """Send a goal; optionally cancel it when ``cancel_when(feedbacks)`` turns true.

    Returns (status, result, feedbacks, seconds from sending to the result).
    """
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
        if cancel_when is not None:
            assert spin_until(executor, lambda: cancel_when(feedbacks) or answer.done(),
                              timeout), [f.stage for f in feedbacks]
            if not answer.done():
                handle.cancel_goal_async()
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
    """(executor, client node) with every node of the graph and grasp_server in-process."""
    context = Context()
    rclpy.init(args=params_arguments(SPECS), context=context)
    executor = MultiThreadedExecutor(num_threads=6, context=context)
    nodes = create_nodes(context, SPECS)
    client = rclpy.create_node('grasp_test_client', context=context)
    state: dict = {}
    client.create_subscription(JointState, 'joint_states',
                               lambda m: state.__setitem__('joints', m), 10)
    client.create_subscription(HandleArray, 'handles',
                               lambda m: state.__setitem__('handles', m), 10)
    try:
        for node in [*nodes, client]:
            executor.add_node(node)
        yield executor, client, state
    finally:
        for node in [*nodes, client]:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def _reset(executor, client, state, request: ResetScene.Request | None = None) -> None:
    """The bottle at its default pose (or ``request``'s), the arm home; then wait for a cloud
    of that scene."""
    reset = client.create_client(ResetScene, 'reset_scene')
    try:
        assert spin_until(executor, reset.service_is_ready, STARTUP)
        future = reset.call_async(request or ResetScene.Request(object='bottle'))
        assert spin_until(executor, future.done, STARTUP)
        assert future.result().success, future.result().message
    finally:
        client.destroy_client(reset)
    # The detector keeps the latest cloud: wait until it has detected one rendered after the
    # reset (the handles carry their cloud's stamp).
    after = client.get_clock().now().nanoseconds * 1e-9

    def fresh() -> bool:
        return 'handles' in state and time_to_seconds(state['handles'].header.stamp) > after

    assert spin_until(executor, fresh, STARTUP), 'no cloud detected after the reset'
    assert spin_until(executor, lambda: 'joints' in state, STARTUP)


def _print_timings(what: str, result, seconds: float) -> None:
    print(f'{what}: {result.message}; {seconds:.1f} s; ' + '; '.join(
        f'{t.stage} {t.seconds:.2f} s ({t.message})' for t in result.timings))


def _arm(state, names) -> np.ndarray:
    return pick_joint_positions(state['joints'], names)


def test_a_region_with_no_handle_fails_at_select(graph):
    executor, client, state = graph
    _reset(executor, client, state)
    goal = Grasp.Goal(mode=Grasp.Goal.MODE_REGION, region_center=Point(x=0.6, y=0.25, z=0.0),
                      region_radius=0.05)
    status, result, _, _ = _send(executor, client, goal)
    assert status == GoalStatus.STATUS_ABORTED
    assert (result.success, result.failed_stage) == (False, 'select'), result.message
    assert 'no handle centre within 0.050 m' in result.message
    assert [t.stage for t in result.timings] == ['perceive', 'select']
    assert result.timings[0].success and not result.timings[1].success


def test_an_object_out_of_reach_fails_at_target_or_plan(graph):
    executor, client, state = graph
    # The far left corner of the table: 0.6 m from the right shoulder, which reaches ~0.5 m.
    _reset(executor, client, state, ResetScene.Request(object='bottle', use_pose=True,
                                                       x=FAR[0], y=FAR[1]))
    status, result, _, _ = _send(executor, client, Grasp.Goal(lift=True))
    _print_timings('far', result, 0.0)
    _check_ended_cleanly(status, result)
    assert status == GoalStatus.STATUS_ABORTED
    assert result.failed_stage in ('target', 'plan'), result.message
    assert np.linalg.norm(point_to_array(result.handle.center)[:2] - FAR) < 0.05


def _check_ended_cleanly(status, result) -> None:
    """Every outcome: one stage failed (named), or all succeeded; timings in stage order."""
    stages = [t.stage for t in result.timings]
    assert stages == list(STAGES[:len(stages)]), stages
    if result.success:
        assert status == GoalStatus.STATUS_SUCCEEDED and result.failed_stage == ''
        assert all(t.success for t in result.timings)
    else:
        assert result.failed_stage == stages[-1] and not result.timings[-1].success
        assert result.message.startswith(f'{result.failed_stage}: ')
        assert all(t.success for t in result.timings[:-1])


def test_cancel_during_the_arm_motion_stops_the_arm(graph, robot_model):
    executor, client, state = graph
    arm = robot_model.arm_joint_names

    def moving(feedbacks) -> bool:
        return any(f.stage == 'approach' for f in feedbacks) and \
            'joints' in state and np.abs(_arm(state, arm)).max() > 0.05

    # The arm must move to be stopped: a goal that ends before it does (the planner is
    # randomised and sometimes finds no plan) is sent again.
    for _ in range(CANCEL_TRIES):
        _reset(executor, client, state)
        status, result, _, seconds = _send(executor, client, Grasp.Goal(lift=True),
                                           cancel_when=moving)
        _print_timings('cancel', result, seconds)
        _check_ended_cleanly(status, result)
        if status == GoalStatus.STATUS_CANCELED:
            break
    assert status == GoalStatus.STATUS_CANCELED, result.message
    assert (result.success, result.failed_stage) == (False, 'approach'), result.message
    assert 'canceled' in result.message
    before = _arm(state, arm)
    spin_until(executor, lambda: False, 1.0)
    after = _arm(state, arm)
    assert np.abs(after - before).max() < 0.01, (before, after)


def test_the_bottle_at_its_default_pose_is_grasped_through_all_nodes(graph):
    executor, client, state = graph
    outcomes = []
    for _ in range(GRASP_TRIES):
        _reset(executor, client, state)
        status, result, feedbacks, seconds = _send(executor, client, Grasp.Goal(lift=True))
        _print_timings('grasp', result, seconds)
        _check_ended_cleanly(status, result)
        outcomes.append(result.message)
        if result.success:
            break
    assert result.success, outcomes
    assert result.handle.kind == HandleMsg.KIND_CYLINDER
    trajectory = msg_to_trajectory(result.arm_trajectory)
    assert trajectory.times[-1] > 0.0 and len(result.fingers.active_angles) == 5
    assert result.fingers.force_closure
    assert result.lift_height >= 0.10 and result.slip < 0.02
    assert [t.stage for t in result.timings] == list(STAGES)
    assert list(dict.fromkeys(f.stage for f in feedbacks)) == list(STAGES)
    progress = [f.progress for f in feedbacks]
    assert progress == sorted(progress) and 0.0 <= progress[0] and progress[-1] < 1.0
