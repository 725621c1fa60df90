"""control_msgs/FollowJointTrajectory as the sim serves it (ros.trajectory_controller).

First the goal checks alone (no sim): joint names, empty goals, tolerance values and their
resolution (0 = default, -1 = erased), stamps. Then a client sends goals to the sim node's
``arm_controller`` and ``hand_controller``, both with the sim in this process and with the
sim its own process (its installed launcher, as ``ros2 run``): success with feedback of the
controller's joints at >= 10 Hz, INVALID_JOINTS, a path tolerance the arm cannot track
(PATH_TOLERANCE_VIOLATED), a goal tolerance it cannot reach in goal_time
(GOAL_TOLERANCE_VIOLATED), a hand goal, a cancel that stops the arm where it is, and a goal
that preempts the running one.
"""

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('control_msgs')

import rclpy  # noqa: E402
from action_msgs.msg import GoalStatus  # noqa: E402
from ament_index_python.packages import get_package_prefix  # noqa: E402
from builtin_interfaces.msg import Duration, Time  # noqa: E402
from control_msgs.action import FollowJointTrajectory  # noqa: E402
from control_msgs.msg import JointTolerance  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from ar601m_grasp.robot.model import RobotModel  # noqa: E402
from ar601m_grasp.ros.conversions import pick_joint_positions, seconds_to_duration  # noqa: E402
from ar601m_grasp.ros.graph import process_command, select, spinning  # noqa: E402
from ar601m_grasp.ros.spin import MultiThreadedExecutor  # noqa: E402
from ar601m_grasp.ros.trajectory_controller import (  # noqa: E402
    GoalError,
    controller_specs,
    goal_to_follow,
)
from ar601m_grasp.sim.config import ExecutionConfig  # noqa: E402

Result = FollowJointTrajectory.Result
MODEL = RobotModel()
ARM, HAND = tuple(MODEL.arm_joint_names), tuple(MODEL.finger_active_names)
ARM_ACTION = 'arm_controller/follow_joint_trajectory'
HAND_ACTION = 'hand_controller/follow_joint_trajectory'
STARTUP = 60.0  # the sim process up and serving (it imports pybullet, pinocchio...) [s]
TIMEOUT = 30.0  # one goal's answer or result [s]
STOP_WAIT = 20.0  # the sim process ending after SIGINT [s]
MIN_FEEDBACK_RATE = 10.0  # the brief's floor for FollowJointTrajectory feedback [Hz]
# The sim for these tests: real time (feedback per wall second is what is measured), no
# rendering worth the name (nothing looks at the cloud here).
SIM_PARAMETERS = {'cloud_rate': 0.05, 'kinect.width': 80, 'kinect.height': 60}


# --- the goal checks alone ------------------------------------------------------------------

def _goal(names, times, positions, **fields) -> FollowJointTrajectory.Goal:
    trajectory = JointTrajectory(joint_names=list(names))
    for t, q in zip(times, positions):
        trajectory.points.append(JointTrajectoryPoint(positions=[float(v) for v in q],
                                                      time_from_start=seconds_to_duration(t)))
    return FollowJointTrajectory.Goal(trajectory=trajectory, **fields)


@pytest.fixture(scope='module')
def specs():
    return controller_specs(ExecutionConfig(), ARM, HAND)


def _code(goal, spec, now=100.0) -> tuple[int, str]:
    try:
        goal_to_follow(goal, spec, now=now)
    except GoalError as exc:
        return exc.code, str(exc)
    return Result.SUCCESSFUL, ''


def test_joint_names_are_checked(specs):
    arm, hand = specs
    zeros = [np.zeros(7)]
    assert _code(_goal(['elbow', *ARM[1:]], [1.0], zeros), arm)[0] == Result.INVALID_JOINTS
    code, why = _code(_goal(ARM[:3], [1.0], [np.zeros(3)]), arm)
    assert code == Result.INVALID_JOINTS and 'allow_partial_joints_goal' in why
    assert _code(_goal(ARM, [1.0], zeros), hand)[0] == Result.INVALID_JOINTS
    # A mimic joint is not the hand controller's: it follows its master.
    mimic = next(iter(MODEL.mimic))
    code, why = _code(_goal([*HAND, mimic], [1.0], [np.zeros(6)]), hand)
    assert code == Result.INVALID_JOINTS and mimic in why
    partial = controller_specs(ExecutionConfig(), ARM, HAND, allow_partial=True)[0]
    assert _code(_goal(ARM[:3], [1.0], [np.zeros(3)]), partial)[0] == Result.SUCCESSFUL
    tolerance = [JointTolerance(name='elbow', position=0.1)]
    assert _code(_goal(ARM, [1.0], zeros, path_tolerance=tolerance), arm)[0] == \
        Result.INVALID_JOINTS


def test_empty_and_invalid_goals_are_invalid_goals(specs):
    arm, _ = specs
    assert _code(FollowJointTrajectory.Goal(), arm)[0] == Result.INVALID_GOAL
    assert _code(_goal(ARM, [], []), arm)[0] == Result.INVALID_GOAL
    code, why = _code(_goal(ARM, [1.0, 0.5], [np.zeros(7)] * 2), arm)
    assert code == Result.INVALID_GOAL and 'increase strictly' in why
    for bad in (-0.5, math.nan, -2.0):
        goal = _goal(ARM, [1.0], [np.zeros(7)],
                     goal_tolerance=[JointTolerance(name=ARM[0], position=bad)])
        code, why = _code(goal, arm)
        assert code == Result.INVALID_GOAL and '-1 (erased' in why, (bad, why)


def test_tolerances_resolve_as_joint_trajectory_controller(specs):
    arm, hand = specs
    config = ExecutionConfig()
    goal = _goal(ARM, [1.0], [np.zeros(7)],
                 path_tolerance=[JointTolerance(name=ARM[0], position=0.3),
                                 JointTolerance(name=ARM[1], position=-1.0)],
                 goal_tolerance=[JointTolerance(name=ARM[2], velocity=0.2)],
                 goal_time_tolerance=Duration(sec=2))
    _, tolerances, delay = goal_to_follow(goal, arm, now=0.0)
    assert tolerances.path[ARM[0]].position == 0.3  # > 0: this one
    assert tolerances.path[ARM[1]].position == 0.0  # -1: erased, not checked
    assert tolerances.path[ARM[2]].position == config.path_tolerance  # 0: the default
    assert tolerances.goal[ARM[2]].position == config.goal_tolerance
    assert tolerances.goal[ARM[2]].velocity == 0.2
    assert tolerances.goal_time == 2.0 and delay == 0.0
    erased = _goal(ARM, [1.0], [np.zeros(7)], goal_time_tolerance=Duration(sec=-1))
    assert goal_to_follow(erased, arm, now=0.0)[1].goal_time == math.inf
    # The hand's default: at the target and stopped; the grasp erases the position.
    _, tolerances, _ = goal_to_follow(_goal(HAND, [1.0], [np.zeros(5)]), hand, now=0.0)
    assert tolerances.goal[HAND[0]].position == config.goal_tolerance
    assert tolerances.goal[HAND[0]].velocity == config.finger_stopped_speed
    assert not tolerances.path[HAND[0]].position


def test_a_stamp_delays_the_start_and_an_ended_one_is_old(specs):
    arm, _ = specs
    goal = _goal(ARM, [1.0], [np.zeros(7)])
    goal.trajectory.header.stamp = Time(sec=102)
    assert goal_to_follow(goal, arm, now=100.0)[2] == pytest.approx(2.0)
    goal.trajectory.header.stamp = Time(sec=90)
    assert _code(goal, arm, now=100.0)[0] == Result.OLD_HEADER_TIMESTAMP


# --- a client of the sim ----------------------------------------------------------------------

class Client:
    """A client node of the sim's two controllers and its joint_states (spun elsewhere)."""

    def __init__(self, node) -> None:
        self.node = node
        self.arm = ActionClient(node, FollowJointTrajectory, ARM_ACTION)
        self.hand = ActionClient(node, FollowJointTrajectory, HAND_ACTION)
        self.states: list[JointState] = []
        node.create_subscription(JointState, 'joint_states', self.states.append, 10)

    def wait_ready(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not (self.arm.server_is_ready() and self.hand.server_is_ready() and self.states):
            assert time.monotonic() < deadline, 'the sim never served its controllers'
            time.sleep(0.05)

    def positions(self, names) -> np.ndarray:
        return pick_joint_positions(self.states[-1], names)

    def send(self, action: ActionClient, goal, feedback: list | None = None):
        """The accepted goal's handle; feedback (wall time, message) appended as it comes."""
        def on_feedback(msg):
            if feedback is not None:
                feedback.append((time.monotonic(), msg.feedback))

        future = action.send_goal_async(goal, feedback_callback=on_feedback)
        handle = _wait(future, 'the goal answer')
        assert handle.accepted
        return handle

    def run(self, action: ActionClient, goal, feedback: list | None = None):
        """(status, result) of a goal run to its end."""
        answer = _wait(self.send(action, goal, feedback).get_result_async(), 'the result')
        return answer.status, answer.result


def _wait(future, what: str):
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    assert done.wait(TIMEOUT), f'no {what} within {TIMEOUT} s'
    return future.result()


@pytest.fixture(scope='module', params=['in_process', 'own_process'])
def sim_client(request, tmp_path_factory):
    """A Client of the sim, which runs in this process or as its own process."""
    context = Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=6, context=context)
    process = sim = None
    if request.param == 'in_process':
        from ar601m_grasp.ros.sim_node import SimNode

        sim = SimNode(context=context, parameter_overrides=[
            Parameter(name, value=value) for name, value in SIM_PARAMETERS.items()])
        executor.add_node(sim)
    else:
        if not os.environ.get('AMENT_PREFIX_PATH'):
            pytest.fail('AMENT_PREFIX_PATH is not set: run the tests with `make test`')
        launchers = Path(get_package_prefix('ar601m_grasp')) / 'lib' / 'ar601m_grasp'
        log = tmp_path_factory.mktemp('sim') / 'sim.log'
        env = dict(os.environ, PYTHONUNBUFFERED='1',
                   PATH=f'{Path(sys.executable).parent}:{os.environ.get("PATH", "")}')
        with open(log, 'w') as output:
            process = subprocess.Popen(
                process_command(select(['sim'])[0], launchers, {'sim': SIM_PARAMETERS}),
                stdout=output, stderr=subprocess.STDOUT, env=env)
    node = rclpy.create_node('fjt_client', context=context)
    executor.add_node(node)
    client = Client(node)
    try:
        with spinning(executor):
            client.wait_ready(STARTUP)
            yield client
    finally:
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        if sim is not None:
            sim.destroy_node()
        rclpy.try_shutdown(context=context)
        if process is not None:
            process.send_signal(signal.SIGINT)
            try:
                code = process.wait(timeout=STOP_WAIT)
            except subprocess.TimeoutExpired:
                process.kill()
                code = process.wait()
            assert code == 0, log.read_text()[-2000:]


def _arm_goal(client: Client, offsets, seconds: float, **fields):
    """An arm goal from where the arm is, by ``offsets`` (7,) [rad], in ``seconds``."""
    start = client.positions(ARM)
    return _goal(ARM, [seconds / 2, seconds], [start + np.asarray(offsets) / 2,
                                               start + np.asarray(offsets)], **fields)


# Back and out: clear of the table and the object from the start-up pose [rad].
AWAY = np.array([-0.4, 0.3, 0, 0, 0, 0, 0])


def test_a_goal_succeeds_with_feedback_of_the_controllers_joints(sim_client):
    feedback: list = []
    goal = _arm_goal(sim_client, AWAY, 1.0)
    status, result = sim_client.run(sim_client.arm, goal, feedback)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_string
    assert result.error_code == Result.SUCCESSFUL
    target = np.array(goal.trajectory.points[-1].positions)
    time.sleep(0.1)  # a joint_states message after the end
    np.testing.assert_allclose(sim_client.positions(ARM), target, atol=0.02)
    assert len(feedback) >= 5
    last = feedback[-1][1]
    assert tuple(last.joint_names) == ARM and len(last.actual.positions) == 7
    np.testing.assert_allclose(np.subtract(last.desired.positions, last.actual.positions),
                               last.error.positions, atol=1e-9)
    assert 0 <= last.index < len(goal.trajectory.points)
    stamps = [t for t, _ in feedback]
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    print(f'FollowJointTrajectory feedback: {rate:.1f} Hz over {stamps[-1] - stamps[0]:.2f} s')
    assert rate >= MIN_FEEDBACK_RATE
    back = _goal(ARM, [1.0], [target - AWAY])
    assert sim_client.run(sim_client.arm, back)[1].error_code == Result.SUCCESSFUL


def test_unknown_joints_end_the_goal_invalid_joints(sim_client):
    goal = _goal(['elbow', *ARM[1:]], [1.0], [np.zeros(7)])
    status, result = sim_client.run(sim_client.arm, goal)
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == Result.INVALID_JOINTS and 'elbow' in result.error_string


def test_a_path_tolerance_the_arm_cannot_track_is_violated(sim_client):
    start = sim_client.positions(ARM)
    tight = [JointTolerance(name=name, position=1e-4) for name in ARM]
    status, result = sim_client.run(sim_client.arm,
                                    _arm_goal(sim_client, AWAY, 1.0, path_tolerance=tight))
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == Result.PATH_TOLERANCE_VIOLATED, result.error_string
    assert 'path tolerance' in result.error_string and '0.0001' in result.error_string
    time.sleep(0.1)
    # It stopped on the way, holding: far from the goal.
    moved = np.abs(sim_client.positions(ARM) - start).max()
    assert moved < 0.5 * np.abs(AWAY).max(), moved


def test_a_goal_tolerance_not_met_in_goal_time_is_violated(sim_client):
    names_tight = [JointTolerance(name=name, position=1e-7) for name in HAND]
    goal = _goal(HAND, [0.5], [sim_client.positions(HAND) + 0.2],
                 goal_tolerance=names_tight, goal_time_tolerance=seconds_to_duration(0.1))
    status, result = sim_client.run(sim_client.hand, goal)
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == Result.GOAL_TOLERANCE_VIOLATED, result.error_string
    assert 'goal tolerance' in result.error_string
    # The same close with the grasp's tolerances (position erased) succeeds once stopped.
    erased = [JointTolerance(name=name, position=-1.0) for name in HAND]
    goal = _goal(HAND, [0.5], [sim_client.positions(HAND) - 0.2], goal_tolerance=erased)
    status, result = sim_client.run(sim_client.hand, goal)
    assert result.error_code == Result.SUCCESSFUL, result.error_string


def test_a_cancel_stops_the_arm_where_it_is(sim_client):
    start = sim_client.positions(ARM)
    handle = sim_client.send(sim_client.arm, _arm_goal(sim_client, AWAY, 3.0))
    time.sleep(0.6)
    _wait(handle.cancel_goal_async(), 'the cancel answer')
    answer = _wait(handle.get_result_async(), 'the result')
    assert answer.status == GoalStatus.STATUS_CANCELED
    time.sleep(0.5)
    stopped = sim_client.positions(ARM)
    moved = np.abs(stopped - start)[0]
    assert 0.01 < moved < 0.3, moved  # it had begun, and it did not go on to 0.4 rad
    time.sleep(0.3)
    np.testing.assert_allclose(sim_client.positions(ARM), stopped, atol=0.01)  # holding
    back = _goal(ARM, [1.0], [start])
    assert sim_client.run(sim_client.arm, back)[1].error_code == Result.SUCCESSFUL


def test_a_new_goal_preempts_the_running_one(sim_client):
    start = sim_client.positions(ARM)
    first = sim_client.send(sim_client.arm, _arm_goal(sim_client, AWAY, 3.0))
    time.sleep(0.4)
    status, result = sim_client.run(sim_client.arm, _goal(ARM, [1.0], [start]))
    assert result.error_code == Result.SUCCESSFUL, result.error_string
    answer = _wait(first.get_result_async(), 'the first result')
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert answer.result.error_code == Result.INVALID_GOAL
    assert 'preempted' in answer.result.error_string


# --- the robot interface's ROS side (RosGraphRobot) on these controllers -----------------------

def _robot(sim_client):
    from ar601m_grasp.ros.graph_robot import GraphNames, LatestJointState, RosGraphRobot, Waiter

    node = sim_client.node
    joints = LatestJointState()
    node.create_subscription(JointState, 'joint_states', joints, 10)
    waiter = Waiter(node, lambda: False)
    return RosGraphRobot(node, MODEL, GraphNames(), waiter, joints,
                         {ARM_ACTION: sim_client.arm, HAND_ACTION: sim_client.hand})


def test_the_robot_drives_arm_and_hand_at_once(sim_client):
    from ar601m_grasp.robot.trajectory import Trajectory

    robot = _robot(sim_client)
    arm, hand = sim_client.positions(ARM), sim_client.positions(HAND)
    names = (*ARM, *HAND)
    target = np.concatenate([arm + AWAY, hand + 0.3])
    both = Trajectory(names, np.array([0.5, 1.0]),
                      np.vstack([(np.concatenate([arm, hand]) + target) / 2, target]))
    fractions: list[float] = []
    result = robot.execute(both, progress=fractions.append)
    assert result.success, result.message
    assert ARM_ACTION in result.message and HAND_ACTION in result.message
    assert len(fractions) >= 5 and max(fractions) > 0.8
    time.sleep(0.1)
    np.testing.assert_allclose(sim_client.positions(ARM), target[:7], atol=0.02)
    np.testing.assert_allclose(sim_client.positions(HAND), target[7:], atol=0.05)
    # A part its controller refuses (a finger past its limit) stops the other part too.
    start = sim_client.positions(ARM)
    bad = np.concatenate([start - AWAY, [10.0, *hand[1:]]])
    result = robot.execute(Trajectory(names, np.array([2.0]), bad[None, :]))
    assert not result.success and result.outcome == 'rejected', result.message
    assert HAND_ACTION in result.message and 'INVALID_GOAL' in result.message
    time.sleep(0.3)
    assert np.abs(sim_client.positions(ARM) - start).max() < 0.3  # the arm was stopped
    back = Trajectory(ARM, np.array([1.5]), (start - AWAY)[None, :])
    assert robot.execute(back).success
    unknown = robot.execute(Trajectory(('elbow',), np.array([1.0]), np.zeros((1, 1))))
    assert unknown.outcome == 'rejected' and 'no controller' in unknown.message
