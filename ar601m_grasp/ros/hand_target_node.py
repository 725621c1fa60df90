"""The hand_target node: a handle and the current joint state in, palm target poses out.

Service ``compute_hand_target`` (ar601m_grasp_interfaces/srv/ComputeHandTarget): the handle
(in the robot's base frame) and the current JointState (the arm's joints) -> candidate palm
target and pre-grasp poses (PoseStamped, quaternion x, y, z, w), the paper's displacement
A - B, best first. Parameters (HandTargetParameters): ``robot.*`` (RobotConfig, read-only),
``target.*`` (HandTargetConfig) and ``fingers.*`` (FingerSolverConfig: the pinch sets the
orientation); defaults in config/hand_target.yaml. The ``target.*`` defaults are the
ROS-free pipeline's (``ar601m_grasp.pipeline.pipeline_target_config``: its pre-grasp
distance, table clearance, axial margin, preshape and IK-check limits, each measured there),
so that the Grasp action aims where ``ar601m-grasp trial`` does; as there, each preshape
clearance is tried in turn (``fallback_preshape_clearances``) and the IK solutions are checked
for collisions in the planner's scene (``scene.*``, the arm_planner's SceneConfig) with the
hand in that preshape and the handle as the object; the answer's ``preshape`` is that
shape (the active finger joints), for the hand to approach with. A failure is an answer
with success = false and the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from ar601m_grasp_interfaces.msg import HandTarget as HandTargetMsg
from ar601m_grasp_interfaces.srv import ComputeHandTarget
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ar601m_grasp.grasp.config import (
    FingerSolverConfig,
    HandTargetConfig,
    RobotConfig,
)
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.target import HandTarget
from ar601m_grasp.perception import Handle
from ar601m_grasp.pipeline.config import (
    FALLBACK_PREGRASP_DISTANCE_M,
    PRESHAPE_CLEARANCES_M,
    pipeline_target_config,
)
from ar601m_grasp.pipeline.target import checked_hand_target, prepare_hand_target
from ar601m_grasp.planning.cache import PlannerCache
from ar601m_grasp.planning.config import SceneConfig as PlanningSceneConfig
from ar601m_grasp.planning.scene import PlanningScene
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.ros.conversions import (
    array_to_vector3,
    arrays_to_joint_state,
    matrix_to_pose_stamped,
    pick_joint_positions,
)
from ar601m_grasp.ros.handle_msgs import handle_from_msg
from ar601m_grasp.ros.parameters import declare_from_dataclass, read_config
from ar601m_grasp.ros.safe_callbacks import service_callback
from ar601m_grasp.ros.spin import run_node

NODE_NAME = 'hand_target'
SERVICE_NAME = 'compute_hand_target'


@dataclass(frozen=True)
class HandTargetParameters:
    """All parameters of the hand_target node (config/hand_target.yaml): robot.*, target.*
    (the pipeline's HandTargetConfig) and fingers.* (the pinch sets the orientation).

    The target's defaults are the pipeline's (ar601m_grasp.pipeline.config), so that the
    node and the in-process pipeline aim alike.
    """

    robot: RobotConfig = field(default_factory=RobotConfig)
    target: HandTargetConfig = field(default_factory=pipeline_target_config)
    fingers: FingerSolverConfig = field(default_factory=FingerSolverConfig)
    scene: PlanningSceneConfig = field(default_factory=PlanningSceneConfig)
    fallback_preshape_clearances: tuple[float, ...] = field(
        default=PRESHAPE_CLEARANCES_M[1:], metadata={
            'description': 'target.preshape_clearance values tried in turn when no palm '
                           'orientation reaches the handle with it (the pipeline does the '
                           "same: a narrower hand fits above the ladle's low handle) [m]",
            'range': (0.0, 1.0)})
    fallback_pregrasp_distance: float = field(
        default=FALLBACK_PREGRASP_DISTANCE_M, metadata={
            'description': 'when no preshape finds a pose, each is tried again with the '
                           'pre-grasp this far back, where shorter than target.'
                           'pregrasp_distance (the pipeline does the same: short cans reach '
                           'no pre-grasp 0.12 m back); 0: no second try [m]',
            'range': (0.0, 1.0)})

def load_hand(config: RobotConfig) -> HandKinematics:
    """The robot model and its hand for a RobotConfig (empty urdf_path: the shipped robot)."""
    model = RobotModel(config.urdf_path or None, palm_frame=config.palm_frame,
                       tip_frames=config.tip_frames)
    return HandKinematics.from_model(model)


def target_to_msgs(result: HandTarget, *, frame_id: str, stamp,
                   arm_joint_names: tuple[str, ...] = ()) -> list[HandTargetMsg]:
    """One HandTarget message per candidate, best first (with its IK solution over
    ``arm_joint_names`` where it has one)."""
    messages = []
    for candidate in result.candidates:
        ik = JointState()
        if candidate.q_target is not None and arm_joint_names:
            ik = arrays_to_joint_state(arm_joint_names, np.asarray(candidate.q_target),
                                       stamp=stamp)
        messages.append(HandTargetMsg(ik_solution=ik,
            palm_target=matrix_to_pose_stamped(candidate.T_base_palm, frame_id=frame_id,
                                               stamp=stamp),
            palm_pregrasp=matrix_to_pose_stamped(candidate.T_base_pregrasp, frame_id=frame_id,
                                                 stamp=stamp),
            displacement=array_to_vector3(result.displacement), score=float(candidate.score),
            reachable=bool(candidate.reachable)))
    return messages


class HandTargetNode(Node):
    """Answers ComputeHandTarget with ar601m_grasp.grasp.target.compute_hand_target."""

    # The config dataclass its parameter file (graph.NodeSpec.params_file) mirrors.
    PARAMETERS: type = HandTargetParameters

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        config = declare_from_dataclass(self, HandTargetParameters)
        self.robot_config = config.robot  # read-only parameters
        self.hand = load_hand(self.robot_config)
        prepare_hand_target(self.hand, (config.target,))
        self._planners: dict[PlanningSceneConfig, PlannerCache] = {}  # by scene config
        self.service = self.create_service(ComputeHandTarget, SERVICE_NAME, self._on_request)
        self.get_logger().info(f'ready: {SERVICE_NAME} for {self.hand.model.path.name}')

    @service_callback  # any failure is answered: success = false and the reason
    def _on_request(self, request: ComputeHandTarget.Request,
                    response: ComputeHandTarget.Response) -> ComputeHandTarget.Response:
        frame = self.robot_config.base_frame
        handle = handle_from_msg(request.handle, base_frame=frame)
        q = pick_joint_positions(request.joint_state, self.hand.model.arm_joint_names)
        config = read_config(self, HandTargetParameters)  # updates apply per request
        result = self._compute(handle, q, config)
        stamp = self.get_clock().now().to_msg()
        response.candidates = target_to_msgs(result, frame_id=frame, stamp=stamp,
                                             arm_joint_names=self.hand.model.arm_joint_names)
        response.best = response.candidates[0]
        response.preshape = arrays_to_joint_state(self.hand.model.finger_active_names,
                                                  np.asarray(result.preshape_active),
                                                  stamp=stamp)
        response.success = True
        response.message = result.message
        return response

    def _compute(self, handle: Handle, q: np.ndarray, config: HandTargetParameters
                 ) -> HandTarget:
        """compute_hand_target with target.preshape_clearance, then each fallback in turn,
        the IK solutions checked in the planning scene with the hand in that preshape."""
        configs = [replace(config.target, preshape_clearance=clearance) for clearance in
                   (config.target.preshape_clearance, *config.fallback_preshape_clearances)]
        fallback = config.fallback_pregrasp_distance or None
        return checked_hand_target(self.hand, handle, q, configs=configs,
                                   finger_config=config.fingers,
                                   fallback_pregrasp_distance=fallback,
                                   scene_for=lambda shape: self._scene(config.scene, shape))

    def _scene(self, scene_config: PlanningSceneConfig, shape: np.ndarray) -> PlanningScene:
        """The planner's collision scene with the hand shaped by ``shape`` (5,) [rad], from
        the planner cache the in-process solvers use too (the same shape, the same scene)."""
        if scene_config not in self._planners:
            self._planners = {scene_config: PlannerCache(self.hand.model, scene_config)}
        return self._planners[scene_config].for_shape(shape).scene


def main(args: list[str] | None = None) -> int:
    """``ros2 run ar601m_grasp hand_target``: spin the node until Ctrl-C."""
    return run_node(HandTargetNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
