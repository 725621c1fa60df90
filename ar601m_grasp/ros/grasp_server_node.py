"""The grasp_server node: the grasp as one ROS 2 action (ar601m_grasp_interfaces/Grasp).

It runs the package's one grasp sequence (ar601m_grasp.pipeline.sequence) with both of its
ports on the graph (ros.graph_robot): the computing stages are the handle_detector,
hand_target, finger_solver and arm_planner nodes' services, the robot is ``joint_states``
and two control_msgs/FollowJointTrajectory actions, ``arm_controller/follow_joint_trajectory``
and ``hand_controller/follow_joint_trajectory`` (the sim node, or a real arm's ros2_control
joint_trajectory_controllers: the names are parameters). So the action
chooses, plans and judges exactly as ``ar601m-grasp trial`` does in one process. The verdict
is the robot's own (the fingers still held by the object after the hold); a simulator's ground
truth is not asked.

Goals: one at a time, accepted atomically (a goal sent while another runs is rejected, with
the reason logged). Feedback: each stage as it begins, and the fraction of every motion done.
A cancel stops the running motion where it is and ends the goal canceled. Every wait is bounded
by a parameter (GraspServerConfig, config/grasp_server.yaml) and by the goal's time budget.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field, fields

from ar601m_grasp_interfaces.action import Grasp
from ar601m_grasp_interfaces.msg import HandTarget as HandTargetMsg
from ar601m_grasp_interfaces.msg import StageTiming
from ar601m_grasp_interfaces.srv import ComputeHandTarget, DetectHandles, PlanArm, SolveFingers
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.client import Client
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ar601m_grasp.config_fields import param as _param
from ar601m_grasp.errors import GraspError
from ar601m_grasp.pipeline.config import PipelineConfig
from ar601m_grasp.pipeline.selection import HandleSelection
from ar601m_grasp.pipeline.sequence import GraspOutcome, GraspSequence
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.ros.conversions import (
    array_to_vector3,
    arrays_to_joint_state,
    matrix_to_pose_stamped,
    point_to_array,
    trajectory_to_msg,
)
from ar601m_grasp.ros.graph_robot import (
    GraphNames,
    LatestJointState,
    RemoteFingerSolution,
    RemoteSolvers,
    RosGraphRobot,
    Waiter,
)
from ar601m_grasp.ros.handle_msgs import handle_to_msg
from ar601m_grasp.ros.parameters import declare_from_dataclass, read_config
from ar601m_grasp.ros.safe_callbacks import goal_callback, goal_request_callback
from ar601m_grasp.ros.spin import run_node

NODE_NAME = 'grasp_server'
# Executor threads of main(): the goal's callback waits while others deliver its answers.
EXECUTOR_THREADS = 4


@dataclass(frozen=True)
class GraspServerConfig:
    """The node's parameters: the names it calls, its waits, and the sequence's own."""

    action_name: str = _param('grasp', 'name of the Grasp action served', read_only=True)
    detect_service: str = _param('detect_handles', 'DetectHandles service', read_only=True)
    target_service: str = _param('compute_hand_target', 'ComputeHandTarget service',
                                 read_only=True)
    fingers_service: str = _param('solve_fingers', 'SolveFingers service', read_only=True)
    plan_service: str = _param('plan_arm', 'PlanArm service', read_only=True)
    arm_controller_action: str = _param(
        'arm_controller/follow_joint_trajectory', "the arm joints' control_msgs/"
        'FollowJointTrajectory action (a joint_trajectory_controller of the 7 arm joints)',
        read_only=True)
    hand_controller_action: str = _param(
        'hand_controller/follow_joint_trajectory', "the hand's FollowJointTrajectory action (a "
        'joint_trajectory_controller of the 5 active finger joints)', read_only=True)
    joint_states_topic: str = _param('joint_states', 'JointState topic of the current joints',
                                     read_only=True)
    base_frame: str = _param('base_link', "the robot's base frame", read_only=True)
    server_wait: float = _param(2.0, 'wait for a service or action server to appear [s]',
                                0.0, 60.0)
    joint_state_wait: float = _param(2.0, 'wait for a first joint_states message [s]',
                                     0.0, 60.0)
    detect_timeout: float = _param(10.0, 'wait for the detector to answer [s]', 0.1, 600.0)
    target_timeout: float = _param(10.0, 'wait for the hand target to answer [s]', 0.1, 600.0)
    fingers_timeout: float = _param(10.0, 'wait for the finger solver to answer [s]',
                                    0.1, 600.0)
    plan_timeout: float = _param(30.0, 'wait for the planner to answer [s]', 0.1, 600.0)
    execute_slowdown: float = _param(
        3.0, 'wall seconds allowed per second of a motion: the sim drops steps and runs slower '
             'than real time when the CPU is short [-]', 1.0, 100.0)
    execute_margin: float = _param(10.0, 'wait for a motion beyond its (slowed) duration [s]',
                                   0.1, 600.0)
    cancel_timeout: float = _param(3.0, 'wait for a cancelled motion to stop [s]', 0.1, 60.0)
    default_timeout: float = _param(180.0, "the whole grasp's budget when the goal gives 0 [s]",
                                    1.0, 3600.0)
    sequence: PipelineConfig = field(default_factory=PipelineConfig)

    def graph_names(self) -> GraphNames:
        """The clients' names and waits."""
        return GraphNames(**{f.name: getattr(self, f.name) for f in fields(GraphNames)})


def selection_of(goal: Grasp.Goal) -> HandleSelection:
    """The goal's handle selection (GraspError naming the valid modes otherwise)."""
    if goal.mode == Grasp.Goal.MODE_BEST:
        return HandleSelection()
    if goal.mode == Grasp.Goal.MODE_INDEX:
        return HandleSelection(index=int(goal.handle_index))
    if goal.mode == Grasp.Goal.MODE_REGION:
        return HandleSelection(point=tuple(point_to_array(goal.region_center)),
                               radius=float(goal.region_radius))
    raise GraspError(f'goal mode {goal.mode} is unknown; valid: MODE_BEST (0), MODE_INDEX (1), '
                     'MODE_REGION (2)')


class GraspServerNode(Node):
    """Serves Grasp with the grasp sequence on the graph; see the module docstring."""

    # The config dataclass its parameter file (graph.NodeSpec.params_file) mirrors.
    PARAMETERS: type = GraspServerConfig

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.config: GraspServerConfig = declare_from_dataclass(self, GraspServerConfig)
        config = self.config
        self.model = RobotModel()
        group = ReentrantCallbackGroup()
        self._goal_lock = threading.Lock()  # guards _running
        self._running = False  # one grasp at a time: there is one arm
        self._idle = threading.Event()
        self._idle.set()
        self.shutting_down = False
        self._joints = LatestJointState()
        self.create_subscription(JointState, config.joint_states_topic, self._joints, 10,
                                 callback_group=group)
        self._clients_by_stage: dict[str, Client] = {
            'perceive': self.create_client(DetectHandles, config.detect_service,
                                           callback_group=group),
            'target': self.create_client(ComputeHandTarget, config.target_service,
                                         callback_group=group),
            'fingers': self.create_client(SolveFingers, config.fingers_service,
                                          callback_group=group),
            'plan': self.create_client(PlanArm, config.plan_service, callback_group=group)}
        self._controllers: dict[str, ActionClient] = {
            name: ActionClient(self, FollowJointTrajectory, name, callback_group=group)
            for name in (config.arm_controller_action, config.hand_controller_action)}
        self._action = ActionServer(
            self, Grasp, config.action_name, execute_callback=self._on_goal,
            goal_callback=self._on_goal_request,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT, callback_group=group)
        self.get_logger().info(f'ready: action {config.action_name}')

    def destroy_node(self) -> None:
        self.shutting_down = True  # a running goal ends (aborted) at its next wait slice
        self._idle.wait(timeout=self.config.cancel_timeout + 1.0)
        self._action.destroy()
        for client in self._controllers.values():
            client.destroy()
        super().destroy_node()

    @goal_request_callback  # a failure here rejects the goal, with the reason logged
    def _on_goal_request(self, _goal) -> GoalResponse:
        with self._goal_lock:  # check and take in one step: two goals at once get one yes
            if self._running or self.shutting_down:
                self.get_logger().warning('goal rejected: a grasp is already running')
                return GoalResponse.REJECT
            self._running = True
            self._idle.clear()
        return GoalResponse.ACCEPT

    @goal_callback(Grasp)  # whatever it raises, the goal ends aborted with the reason
    def _on_goal(self, goal_handle) -> Grasp.Result:
        try:
            return self._grasp(goal_handle)
        finally:
            with self._goal_lock:
                self._running = False
                self._idle.set()

    def _grasp(self, goal_handle) -> Grasp.Result:
        config = read_config(self, GraspServerConfig)  # updates apply per goal
        goal: Grasp.Goal = goal_handle.request
        result = Grasp.Result()
        budget = goal.timeout if goal.timeout > 0.0 else config.default_timeout
        deadline = time.monotonic() + budget
        names = config.graph_names()
        waiter = Waiter(self, lambda: self.shutting_down)

        def should_cancel() -> bool:
            return bool(goal_handle.is_cancel_requested)

        waiter.begin_goal(should_cancel, deadline)
        robot = RosGraphRobot(self, self.model, names, waiter, self._joints, self._controllers)
        solvers = RemoteSolvers(self, self.model, names, waiter, self._clients_by_stage)
        sequence = GraspSequence(self.model, solvers, config.sequence)

        def on_stage(stage: str, detail: str, fraction: float) -> None:
            goal_handle.publish_feedback(Grasp.Feedback(stage=stage, detail=detail,
                                                        progress=float(fraction)))

        try:
            selection = selection_of(goal)
        except GraspError as exc:
            result.success, result.failed_stage = False, 'select'
            result.message = f'select: {exc}'
            goal_handle.abort()
            return result
        outcome = sequence.run(robot, selection, lift=bool(goal.lift), on_stage=on_stage,
                               should_cancel=should_cancel, deadline=deadline)
        self._fill(result, outcome, names.base_frame)
        if outcome.canceled:
            goal_handle.canceled()
            self.get_logger().info(result.message)
        elif outcome.success:
            goal_handle.succeed()
            self.get_logger().info(result.message)
        else:
            goal_handle.abort()
            self.get_logger().warning(result.message)
        return result

    def _fill(self, result: Grasp.Result, outcome: GraspOutcome, frame: str) -> None:
        """The action's result from the sequence's outcome."""
        result.success, result.failed_stage = outcome.success, outcome.failed_stage
        result.message = outcome.message
        result.lift_height = result.slip = math.nan  # the robot does not see the object's
        stamp = self.get_clock().now().to_msg()
        if outcome.handle is not None:
            result.handle = handle_to_msg(outcome.handle, Header(frame_id=frame, stamp=stamp))
        candidate = outcome.candidate or (outcome.target.reachable[0] if outcome.target
                                          is not None and outcome.target.reachable else None)
        if candidate is not None:
            result.target = HandTargetMsg(
                palm_target=matrix_to_pose_stamped(candidate.T_base_palm, frame_id=frame,
                                                   stamp=stamp),
                palm_pregrasp=matrix_to_pose_stamped(candidate.T_base_pregrasp,
                                                     frame_id=frame, stamp=stamp),
                score=float(candidate.score), reachable=bool(candidate.reachable))
            if outcome.target is not None and outcome.target.displacement is not None:
                result.target.displacement = array_to_vector3(outcome.target.displacement)
            if candidate.q_target is not None:
                result.target.ik_solution = arrays_to_joint_state(
                    self.model.arm_joint_names, candidate.q_target, stamp=stamp)
        if isinstance(outcome.fingers, RemoteFingerSolution):
            result.fingers = outcome.fingers.msg
        plan = outcome.plan
        if plan is not None and plan.trajectory is not None:
            result.arm_trajectory = trajectory_to_msg(plan.trajectory, stamp=0.0)
        result.timings = [StageTiming(stage=r.stage, seconds=float(r.seconds),
                                      success=r.success, message=r.message)
                          for r in outcome.records]


def main(args: list[str] | None = None) -> int:
    """``ros2 run ar601m_grasp grasp_server``: spin the node until Ctrl-C."""
    return run_node(GraspServerNode, args, threads=EXECUTOR_THREADS)


if __name__ == '__main__':
    raise SystemExit(main())
