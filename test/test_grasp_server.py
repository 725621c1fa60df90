"""The grasp_server node: the Grasp action through the other nodes, and its faults.

A node that is not running, a region with no handle, an object out of reach and a cancel
mid-motion, all nodes in this process (``graph.start_in_process``, with the parameters of an
unwatched run: the sim as fast as the CPU allows); every goal must end, with a clear message,
within its timeouts. The grasps that succeed (the five objects, both run modes) are in
test_grasp_end_to_end.
"""

import time

import numpy as np
import pytest
from conftest import spin_until
from test_grasp_end_to_end import check_ended_cleanly

pytest.importorskip('ar601m_grasp_interfaces')

import rclpy  # noqa: E402
from action_msgs.msg import GoalStatus  # noqa: E402
from ar601m_grasp_interfaces.action import Grasp  # noqa: E402
from ar601m_grasp_interfaces.msg import Handle as HandleMsg  # noqa: E402
from ar601m_grasp_interfaces.srv import ResetScene  # noqa: E402
from geometry_msgs.msg import Point, Vector3  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from ar601m_grasp.paths import config_path  # noqa: E402
from ar601m_grasp.ros.conversions import (  # noqa: E402
    JointTrajectoryArrays,
    pick_joint_positions,
    point_to_array,
)
from ar601m_grasp.ros.graph import UNWATCHED_PARAMETERS, start_in_process  # noqa: E402
from ar601m_grasp.ros.grasp_client import GraspClient, GraspOutcome  # noqa: E402
from ar601m_grasp.ros.grasp_goal import (  # noqa: E402
    GraspServerConfig,
    GraspStageError,
    choose_handle,
    split_at_goal,
)
from ar601m_grasp.ros.grasp_hand import close_angles, start_state  # noqa: E402
from ar601m_grasp.ros.grasp_server_node import GraspServerNode  # noqa: E402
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


def _cylinder_handle(radius: float) -> HandleMsg:
    """An upright cylinder handle on the table at (0.3, -0.2), in base_link."""
    msg = HandleMsg(kind=HandleMsg.KIND_CYLINDER, center=Point(x=0.3, y=-0.2, z=-0.06),
                    axis=Vector3(z=1.0), radius=radius, extent=0.1, score=1.0)
    msg.header.frame_id = 'base_link'
    return msg


def test_the_closing_command_presses_the_pinch_and_on_an_upright_round_handle_the_others(
        robot_model):
    pinch = [robot_model.finger_names.index(f) for f in ('thumb', 'index')]
    solved = np.array([0.2, 0.2, 0.3, 0.3, 0.3])
    upright = _cylinder_handle(0.033)
    lying = _cylinder_handle(0.009)
    lying.axis = Vector3(y=1.0)
    box = _cylinder_handle(0.02)
    box.kind = HandleMsg.KIND_BOX
    for handle, wrap in ((upright, 0.15), (lying, 0.0), (box, 0.0)):
        closed = close_angles(robot_model, solved, 0.3, handle, 0.15)
        np.testing.assert_allclose(closed[pinch], solved[pinch] + 0.3)
        np.testing.assert_allclose(np.delete(closed, pinch), np.delete(solved, pinch) + wrap)
    assert np.all(close_angles(robot_model, solved, 1.5, upright, 1.5)
                  <= robot_model.finger_upper)
    with pytest.raises(GraspStageError, match='3 active angles; 5 are needed'):
        close_angles(robot_model, solved[:3], 0.3, upright, 0.15)


def test_the_planner_gets_the_arm_measured_and_the_hand_as_it_will_move(robot_model):
    measured = JointState(name=[*robot_model.finger_joint_names, *robot_model.arm_joint_names],
                          position=[0.0] * 13 + [0.1 * k for k in range(7)])
    shape = np.array([0.26, 0.26, 0.0, 0.0, 0.0])
    state = start_state(robot_model, measured, shape)
    np.testing.assert_allclose(pick_joint_positions(state, robot_model.arm_joint_names),
                               0.1 * np.arange(7))
    np.testing.assert_allclose(pick_joint_positions(state, robot_model.finger_active_names),
                               shape)


# --- ROS --------------------------------------------------------------------------------------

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
