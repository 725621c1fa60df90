"""The arm_planner node: a palm target pose (+ start state, timeout) in, a timed trajectory out.

Service ``plan_arm`` (ar601m_grasp_interfaces/srv/PlanArm): target and optional pre-grasp
palm poses (PoseStamped in ``planning_frame``, quaternion x, y, z, w), the start JointState
(joints it lacks are taken from the latest ``joint_states`` message), a timeout (0: the
configured default) and a lift height -> a trajectory_msgs/JointTrajectory of the arm's
joints (positions, velocities, accelerations; stamp 0: start on receipt), the arm's state at
the grasp, the planning time, success and a message. The trajectory comes to rest at the
pre-grasp and at the grasp (the point equal to goal_state), where a caller closes the hand.
The hand keeps its shape while the arm moves: the collision scene holds the hand as the start
state's active finger joints give it (a caller that pre-shapes the hand for the approach puts
that shape there), else as the latest ``joint_states`` has it, else open.

The object to grasp is taken from the latest HandleArray on ``handles_topic`` (in
``planning_frame``; an empty frame_id is taken to mean it): the handle
whose centre lies nearest the target's pinch point (within ``object_match_distance``) enters
the collision scene as a cylinder (or box); none: the scene has only the robot and the table.

Parameters (ArmPlannerNodeConfig; defaults in config/arm_planner.yaml): ``scene.*``
(SceneConfig, with ``scene.table.*``), ``planner.*`` (PlannerConfig) and the names above;
updates apply to the next request. A failure is an answer with success = false.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from ar601m_grasp_interfaces.msg import HandleArray
from ar601m_grasp_interfaces.srv import PlanArm
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ar601m_grasp.errors import GraspError, InvalidInputError
from ar601m_grasp.pipeline.config import PipelineConfig
from ar601m_grasp.planning import ArmPlanner, PlannerConfig, SceneConfig, SceneObject
from ar601m_grasp.planning.cache import PlannerCache
from ar601m_grasp.planning.geometry import scene_object_from_handle, table_top
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.ros.conversions import (
    arrays_to_joint_state,
    joint_state_to_arrays,
    pick_joint_positions,
    pose_stamped_to_matrix,
    trajectory_to_msg,
)
from ar601m_grasp.ros.handle_msgs import handle_from_msg
from ar601m_grasp.ros.parameters import check_request_value, declare_from_dataclass, read_config
from ar601m_grasp.ros.safe_callbacks import service_callback, subscription_callback
from ar601m_grasp.ros.spin import run_node

NODE_NAME = 'arm_planner'
# A hand shape read from joint_states is rounded to this many decimals of a radian (measured
# finger angles jitter in the fourth), so that it does not build a planner per message.
MEASURED_SHAPE_DECIMALS = 2
# The most handles of one HandleArray taken into the scene: the detector keeps a handful;
# each is a collision object every planning check pays for.
MAX_SCENE_HANDLES = 64


@dataclass(frozen=True)
class ArmPlannerNodeConfig:
    """The node's parameters: names, the object matching, and the core's configs."""

    planning_frame: str = field(default='base_link', metadata={
        'description': 'frame of target poses, handles and trajectories (the URDF root)',
        'read_only': True})
    service_name: str = field(default='plan_arm', metadata={
        'description': 'name of the PlanArm service', 'read_only': True})
    joint_states_topic: str = field(default='joint_states', metadata={
        'description': 'JointState topic giving start joints a request leaves out',
        'read_only': True})
    handles_topic: str = field(default='handles', metadata={
        'description': 'HandleArray topic of the detected handles (the object to grasp)',
        'read_only': True})
    object_match_distance: float = field(default=0.05, metadata={
        'description': 'a handle whose centre lies this close to the target pinch point is '
                       'the object being grasped [m]', 'range': (0.0, 1.0)})
    scene: SceneConfig = field(default_factory=SceneConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)


class ArmPlannerNode(Node):
    """Answers PlanArm with ar601m_grasp.planning.ArmPlanner.plan_to_pose."""

    # The config dataclass its parameter file (graph.NodeSpec.params_file) mirrors.
    PARAMETERS: type = ArmPlannerNodeConfig

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.config = declare_from_dataclass(self, ArmPlannerNodeConfig)
        self.model = RobotModel()
        self._planners = PlannerCache(self.model, self.config.scene, self.config.planner)
        self.planner = self._planners.for_shape(self.model.open_hand())
        self._joint_state: JointState | None = None
        self._objects: list[SceneObject] = []
        self.create_subscription(JointState, self.config.joint_states_topic,
                                 self._on_joint_state, 10)
        self.create_subscription(HandleArray, self.config.handles_topic, self._on_handles, 10)
        self.service = self.create_service(PlanArm, self.config.service_name, self._on_request)
        self.get_logger().info(f'ready: {self.config.service_name} in '
                               f'{self.config.planning_frame}')

    @subscription_callback
    def _on_joint_state(self, msg: JointState) -> None:
        self._joint_state = msg

    @subscription_callback
    def _on_handles(self, msg: HandleArray) -> None:
        if msg.header.frame_id not in ('', self.config.planning_frame):
            self.get_logger().warning(
                f"handles in frame '{msg.header.frame_id}' ignored; expected "
                f"'{self.config.planning_frame}'")
            return
        if len(msg.handles) > MAX_SCENE_HANDLES:
            self.get_logger().warning(f'{len(msg.handles)} handles ignored: at most '
                                      f'{MAX_SCENE_HANDLES} are taken into the scene')
            return
        objects = []
        for handle in msg.handles:
            try:
                objects.append(scene_object_from_handle(
                    handle_from_msg(handle, base_frame=self.config.planning_frame),
                    floor=table_top(self.config.scene)))
            except GraspError as exc:
                self.get_logger().warning(f'handle ignored: {exc}')
        self._objects = objects

    @service_callback  # any failure is answered: success = false and the reason
    def _on_request(self, request: PlanArm.Request,
                    response: PlanArm.Response) -> PlanArm.Response:
        frame = self.config.planning_frame
        self._update_config()
        T_target = pose_stamped_to_matrix(request.target, expected_frame=frame)
        T_pregrasp = (None if not request.pregrasp.header.frame_id else
                      pose_stamped_to_matrix(request.pregrasp, expected_frame=frame))
        # Each within its parameter's range (0: the configured budget, no lift).
        timeout = None if request.timeout == 0.0 else check_request_value(
            'PlanArm timeout', request.timeout, PlannerConfig, 'timeout')
        lift_height = check_request_value('PlanArm lift_height', request.lift_height,
                                          PipelineConfig, 'lift_height')
        start, hand = self._start(request.start_state)
        planner = self._planner_for(hand)
        target_object: SceneObject | None
        if request.use_handle:
            target_object = scene_object_from_handle(
                handle_from_msg(request.handle, base_frame=frame),
                floor=table_top(planner.scene.config))
        else:
            target_object = planner.nearest_object(
                self._objects, T_target, max_distance=self.config.object_match_distance)
        seeds = ((pick_joint_positions(request.ik_seed, self.model.arm_joint_names),)
                 if request.ik_seed.name else ())
        result = planner.plan_to_pose(
            start, T_target, T_pregrasp=T_pregrasp, lift_height=lift_height, timeout=timeout,
            target_object=target_object, ik_seeds=seeds)
        response.success = result.success
        response.message = result.message
        response.planning_time = float(result.planning_time)
        trajectory = result.trajectory
        if not result.success:
            self.get_logger().warning(result.message)
            return response
        assert trajectory is not None and result.goal_q is not None  # success guarantees them
        response.trajectory = trajectory_to_msg(trajectory, stamp=0.0, frame_id=frame)
        response.goal_state = arrays_to_joint_state(
            result.joint_names, result.goal_q, stamp=self.get_clock().now().to_msg())
        return response

    def _update_config(self) -> None:
        """Rebuild the planners when a parameter changed since the last request."""
        config = read_config(self, ArmPlannerNodeConfig)
        if config != self.config:
            self._planners = PlannerCache(self.model, config.scene, config.planner)
            self.planner = self._planners.for_shape(self.model.open_hand())
            self.config = config

    def _planner_for(self, finger_active: np.ndarray) -> ArmPlanner:
        """The planner whose scene holds the hand shaped by ``finger_active`` (5,) [rad]."""
        return self._planners.for_shape(finger_active)

    def _start(self, msg: JointState) -> tuple[np.ndarray, np.ndarray]:
        """The arm's start joints and the hand's active finger angles (5,) [rad]: the
        request's, completed from the latest joint_states (the hand: else open)."""
        names = self.model.arm_joint_names
        given = dict(zip(*joint_state_to_arrays(msg))) if msg.name else {}
        current = (dict(zip(*joint_state_to_arrays(self._joint_state)))
                   if self._joint_state is not None else {})
        missing = [name for name in names if name not in given]
        given.update({name: current[name] for name in missing if name in current})
        missing = [name for name in names if name not in given]
        if missing:
            raise InvalidInputError(
                f'start_state lacks joints {missing} and no {self.config.joint_states_topic} '
                'message has them; give them in start_state or publish the joint states')
        fingers = self.model.finger_active_names
        hand = self.model.open_hand()
        if all(name in current for name in fingers):
            hand = np.round([current[name] for name in fingers], MEASURED_SHAPE_DECIMALS)
        if all(name in given for name in fingers):  # the request's hand wins, exact
            hand = np.array([given[name] for name in fingers], dtype=float)
        hand = np.clip(hand, self.model.finger_lower, self.model.finger_upper)
        return np.array([given[name] for name in names], dtype=float), hand


def main(args: list[str] | None = None) -> int:
    """``ros2 run ar601m_grasp arm_planner``: spin the node until Ctrl-C."""
    return run_node(ArmPlannerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
