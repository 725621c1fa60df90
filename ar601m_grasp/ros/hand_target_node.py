"""The hand_target node: a handle and the current joint state in, palm target poses out.

Service ``compute_hand_target`` (ar601m_grasp_interfaces/srv/ComputeHandTarget): the handle
(in the robot's base frame) and the current JointState (the arm's joints) -> candidate palm
target and pre-grasp poses (PoseStamped, quaternion x, y, z, w), the paper's displacement
A - B, best first. Parameters (HandTargetNodeConfig): ``robot.*`` (RobotConfig, read-only),
``target.*`` (HandTargetConfig) and ``fingers.*`` (FingerSolverConfig: the pinch sets the
orientation); defaults in config/hand_target.yaml. A failure is an answer with success =
false and the reason.
"""

from __future__ import annotations

from ar601m_grasp_interfaces.msg import HandTarget as HandTargetMsg
from ar601m_grasp_interfaces.srv import ComputeHandTarget
from rclpy.node import Node

from ar601m_grasp.errors import GraspError
from ar601m_grasp.grasp.config import HandTargetNodeConfig, RobotConfig
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.target import HandTarget, compute_hand_target, seed_table
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.ros.conversions import (
    array_to_vector3,
    matrix_to_pose_stamped,
    pick_joint_positions,
)
from ar601m_grasp.ros.handle_msgs import handle_from_msg
from ar601m_grasp.ros.parameters import declare_from_dataclass, read_config
from ar601m_grasp.ros.spin import run_node

NODE_NAME = 'hand_target'
SERVICE_NAME = 'compute_hand_target'


def load_hand(config: RobotConfig) -> HandKinematics:
    """The robot model and its hand for a RobotConfig (empty urdf_path: the shipped robot)."""
    model = RobotModel(config.urdf_path or None, palm_frame=config.palm_frame,
                       tip_frames=config.tip_frames)
    return HandKinematics.from_model(model)


def target_to_msgs(result: HandTarget, *, frame_id: str, stamp) -> list[HandTargetMsg]:
    """One HandTarget message per candidate, best first."""
    messages = []
    for candidate in result.candidates:
        messages.append(HandTargetMsg(
            palm_target=matrix_to_pose_stamped(candidate.T_base_palm, frame_id=frame_id,
                                               stamp=stamp),
            palm_pregrasp=matrix_to_pose_stamped(candidate.T_base_pregrasp, frame_id=frame_id,
                                                 stamp=stamp),
            displacement=array_to_vector3(result.displacement), score=float(candidate.score),
            reachable=bool(candidate.reachable)))
    return messages


class HandTargetNode(Node):
    """Answers ComputeHandTarget with ar601m_grasp.grasp.target.compute_hand_target."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        config = declare_from_dataclass(self, HandTargetNodeConfig)
        self.robot_config = config.robot  # read-only parameters
        self.hand = load_hand(self.robot_config)
        seed_table(self.hand, config.target)  # built now (~0.1 s), not on the first request
        self.service = self.create_service(ComputeHandTarget, SERVICE_NAME, self._on_request)
        self.get_logger().info(f'ready: {SERVICE_NAME} for {self.hand.model.path.name}')

    def _on_request(self, request: ComputeHandTarget.Request,
                    response: ComputeHandTarget.Response) -> ComputeHandTarget.Response:
        frame = self.robot_config.base_frame
        try:
            handle = handle_from_msg(request.handle, base_frame=frame)
            q = pick_joint_positions(request.joint_state, self.hand.model.arm_joint_names)
            config = read_config(self, HandTargetNodeConfig)  # updates apply per request
            result = compute_hand_target(self.hand, handle, q, config=config.target,
                                         finger_config=config.fingers)
        except GraspError as exc:
            response.success = False
            response.message = f'{type(exc).__name__}: {exc}'
            self.get_logger().warning(response.message)
            return response
        stamp = self.get_clock().now().to_msg()
        response.candidates = target_to_msgs(result, frame_id=frame, stamp=stamp)
        response.best = response.candidates[0]
        response.success = True
        response.message = result.message
        return response


def main(args: list[str] | None = None) -> None:
    """``ros2 run ar601m_grasp hand_target``: spin the node until Ctrl-C."""
    run_node(HandTargetNode, args)


if __name__ == '__main__':
    main()
