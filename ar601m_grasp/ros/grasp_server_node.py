"""The grasp_server node: the whole grasp as one ROS 2 action (ar601m_grasp_interfaces/Grasp).

Every stage is a call to another node, so each node may run in a process (or on a machine) of
its own: the hand approaches with the shape the hand target's answer carries (``preshape``,
the one its collision checks assumed), and the finger_solver closes the hand at the palm
pose asked (the best candidate's, then the one that planned). Measured at the default poses:
the open hand let the ladle slip in every grasp, and fingers solved at a default pose
closed the bottle's pinky on nothing and pushed the bottle out of the pinch.

- 'perceive': ``detect_handles`` (DetectHandles, use_latest: the detector's latest cloud);
- 'select': the goal's handle (MODE_BEST: the first; MODE_INDEX: ``handle_index``;
  MODE_REGION: the one nearest ``region_center`` within ``region_radius``, base_link [m]);
- 'target': ``compute_hand_target`` (ComputeHandTarget: the handle and the latest
  /joint_states);
- 'fingers': ``solve_fingers`` (SolveFingers: the handle, the best candidate's palm pose),
  the hand's verdict there;
- 'plan': ``plan_arm`` (PlanArm: a candidate's palm_target, its palm_pregrasp backed off to
  each of ``pregrasp_distances``, the current arm joints and the hand in its approach shape):
  the reachable candidates in turn, best first, until one plans within ``max_motion_time``;
  then ``solve_fingers`` at the palm pose that planned (the result's ``fingers``);
- 'approach': ``execute_trajectory`` (ExecuteTrajectory): the hand to its approach shape
  (the hand target's answer's ``preshape``: the shape its collision checks assumed, as the
  pipeline does), then the plan's arm trajectory up to the grasp (the sample equal to
  PlanArm's goal_state, where it rests);
- 'close': the five active finger joints to those angles (+ ``squeeze`` on the thumb and
  index, + ``wrap_squeeze`` on the others for an upright round handle);
- 'lift': the rest of the arm trajectory (the planner's lift segment);
- 'hold': the arm held where the lift ended for ``hold_time``, as a trajectory (a single
  point at ``hold_time``), so that the robot's own controller times it (the simulated time
  in the sim, whatever its pace), then ``get_ground_truth`` (GetGroundTruth) for the verdict
  (lift_height >= ``min_lift``, slip < ``max_slip``, lifted).

Every wait is bounded by a parameter (GraspServerConfig, config/grasp_server.yaml) and by the
goal's time budget: a server that is not there, or does not answer in time, ends the goal with
success = false, failed_stage set and a message naming it. Cancelling the goal cancels the
running ExecuteTrajectory goal (the sim holds the arm where it stopped) and ends the goal
canceled. Threads: the action, the clients and the subscription share a Reentrant group on a
multi-threaded executor; the goal's callback waits on futures with events, never spins.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from ar601m_grasp_interfaces.action import ExecuteTrajectory, Grasp
from ar601m_grasp_interfaces.msg import HandTarget as HandTargetMsg
from ar601m_grasp_interfaces.msg import StageTiming
from ar601m_grasp_interfaces.srv import (
    ComputeHandTarget,
    DetectHandles,
    GetGroundTruth,
    PlanArm,
    SolveFingers,
)
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.client import Client
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ar601m_grasp.errors import GraspError
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.ros.conversions import (
    JointTrajectoryArrays,
    msg_to_trajectory,
    pick_joint_positions,
    point_to_array,
    trajectory_to_msg,
)
from ar601m_grasp.ros.grasp_goal import (
    STAGES,
    GraspServerConfig,
    GraspStageError,
    backed_off,
    choose_handle,
    split_at_goal,
)
from ar601m_grasp.ros.grasp_hand import close_angles, start_state
from ar601m_grasp.ros.parameters import declare_from_dataclass, read_config
from ar601m_grasp.ros.spin import run_node

NODE_NAME = 'grasp_server'
# Slice of every wait, so that a cancel request is seen this soon [s].
POLL_PERIOD = 0.05
# Executor threads of main(): the goal's callback waits while others deliver its answers.
EXECUTOR_THREADS = 4


class GraspServerNode(Node):
    """Serves Grasp by calling the other nodes; see the module docstring."""

    # The config dataclass its parameter file (graph.NodeSpec.params_file) mirrors.
    PARAMETERS: type = GraspServerConfig

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.config: GraspServerConfig = declare_from_dataclass(self, GraspServerConfig)
        config = self.config
        self.model = RobotModel()
        self._group = ReentrantCallbackGroup()
        self._joint_state: JointState | None = None
        self._busy = threading.Lock()  # one grasp at a time: there is one arm
        self.shutting_down = False
        group = self._group
        self.create_subscription(JointState, config.joint_states_topic, self._on_joint_state,
                                 10, callback_group=group)
        self._service_clients: dict[str, Client] = {
            'perceive': self.create_client(DetectHandles, config.detect_service,
                                           callback_group=group),
            'target': self.create_client(ComputeHandTarget, config.target_service,
                                         callback_group=group),
            'fingers': self.create_client(SolveFingers, config.fingers_service,
                                          callback_group=group),
            'plan': self.create_client(PlanArm, config.plan_service, callback_group=group),
            'hold': self.create_client(GetGroundTruth, config.ground_truth_service,
                                       callback_group=group)}
        self._execute: ActionClient = ActionClient(
            self, ExecuteTrajectory, config.execute_action, callback_group=group)
        self._action = ActionServer(
            self, Grasp, config.action_name, execute_callback=self._on_goal,
            goal_callback=self._on_goal_request,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT, callback_group=group)
        self.get_logger().info(f'ready: action {config.action_name}')

    def destroy_node(self) -> None:
        self.shutting_down = True  # a running goal ends (aborted) at its next wait slice
        if self._busy.acquire(timeout=self.config.cancel_timeout + 1.0):
            self._busy.release()
        self._action.destroy()
        self._execute.destroy()
        super().destroy_node()

    def _on_joint_state(self, msg: JointState) -> None:
        self._joint_state = msg

    def _on_goal_request(self, _goal) -> GoalResponse:
        if self._busy.locked():
            self.get_logger().warning('goal rejected: a grasp is already running')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    # --- the goal -------------------------------------------------------------------------
    def _on_goal(self, goal_handle) -> Grasp.Result:
        with self._busy:
            config = read_config(self, GraspServerConfig)  # updates apply per goal
            run = _GraspRun(self, config, goal_handle)
            result = run.result
            try:
                run.execute()
                result.success = run.verdict_ok
                result.message = run.verdict
            except GraspError as exc:
                # A GraspError of ours, else a malformed answer of another node.
                failure = exc if isinstance(exc, GraspStageError) else GraspStageError(
                    run.stage or STAGES[0], f'{type(exc).__name__}: {exc}')
                result.success, result.failed_stage = False, failure.stage
                result.message = str(failure)
                run.record(failure.stage, False, failure.message)
                if failure.canceled:
                    goal_handle.canceled()
                    self.get_logger().info(result.message)
                    return result
            if result.success:
                goal_handle.succeed()
                self.get_logger().info(result.message)
            else:
                goal_handle.abort()
                self.get_logger().warning(result.message)
            return result


class _GraspRun:
    """One goal's stages; fills ``result`` as they run."""

    def __init__(self, node: GraspServerNode, config: GraspServerConfig, goal_handle) -> None:
        self.node, self.config, self.goal_handle = node, config, goal_handle
        self.goal: Grasp.Goal = goal_handle.request
        budget = self.goal.timeout if self.goal.timeout > 0.0 else config.default_timeout
        self.deadline = time.monotonic() + budget
        self.result = Grasp.Result()
        self.verdict_ok, self.verdict = False, ''
        self._stage, self._stage_start = '', time.monotonic()

    # --- bookkeeping ----------------------------------------------------------------------
    @property
    def stage(self) -> str:
        """The stage running now ('' between stages)."""
        return self._stage

    def begin(self, stage: str, detail: str) -> None:
        if self.goal_handle.is_cancel_requested:
            raise GraspStageError(stage, 'canceled before the stage began', canceled=True)
        if time.monotonic() > self.deadline:
            raise GraspStageError(stage, 'the goal ran out of time before the stage began')
        self._stage, self._stage_start = stage, time.monotonic()
        feedback = Grasp.Feedback(stage=stage, detail=detail,
                                  progress=float(STAGES.index(stage)) / len(STAGES))
        self.goal_handle.publish_feedback(feedback)

    def record(self, stage: str, success: bool, message: str) -> None:
        seconds = time.monotonic() - self._stage_start if stage == self._stage else 0.0
        self.result.timings.append(StageTiming(stage=stage, seconds=seconds, success=success,
                                               message=message))
        self._stage = ''

    def _wait(self, future, stage: str, what: str, timeout: float, *,
              cancellable: bool = True):
        """The future's result within ``timeout`` (and the deadline); GraspStageError otherwise."""
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        limit = min(time.monotonic() + timeout, self.deadline)
        while not done.wait(POLL_PERIOD):
            if cancellable and self.goal_handle.is_cancel_requested:
                raise GraspStageError(stage, f'canceled while waiting for {what}', canceled=True)
            if cancellable and self.node.shutting_down:
                raise GraspStageError(stage, f'the node shut down while waiting for {what}')
            if time.monotonic() > limit:
                future.cancel()
                raise GraspStageError(stage, f'{what} did not answer within {timeout:.1f} s '
                                      '(or the goal ran out of time)')
        return future.result()

    def _ready(self, is_ready, stage: str, what: str) -> None:
        limit = time.monotonic() + self.config.server_wait
        while not is_ready():
            if time.monotonic() > limit:
                raise GraspStageError(stage, f'{what} is not available (waited '
                                      f'{self.config.server_wait:.1f} s): is its node '
                                      'running?')
            time.sleep(POLL_PERIOD)

    def call(self, stage: str, request, timeout: float, *, service: str | None = None):
        """Call the service of ``service`` (default: of ``stage``) for ``stage``; a failed
        or missing answer is a GraspStageError of ``stage``."""
        client = self.node._service_clients[service or stage]
        what = f"service '{client.srv_name}'"
        self._ready(client.service_is_ready, stage, what)
        response = self._wait(client.call_async(request), stage, what, timeout)
        if not response.success:
            raise GraspStageError(stage, f'{what} failed: {response.message}', answered=True)
        return response

    # --- stages ---------------------------------------------------------------------------
    def execute(self) -> None:
        config, result = self.config, self.result
        self.begin('perceive', 'detecting handles in the latest cloud')
        detected = self.call('perceive', DetectHandles.Request(use_latest=True),
                             config.detect_timeout)
        handles = list(detected.handles.handles)
        self.record('perceive', True, detected.message)

        self.begin('select', f'{len(handles)} handle(s)')
        index, result.handle = choose_handle(self.goal, handles)
        center = np.round(point_to_array(result.handle.center), 3).tolist()
        self.record('select', True, f'handle {index} of {len(handles)} at {center} m')

        self.begin('target', 'computing the palm target')
        joints = self._joints('target')
        target = self.call('target', ComputeHandTarget.Request(
            handle=result.handle, joint_state=joints), config.target_timeout)
        if not target.best.reachable:
            raise GraspStageError('target', f'the palm target is out of reach: {target.message}')
        result.target = target.best
        self.record('target', True, target.message)

        try:
            shape = pick_joint_positions(target.preshape, self.node.model.finger_active_names)
        except GraspError as exc:
            raise GraspStageError('target', f'the answer has no usable approach shape '
                                            f'(preshape): {exc}', answered=True) from exc

        self.begin('fingers', 'solving the fingers at the best palm pose')
        fingers = self.call('fingers', SolveFingers.Request(
            handle=result.handle, palm_pose=target.best.palm_target), config.fingers_timeout)
        result.fingers = fingers.solution
        self.record('fingers', True, fingers.message)

        reachable = [c for c in target.candidates if c.reachable] or [target.best]
        reachable = reachable[:config.max_plan_candidates]
        self.begin('plan', f'planning the arm to {len(reachable)} palm candidate(s)')
        plan, result.target, arrays, failed = self._plan(reachable, shape)
        result.arm_trajectory = plan.trajectory
        try:
            goal_q = pick_joint_positions(plan.goal_state, arrays.joint_names)
        except GraspError as exc:
            raise GraspStageError('plan', f'the plan is malformed: {exc}') from exc
        approach, lift = split_at_goal(arrays, list(arrays.joint_names), goal_q)
        earlier = f'; after {len(failed)} failed: ' + '; '.join(failed) if failed else ''
        # The fingers at the palm pose that planned: the finger_solver's answer above was
        # for the best candidate, asked again only if another one planned.
        if result.target.palm_target != target.best.palm_target:
            fingers = self.call('plan', SolveFingers.Request(
                handle=result.handle, palm_pose=result.target.palm_target),
                config.fingers_timeout, service='fingers')
            result.fingers = fingers.solution
        self.record('plan', True, f'{plan.message} ({plan.planning_time:.2f} s){earlier}; '
                                  f'fingers at the planned palm pose: {fingers.message}')

        hand = self.node.model.finger_active_names
        self.begin('approach', 'shaping the hand, moving the arm to the grasp')
        self.move('approach', JointTrajectoryArrays(
            hand, np.array([config.preshape_time]), shape[None, :]))
        self.move('approach', approach)
        self.record('approach', True, f'arm at the grasp after {approach.times[-1]:.2f} s')

        self.begin('close', 'closing the fingers')
        closed = close_angles(self.node.model, result.fingers.active_angles, config.squeeze,
                              result.handle, config.wrap_squeeze)
        self.move('close', JointTrajectoryArrays(hand, np.array([config.close_time]),
                                                 closed[None, :]))
        self.record('close', True, 'fingers closed')

        if not self.goal.lift:
            self.verdict_ok, self.verdict = True, 'grasped (no lift asked)'
            return
        self.begin('lift', 'lifting')
        if lift is None:
            raise GraspStageError('lift', 'the plan has no lift segment after the grasp')
        self.move('lift', lift)
        self.record('lift', True, f'palm raised by {config.lift_height:.3f} m')

        self.begin('hold', f'holding {config.hold_time:.1f} s')
        if config.hold_time > 0.0:
            self.move('hold', JointTrajectoryArrays(lift.joint_names,
                                                    np.array([config.hold_time]),
                                                    lift.positions[-1:]))
        truth = self.call('hold', GetGroundTruth.Request(), config.ground_truth_timeout)
        result.lift_height, result.slip = truth.lift_height, truth.slip
        held = (truth.lifted and truth.lift_height >= config.min_lift
                and bool(truth.slip < config.max_slip))
        verdict = (f'object rose {truth.lift_height:.3f} m (>= {config.min_lift} m needed), '
                   f'slip {truth.slip:.4f} m (< {config.max_slip} m), lifted: {truth.lifted}')
        if not held:
            raise GraspStageError('hold', f'not held: {verdict}')
        self.record('hold', True, verdict)
        self.verdict_ok, self.verdict = True, f'grasped and held: {verdict}'

    def _plan(self, candidates: list[HandTargetMsg], shape: np.ndarray
              ) -> tuple[PlanArm.Response, HandTargetMsg, JointTrajectoryArrays, list[str]]:
        """The first candidate that plans within ``max_motion_time`` (its plan, itself, the
        trajectory, why the ones before failed); GraspStageError('plan') with every
        candidate's reason otherwise. The planner gets the hand in its approach ``shape``
        (5,) [rad] in the start state, so that it checks the hand that will move."""
        config, reasons = self.config, []
        attempts = [(d, k, c) for d in config.pregrasp_distances
                    for k, c in enumerate(candidates)]
        for distance, k, candidate in attempts:
            pregrasp = backed_off(candidate.palm_target, candidate.palm_pregrasp, distance)
            try:
                plan = self.call('plan', PlanArm.Request(
                    target=candidate.palm_target, pregrasp=pregrasp,
                    start_state=start_state(self.node.model, self._joints('plan'), shape),
                    timeout=config.plan_budget,
                    lift_height=config.lift_height if self.goal.lift else 0.0),
                    config.plan_timeout)
            except GraspStageError as exc:
                if exc.canceled or not exc.answered:
                    raise  # canceled, not there, or no answer: no use trying the others
                reasons.append(f'candidate {k} at {distance:.3f} m: {exc.message}')
                continue
            try:
                arrays = msg_to_trajectory(plan.trajectory)
            except GraspError as exc:
                raise GraspStageError('plan', f'the plan is malformed: {exc}') from exc
            if arrays.times[-1] > config.max_motion_time:
                reasons.append(f'candidate {k} at {distance:.3f} m: the trajectory lasts '
                               f'{arrays.times[-1]:.1f} s (> max_motion_time '
                               f'{config.max_motion_time:.1f} s)')
                continue
            used = HandTargetMsg(palm_target=candidate.palm_target, palm_pregrasp=pregrasp,
                                 displacement=candidate.displacement, score=candidate.score,
                                 reachable=candidate.reachable)
            return plan, used, arrays, reasons
        raise GraspStageError('plan', f'no arm plan for {len(candidates)} palm candidate(s) at '
                              f'pre-grasp distances {list(config.pregrasp_distances)} m: '
                              + '; '.join(reasons))

    def _joints(self, stage: str) -> JointState:
        limit = time.monotonic() + self.config.joint_state_wait
        while self.node._joint_state is None:
            if time.monotonic() > limit:
                raise GraspStageError(stage, f"no message on '{self.config.joint_states_topic}' "
                                      f'within {self.config.joint_state_wait:.1f} s: is the '
                                      'sim (or the robot driver) running?')
            time.sleep(POLL_PERIOD)
        return self.node._joint_state

    def move(self, stage: str, motion: JointTrajectoryArrays) -> None:
        """Run one trajectory on ``execute_trajectory``; a cancel request cancels it."""
        config, client = self.config, self.node._execute
        what = f"action '{config.execute_action}'"
        self._ready(client.server_is_ready, stage, what)
        goal = ExecuteTrajectory.Goal(trajectory=_trajectory_msg(motion))
        handle = self._wait(client.send_goal_async(goal), stage, what, config.server_wait
                            + config.execute_margin)
        if not handle.accepted:
            raise GraspStageError(stage, f'{what} rejected the trajectory')
        timeout = float(motion.times[-1]) * config.execute_slowdown + config.execute_margin
        try:
            answer = self._wait(handle.get_result_async(), stage, what, timeout)
        except GraspStageError as exc:
            self._stop(handle, stage, what)
            raise exc
        if not answer.result.success:
            raise GraspStageError(stage, f'{what} failed: {answer.result.message}')

    def _stop(self, handle, stage: str, what: str) -> None:
        """Cancel a running motion and wait (bounded) until it has stopped."""
        try:
            self._wait(handle.cancel_goal_async(), stage, f'the cancel of {what}',
                       self.config.cancel_timeout, cancellable=False)
            self._wait(handle.get_result_async(), stage, f'{what} to stop',
                       self.config.cancel_timeout, cancellable=False)
        except GraspStageError as exc:
            self.node.get_logger().error(f'{stage}: the motion may still run: {exc.message}')


def _trajectory_msg(motion: JointTrajectoryArrays) -> JointTrajectory:
    return trajectory_to_msg(motion, stamp=0.0)


def main(args: list[str] | None = None) -> int:
    """``ros2 run ar601m_grasp grasp_server``: spin the node until Ctrl-C."""
    return run_node(GraspServerNode, args, threads=EXECUTOR_THREADS)


if __name__ == '__main__':
    raise SystemExit(main())
