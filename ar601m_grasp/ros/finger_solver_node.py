"""The finger_solver node: a handle in, the fingers' joint positions and force closure out.

Service ``solve_fingers`` (ar601m_grasp_interfaces/srv/SolveFingers): the handle (in the
robot's base frame) and a friction coefficient (0: the configured one) -> all finger joints
(active and mimic, commanded with the squeeze margin) as a JointState, the active angles,
S and |S - d| of the touching pinch, the force-closure verdict and epsilon, and the contacts.
The hand closes with the palm at the request's ``palm_pose`` (in the handle's frame, the
base frame); with an empty frame_id, at the best-prior orientation of the hand target (no
IK; for a cylinder the contacts do not depend on the approach direction around the axis).
Parameters (FingerSolverNodeConfig): ``robot.*`` (read-only), ``fingers.*``
(FingerSolverConfig), ``target.*`` (HandTargetConfig); defaults in config/finger_solver.yaml.
success is true when the solver answered, whether or not the grasp is force closure (see
force_closure and the message); false, with the reason, when it could not.
"""

from __future__ import annotations

from ar601m_grasp_interfaces.msg import FingerSolution as FingerSolutionMsg
from ar601m_grasp_interfaces.srv import SolveFingers
from rclpy.node import Node

from ar601m_grasp.grasp.config import FingerSolverConfig, FingerSolverNodeConfig
from ar601m_grasp.grasp.fingers import FingerSolution, solve_fingers
from ar601m_grasp.grasp.surfaces import finger_surface
from ar601m_grasp.grasp.target import default_palm_pose
from ar601m_grasp.ros.conversions import (
    array_to_point,
    arrays_to_joint_state,
    pose_stamped_to_matrix,
)
from ar601m_grasp.ros.hand_target_node import load_hand
from ar601m_grasp.ros.handle_msgs import handle_from_msg
from ar601m_grasp.ros.parameters import check_request_value, declare_from_dataclass, read_config
from ar601m_grasp.ros.safe_callbacks import service_callback
from ar601m_grasp.ros.spin import run_node

NODE_NAME = 'finger_solver'
SERVICE_NAME = 'solve_fingers'


def solution_to_msg(solution: FingerSolution, *, stamp) -> FingerSolutionMsg:
    """The FingerSolution message of a core solution (joints in the model's order)."""
    return FingerSolutionMsg(
        finger_joints=arrays_to_joint_state(solution.joint_names, solution.positions,
                                            stamp=stamp),
        active_angles=[float(a) for a in solution.active],
        thumb_index_distance=float(solution.thumb_index_distance),
        distance_error=float(solution.distance_error),
        force_closure=bool(solution.force_closure), epsilon=float(solution.epsilon),
        contact_links=[c.link for c in solution.contacts],
        contact_points=[array_to_point(c.point) for c in solution.contacts])


class FingerSolverNode(Node):
    """Answers SolveFingers with ar601m_grasp.grasp.fingers.solve_fingers."""

    # The config dataclass its parameter file (graph.NodeSpec.params_file) mirrors.
    PARAMETERS: type = FingerSolverNodeConfig

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        config = declare_from_dataclass(self, FingerSolverNodeConfig)
        self.robot_config = config.robot  # read-only parameters
        self.hand = load_hand(self.robot_config)
        self.service = self.create_service(SolveFingers, SERVICE_NAME, self._on_request)
        self.get_logger().info(f'ready: {SERVICE_NAME} for {self.hand.model.path.name}')

    @service_callback  # any failure is answered: success = false and the reason
    def _on_request(self, request: SolveFingers.Request,
                    response: SolveFingers.Response) -> SolveFingers.Response:
        config = read_config(self, FingerSolverNodeConfig)  # updates apply per request
        handle = handle_from_msg(request.handle, base_frame=self.robot_config.base_frame)
        if request.palm_pose.header.frame_id:
            T_base_palm = pose_stamped_to_matrix(
                request.palm_pose, expected_frame=self.robot_config.base_frame)
        else:
            T_base_palm = default_palm_pose(self.hand, handle, config=config.target,
                                            finger_config=config.fingers)
        # 0: the configured friction; else within the parameter's own range.
        friction = None if request.friction == 0.0 else check_request_value(
            'SolveFingers friction', request.friction, FingerSolverConfig, 'friction')
        # An upright handle's object goes on down to the table and up to its top.
        surface = finger_surface(handle, taper_threshold=config.fingers.taper_threshold,
                                 floor=config.target.table_height)
        solution = solve_fingers(self.hand, surface, T_base_palm, config=config.fingers,
                                 friction=friction)
        response.solution = solution_to_msg(solution, stamp=self.get_clock().now().to_msg())
        response.success = True
        response.message = solution.message
        return response


def main(args: list[str] | None = None) -> int:
    """``ros2 run ar601m_grasp finger_solver``: spin the node until Ctrl-C."""
    return run_node(FingerSolverNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
