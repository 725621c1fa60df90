"""The grasp sequence's two ports on a ROS 2 graph: the robot (RosGraphRobot) and the
computing stages (RemoteSolvers), each a client of other nodes.

RosGraphRobot: the joints and the fingers from ``joint_states``; motions through the
``execute_trajectory`` action (the sim node, or a driver of a real arm that serves it); the
camera's frames stay with the handle_detector node, which subscribes to them, so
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

import numpy as np
from ar601m_grasp_interfaces.action import ExecuteTrajectory
from ar601m_grasp_interfaces.msg import FingerSolution as FingerSolutionMsg
from ar601m_grasp_interfaces.srv import ComputeHandTarget, DetectHandles, PlanArm, SolveFingers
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
    execute_action: str = 'execute_trajectory'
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

    def result(self, goal_handle, name: str, timeout: float, *, cancellable: bool = True):
        try:
            return goal_result(self.node, goal_handle, name, timeout=self._bounded(timeout)
                               if cancellable else timeout,
                               should_stop=self._stop if cancellable else (lambda: False))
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


class RosGraphRobot:
    """GraspRobot on a ROS 2 graph (see the module docstring)."""

    def __init__(self, node: Node, model: RobotModel, names: GraphNames, waiter: Waiter,
                 joints: LatestJointState, execute: ActionClient) -> None:
        self.node, self.model, self.names, self.waiter = node, model, names, waiter
        self.joints, self._execute = joints, execute
        self.base_frame = names.base_frame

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

    def execute(self, trajectory: Trajectory, *, progress: ProgressCallback | None = None,
                should_cancel: CancelCheck | None = None) -> MotionResult:
        names, waiter, client = self.names, self.waiter, self._execute
        action = names.execute_action
        msg = trajectory_to_msg(trajectory, stamp=0.0)

        def on_feedback(feedback_msg) -> None:
            if progress is not None:
                progress(float(feedback_msg.feedback.progress))

        handle = waiter.send_goal(client, action, ExecuteTrajectory.Goal(trajectory=msg),
                                  timeout=names.server_wait + names.execute_margin,
                                  wait=names.server_wait, feedback_callback=on_feedback)
        if not handle.accepted:
            return MotionResult(False, 'rejected', f"action '{action}' rejected the trajectory")
        timeout = trajectory.duration * names.execute_slowdown + names.execute_margin
        try:
            answer = waiter.result(handle, action, timeout)
        except RemoteCallError as exc:
            if action_server_count(self.node, action) > 0:  # a dead server needs no cancel
                self._stop(handle, action)
            outcome = 'cancelled' if waiter.should_cancel() else 'failed'
            return MotionResult(False, outcome, str(exc))
        result = answer.result
        return MotionResult(bool(result.success), 'done' if result.success else 'failed',
                            result.message, float(result.duration))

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

