"""The grasp sequence's two ports on a ROS 2 graph: the robot (RosGraphRobot) and the
computing stages (RemoteSolvers), each a client of other nodes.

RosGraphRobot: the joints and the fingers from ``joint_states``; motions through
control_msgs/FollowJointTrajectory, as ros2_control's joint_trajectory_controllers serve it:
``arm_controller/follow_joint_trajectory`` for the arm joints and
``hand_controller/follow_joint_trajectory`` for the active finger joints (the sim node, or a
real arm's controllers; the names are parameters). A trajectory of both is split and sent to
both at once (each stamped 0: start on receipt; both end at its end), a failure of one cancels
the other; the result codes become MotionResult outcomes (PATH_TOLERANCE_VIOLATED 'blocked',
GOAL_TOLERANCE_VIOLATED 'goal', INVALID_* 'rejected', canceled 'cancelled'), the feedback the
motion's progress (the least advanced controller's time from start over its duration). Hand
goals erase the fingers' goal position tolerance (-1): a finger stopped short by the object is
the expected end of a close, the sequence judges the hold from the finger state; the goal
velocity tolerance stays the controller's (stopped), so a hand goal ends when the fingers have
stopped. The camera's frames stay with the handle_detector node, which subscribes to them, so
``latest_cloud`` hands the sequence a reference to "the detector's latest frame" and no
cloud is copied through this node. RemoteSolvers: the handle_detector's ``detect_handles``,
hand_target's ``compute_hand_target``, finger_solver's ``solve_fingers`` and arm_planner's
``plan_arm`` services. Every wait is bounded by its timeout and the goal's deadline, and ends
early on a cancel or when the node shuts down; a server that dies is named within about a
second (ros.service_calls).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from action_msgs.msg import GoalStatus
from ar601m_grasp_interfaces.msg import FingerSolution as FingerSolutionMsg
from ar601m_grasp_interfaces.srv import ComputeHandTarget, DetectHandles, PlanArm, SolveFingers
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance
from geometry_msgs.msg import PoseStamped
from rclpy.action import ActionClient
from rclpy.client import Client
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ar601m_grasp.errors import GraspError, InvalidInputError
from ar601m_grasp.perception import Handle
from ar601m_grasp.pipeline.robot import (
    CancelCheck,
    Cloud,
    FingerState,
    MotionResult,
    ProgressCallback,
    RobotError,
)
from ar601m_grasp.pipeline.solvers import ArmPlan, PalmCandidate, TargetAnswer
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.robot.trajectory import Trajectory
from ar601m_grasp.ros.conversions import (
    arrays_to_joint_state,
    cloud_to_msg,
    duration_to_seconds,
    matrix_to_pose_stamped,
    msg_to_trajectory,
    pick_joint_positions,
    pose_stamped_to_matrix,
    trajectory_to_msg,
    vector3_to_array,
)
from ar601m_grasp.ros.handle_msgs import handle_from_msg, handle_to_msg
from ar601m_grasp.ros.service_calls import (
    ServerUnavailableError,
    ServiceCallError,
    action_server_count,
    call_service,
    goal_result,
    send_goal,
)

# Slice of every wait, so that a cancel request is seen this soon [s].
POLL_PERIOD = 0.05
# A sample of the plan equal to PlanArm's goal_state within this is the grasp [rad].
GOAL_MATCH_TOLERANCE = 1e-6
# control_msgs/JointTolerance's "erased": the tolerance is not checked.
ERASED_TOLERANCE = -1.0
_RESULT = FollowJointTrajectory.Result
# A FollowJointTrajectory error code -> the MotionResult outcome (and the code's name).
OUTCOMES = {_RESULT.PATH_TOLERANCE_VIOLATED: ('blocked', 'PATH_TOLERANCE_VIOLATED'),
            _RESULT.GOAL_TOLERANCE_VIOLATED: ('goal', 'GOAL_TOLERANCE_VIOLATED'),
            _RESULT.INVALID_GOAL: ('rejected', 'INVALID_GOAL'),
            _RESULT.INVALID_JOINTS: ('rejected', 'INVALID_JOINTS'),
            _RESULT.OLD_HEADER_TIMESTAMP: ('rejected', 'OLD_HEADER_TIMESTAMP')}


class RemoteCallError(GraspError):
    """A node did not answer, was not there, or answered with a failure."""

    def __init__(self, message: str, *, answered: bool = False) -> None:
        super().__init__(message)
        self.answered = answered  # the server answered, with success = false


@dataclass(frozen=True)
class GraphNames:
    """The names the grasp's clients use, and their waits (GraspServerConfig fills it)."""

    detect_service: str = 'detect_handles'
    target_service: str = 'compute_hand_target'
    fingers_service: str = 'solve_fingers'
    plan_service: str = 'plan_arm'
    arm_controller_action: str = 'arm_controller/follow_joint_trajectory'
    hand_controller_action: str = 'hand_controller/follow_joint_trajectory'
    joint_states_topic: str = 'joint_states'
    base_frame: str = 'base_link'
    server_wait: float = 2.0
    joint_state_wait: float = 2.0
    detect_timeout: float = 10.0
    target_timeout: float = 10.0
    fingers_timeout: float = 10.0
    plan_timeout: float = 30.0
    execute_slowdown: float = 3.0
    execute_margin: float = 10.0
    cancel_timeout: float = 3.0


class Waiter:
    """Bounded waits for one goal, through ros.service_calls (a dead server is named within
    about a second): the goal's cancel check, its deadline and the node's shutdown end them
    early."""

    def __init__(self, node: Node, is_shutting_down: Callable[[], bool]) -> None:
        self.node = node
        self.is_shutting_down = is_shutting_down
        self.should_cancel: CancelCheck = lambda: False
        self.deadline = float('inf')

    def begin_goal(self, should_cancel: CancelCheck, deadline: float) -> None:
        self.should_cancel, self.deadline = should_cancel, deadline

    def _stop(self) -> bool:
        return (self.should_cancel() or self.is_shutting_down()
                or time.monotonic() > self.deadline)

    def _bounded(self, timeout: float) -> float:
        return max(POLL_PERIOD, min(timeout, self.deadline - time.monotonic()))

    def call(self, client: Client, request, timeout: float, wait: float):
        """A service call; a missing or dead server, no answer or success = false raise."""
        what = f"service '{client.srv_name}'"
        try:
            response = call_service(self.node, client, request,
                                    timeout=self._bounded(timeout), server_wait=wait,
                                    should_stop=self._stop)
        except ServiceCallError as exc:
            raise RemoteCallError(self._why(exc, what)) from exc
        if not response.success:
            raise RemoteCallError(f'{what} failed: {response.message}', answered=True)
        return response

    def send_goal(self, client: ActionClient, name: str, goal, *, timeout: float, wait: float,
                  feedback_callback=None):
        try:
            return send_goal(self.node, client, name, goal, timeout=self._bounded(timeout),
                             server_wait=wait, should_stop=self._stop,
                             feedback_callback=feedback_callback)
        except ServiceCallError as exc:
            raise RemoteCallError(self._why(exc, f"action '{name}'")) from exc

    def result(self, goal_handle, name: str, timeout: float, *, cancellable: bool = True,
               stop_when: Callable[[], bool] = lambda: False):
        """The goal's result; also ends (RemoteCallError) as soon as ``stop_when()``."""
        def stop() -> bool:
            return self._stop() or stop_when()

        try:
            return goal_result(self.node, goal_handle, name, timeout=self._bounded(timeout)
                               if cancellable else timeout,
                               should_stop=stop if cancellable else stop_when)
        except ServiceCallError as exc:
            raise RemoteCallError(self._why(exc, f"action '{name}'")) from exc

    def _why(self, exc: ServiceCallError, what: str) -> str:
        if self.should_cancel():
            return f'canceled while waiting for {what}'
        if self.is_shutting_down():
            return f'the node shut down while waiting for {what}'
        if isinstance(exc, ServerUnavailableError):
            return f'{what} is not available: is its node running? ({exc})'
        if time.monotonic() > self.deadline:
            return f'the goal ran out of time while waiting for {what}'
        return str(exc)


class LatestJointState:
    """The newest joint_states message (a subscription callback feeds it)."""

    def __init__(self) -> None:
        self.msg: JointState | None = None

    def __call__(self, msg: JointState) -> None:
        self.msg = msg

    def wait(self, topic: str, wait: float) -> JointState:
        limit = time.monotonic() + wait
        while self.msg is None:
            if time.monotonic() > limit:
                raise RobotError(f"no message on '{topic}' within {wait:.1f} s: is the sim "
                                  '(or the robot driver) running?')
            time.sleep(POLL_PERIOD)
        return self.msg


# The detector node's own latest frame (see the module docstring).
DETECTOR_LATEST = "the handle_detector node's latest cloud"


@dataclass(frozen=True)
class _Part:
    """One controller's share of a motion: its action, client, goal and duration [s]."""

    action: str
    client: ActionClient
    goal: FollowJointTrajectory.Goal
    duration: float


def split_by_controller(trajectory: Trajectory, controllers: dict[str, tuple[str, ...]]
                        ) -> dict[str, Trajectory]:
    """The trajectory's part for each controller (action name -> its joints) that it names;
    InvalidInputError for a joint that no controller moves."""
    names = trajectory.joint_names
    unknown = [n for n in names if not any(n in joints for joints in controllers.values())]
    if unknown:
        raise InvalidInputError(
            f'joint(s) {unknown} belong to no controller; valid: '
            + '; '.join(f'{action}: {list(joints)}' for action, joints in controllers.items()))
    parts = {}
    for action, joints in controllers.items():
        columns = [k for k, n in enumerate(names) if n in joints]
        if not columns:
            continue
        parts[action] = Trajectory(
            tuple(names[k] for k in columns), trajectory.times,
            trajectory.positions[:, columns],
            None if trajectory.velocities is None else trajectory.velocities[:, columns],
            None if trajectory.accelerations is None else trajectory.accelerations[:, columns])
    return parts


class RosGraphRobot:
    """GraspRobot on a ROS 2 graph (see the module docstring)."""

    def __init__(self, node: Node, model: RobotModel, names: GraphNames, waiter: Waiter,
                 joints: LatestJointState, controllers: dict[str, ActionClient]) -> None:
        """``controllers``: a FollowJointTrajectory client by action name, for
        names.arm_controller_action and names.hand_controller_action."""
        self.node, self.model, self.names, self.waiter = node, model, names, waiter
        self.joints, self._clients = joints, controllers
        self.base_frame = names.base_frame
        self._hand_joints = tuple(model.finger_active_names)
        self._controller_joints = {names.arm_controller_action: tuple(model.arm_joint_names),
                                   names.hand_controller_action: self._hand_joints}

    def latest_cloud(self) -> Cloud:
        return Cloud(points=np.empty((0, 3)), frame_id='', source=DETECTOR_LATEST)

    def _positions(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray | None]:
        msg = self.joints.wait(self.names.joint_states_topic, self.names.joint_state_wait)
        positions = pick_joint_positions(msg, names)
        efforts = None
        if len(msg.effort) == len(msg.name):
            index = {n: i for i, n in enumerate(msg.name)}
            efforts = np.array([msg.effort[index[n]] for n in names], dtype=float)
        return positions, efforts

    def arm_positions(self) -> np.ndarray:
        return self._positions(self.model.arm_joint_names)[0]

    def finger_state(self) -> FingerState:
        positions, efforts = self._positions(self.model.finger_active_names)
        return FingerState(positions=positions, efforts=efforts)

    def _goal(self, action: str, part: Trajectory) -> FollowJointTrajectory.Goal:
        goal = FollowJointTrajectory.Goal(trajectory=trajectory_to_msg(part, stamp=0.0))
        if action == self.names.hand_controller_action:
            goal.goal_tolerance = [JointTolerance(name=n, position=ERASED_TOLERANCE)
                                   for n in part.joint_names]
        return goal

    def execute(self, trajectory: Trajectory, *, progress: ProgressCallback | None = None,
                should_cancel: CancelCheck | None = None) -> MotionResult:
        names, waiter = self.names, self.waiter
        began = time.monotonic()
        try:
            split = split_by_controller(trajectory, self._controller_joints)
        except InvalidInputError as exc:
            return MotionResult(False, 'rejected', str(exc))
        parts = [_Part(action, self._clients[action], self._goal(action, part), part.duration)
                 for action, part in split.items()]
        done = {part.action: 0.0 for part in parts}  # fraction of each part executed
        lock = threading.Lock()

        def on_feedback(part: _Part, feedback_msg) -> None:
            elapsed = duration_to_seconds(feedback_msg.feedback.desired.time_from_start)
            with lock:
                done[part.action] = 1.0 if part.duration <= 0.0 else min(
                    1.0, elapsed / part.duration)
                fraction = min(done.values())
            if progress is not None:
                progress(fraction)

        handles: list[tuple[_Part, Any, Any]] = []  # part, goal handle, result future
        for part in parts:
            try:
                handle = waiter.send_goal(
                    part.client, part.action, part.goal,
                    timeout=names.server_wait + names.execute_margin, wait=names.server_wait,
                    feedback_callback=lambda msg, part=part: on_feedback(part, msg))
            except RemoteCallError as exc:
                self._stop_all(handles)
                return MotionResult(False, 'cancelled' if waiter.should_cancel() else 'failed',
                                    str(exc), time.monotonic() - began)
            if not handle.accepted:
                self._stop_all(handles)
                return MotionResult(False, 'rejected', f"action '{part.action}' rejected the "
                                                       'goal', time.monotonic() - began)
            handles.append((part, handle, handle.get_result_async()))
        timeout = trajectory.duration * names.execute_slowdown + names.execute_margin

        def failed(future) -> bool:
            if not future.done() or future.result() is None:
                return False
            answer = future.result()
            return answer.status != GoalStatus.STATUS_SUCCEEDED or \
                answer.result.error_code != _RESULT.SUCCESSFUL

        outcomes: list[MotionResult] = []
        for part, handle, _future in handles:
            others = [f for p, _h, f in handles if p is not part]

            def other_failed(others: list = others) -> bool:
                return any(map(failed, others))

            try:
                answer = waiter.result(handle, part.action, timeout, stop_when=other_failed)
            except RemoteCallError as exc:
                self._stop_all(handles)
                if any(map(failed, others)):
                    continue  # the other controller failed first: its result says why
                outcome = 'cancelled' if waiter.should_cancel() else 'failed'
                return MotionResult(False, outcome, str(exc), time.monotonic() - began)
            outcomes.append(self._motion_result(part.action, answer))
            if not outcomes[-1].success:
                self._stop_all(handles)
                break
        for part, _handle, future in handles:
            if failed(future) and not any(o.message.startswith(part.action) for o in outcomes):
                outcomes.append(self._motion_result(part.action, future.result()))
        seconds = time.monotonic() - began
        failure = next((o for o in outcomes if not o.success), None)
        if failure is not None:
            return MotionResult(False, failure.outcome, failure.message, seconds)
        return MotionResult(True, 'done', '; '.join(o.message for o in outcomes), seconds)

    @staticmethod
    def _motion_result(action: str, answer) -> MotionResult:
        result = answer.result
        if answer.status == GoalStatus.STATUS_CANCELED:
            return MotionResult(False, 'cancelled', f'{action}: canceled ({result.error_string})')
        if answer.status == GoalStatus.STATUS_SUCCEEDED and \
                result.error_code == _RESULT.SUCCESSFUL:
            return MotionResult(True, 'done', f'{action}: {result.error_string}')
        outcome, code = OUTCOMES.get(result.error_code, ('failed', f'error {result.error_code}'))
        return MotionResult(False, outcome, f'{action}: {code}: {result.error_string}')

    def _stop_all(self, handles) -> None:
        """Cancel every running part of a motion and wait (bounded) until each has stopped."""
        for part, handle, future in handles:
            if future.done() or action_server_count(self.node, part.action) == 0:
                continue  # ended, or its server is gone (a dead server needs no cancel)
            self._stop(handle, part.action)

    def _stop(self, handle, action: str) -> None:
        """Cancel a running motion and wait (bounded) until it has stopped."""
        wait = self.names.cancel_timeout
        done = threading.Event()
        try:
            handle.cancel_goal_async().add_done_callback(lambda _f: done.set())
            done.wait(wait)
            self.waiter.result(handle, action, wait, cancellable=False)
        except RemoteCallError as exc:
            self.node.get_logger().error(f'the motion may still run: {exc}')


@dataclass(frozen=True, eq=False)
class RemoteFingerSolution:
    """A FingerSolution message's part the sequence reads (FingerAnswer)."""

    active: np.ndarray
    force_closure: bool
    epsilon: float
    message: str
    msg: FingerSolutionMsg


class RemoteSolvers:
    """GraspSolvers through the other nodes' services (see the module docstring)."""

    def __init__(self, node: Node, model: RobotModel, names: GraphNames, waiter: Waiter,
                 clients: dict[str, Client]) -> None:
        self.node, self.model, self.names, self.waiter = node, model, names, waiter
        self.clients = clients

    def _stamp(self):
        return self.node.get_clock().now().to_msg()

    def _header(self) -> Header:
        return Header(frame_id=self.names.base_frame, stamp=self._stamp())

    def detect(self, cloud: Cloud) -> list[Handle]:
        request = DetectHandles.Request(use_latest=cloud.source == DETECTOR_LATEST)
        if not request.use_latest:
            request.cloud = (cloud.source if cloud.source is not None else cloud_to_msg(
                np.asarray(cloud.points), frame_id=cloud.frame_id or self.names.base_frame,
                stamp=cloud.stamp))
        names = self.names
        response = self.waiter.call(self.clients['perceive'], request, names.detect_timeout,
                                     names.server_wait)
        frame = response.handles.header.frame_id or names.base_frame
        if frame != names.base_frame:
            raise InvalidInputError(f"the detector answered in '{frame}'; the grasp needs "
                                    f"'{names.base_frame}'")
        return [handle_from_msg(h, base_frame=names.base_frame)
                for h in response.handles.handles]

    def hand_target(self, handle: Handle, q_arm: np.ndarray) -> TargetAnswer:
        names, model = self.names, self.model
        request = ComputeHandTarget.Request(
            handle=handle_to_msg(handle, self._header()),
            joint_state=arrays_to_joint_state(model.arm_joint_names, q_arm, stamp=0.0))
        response = self.waiter.call(self.clients['target'], request, names.target_timeout,
                                    names.server_wait)
        candidates = []
        for c in response.candidates:
            q = None
            if c.ik_solution.name:
                q = pick_joint_positions(c.ik_solution, model.arm_joint_names)
            candidates.append(PalmCandidate(
                T_base_palm=pose_stamped_to_matrix(c.palm_target,
                                                   expected_frame=names.base_frame),
                T_base_pregrasp=pose_stamped_to_matrix(c.palm_pregrasp,
                                                       expected_frame=names.base_frame),
                score=float(c.score), reachable=bool(c.reachable), q_target=q))
        shape = pick_joint_positions(response.preshape, model.finger_active_names)
        return TargetAnswer(candidates=tuple(candidates), preshape_active=shape,
                            message=response.message,
                            displacement=vector3_to_array(response.best.displacement))

    def solve_fingers(self, handle: Handle, T_base_palm: np.ndarray) -> RemoteFingerSolution:
        names = self.names
        request = SolveFingers.Request(
            handle=handle_to_msg(handle, self._header()),
            palm_pose=matrix_to_pose_stamped(T_base_palm, frame_id=names.base_frame,
                                             stamp=0.0))
        response = self.waiter.call(self.clients['fingers'], request, names.fingers_timeout,
                                    names.server_wait)
        solution = response.solution
        active = np.array(solution.active_angles, dtype=float)
        return RemoteFingerSolution(active=active, force_closure=bool(solution.force_closure),
                                    epsilon=float(solution.epsilon), message=response.message,
                                    msg=solution)

    def plan_arm(self, q_arm: np.ndarray, handle: Handle, candidate: PalmCandidate,
                 preshape_active: np.ndarray, *, lift_height: float,
                 timeout: float) -> ArmPlan:
        names, model = self.names, self.model
        start = arrays_to_joint_state([*model.arm_joint_names, *model.finger_active_names],
                                      np.concatenate([q_arm, preshape_active]), stamp=0.0)
        seed = JointState() if candidate.q_target is None else arrays_to_joint_state(
            model.arm_joint_names, candidate.q_target, stamp=0.0)
        request = PlanArm.Request(
            target=matrix_to_pose_stamped(candidate.T_base_palm, frame_id=names.base_frame,
                                          stamp=0.0),
            pregrasp=matrix_to_pose_stamped(candidate.T_base_pregrasp,
                                            frame_id=names.base_frame, stamp=0.0)
            if candidate.T_base_pregrasp is not None else PoseStamped(),
            start_state=start, timeout=timeout, lift_height=lift_height, use_handle=True,
            handle=handle_to_msg(handle, self._header()), ik_seed=seed)
        try:
            response = self.waiter.call(self.clients['plan'], request, names.plan_timeout,
                                        names.server_wait)
        except RemoteCallError as exc:
            if not exc.answered:
                raise  # not there, no answer, canceled: no use trying other candidates
            return ArmPlan(success=False, message=str(exc))
        trajectory = msg_to_trajectory(response.trajectory)
        goal_q = pick_joint_positions(response.goal_state, trajectory.joint_names)
        error = np.max(np.abs(trajectory.positions - goal_q), axis=1)
        hits = np.flatnonzero(error <= GOAL_MATCH_TOLERANCE)
        if hits.size == 0:
            raise InvalidInputError(f'no sample of the plan equals its goal_state (nearest '
                                    f'{error.min():.2e} rad away): cannot find the grasp')
        return ArmPlan(success=True, message=response.message, trajectory=trajectory,
                       grasp_index=int(hits[0]), planning_time=float(response.planning_time))

