"""The hand in the Grasp action: what grasp_server computes itself, on messages, no rclpy.

The interfaces do not carry these yet (the hand target's answer has no approach shape,
SolveFingers takes no palm pose), so grasp_server calls the grasp core for them, with the
finger_solver node's default settings (FINGERS): the hand's approach shape (thumb and index
pre-closed to the handle's diameter plus a clearance, the pipeline's preshape), the fingers
closed at the palm pose that planned, the closing command (the squeeze added), and the
planner's start state with the hand in its approach shape.
"""

from __future__ import annotations

import numpy as np
from ar601m_grasp_interfaces.msg import Handle as HandleMsg
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState

from ar601m_grasp.errors import GraspError
from ar601m_grasp.grasp.config import FingerSolverConfig
from ar601m_grasp.grasp.fingers import FingerSolution, preshape, solve_fingers
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.surfaces import Surface, surface_from_handle
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.ros.conversions import (
    arrays_to_joint_state,
    pick_joint_positions,
    pose_stamped_to_matrix,
)
from ar601m_grasp.ros.grasp_goal import GraspStageError
from ar601m_grasp.ros.handle_msgs import handle_from_msg

# The finger solver's settings: the finger_solver node's defaults.
FINGERS = FingerSolverConfig()
# The fingers a squeeze presses further: the pinch.
PINCH_FINGERS = ('thumb', 'index')


def handle_surface(handle: HandleMsg, stage: str) -> Surface:
    """A handle message as the finger solver's surface, in the handle's own frame (the hand
    target's: base_link); GraspStageError(stage) if it is malformed."""
    try:
        core = handle_from_msg(handle, base_frame=handle.header.frame_id)
        return surface_from_handle(core, taper_threshold=FINGERS.taper_threshold)
    except GraspError as exc:
        raise GraspStageError(stage, f'the handle is malformed: {exc}') from exc


def approach_shape(hand: HandKinematics, handle: HandleMsg, clearance: float,
                   stage: str) -> np.ndarray:
    """Active angles (5,) [rad] to approach with: thumb and index at S = d + ``clearance``
    [m] (open if wider than the hand), the others open."""
    try:
        return preshape(hand, handle_surface(handle, stage).pinch_diameter,
                        clearance=clearance, config=FINGERS)
    except GraspError as exc:
        raise GraspStageError(stage, f'no approach shape for the handle: {exc}') from exc


def fingers_at(hand: HandKinematics, handle: HandleMsg, palm: PoseStamped,
               stage: str) -> FingerSolution:
    """The fingers closed on ``handle`` with the palm at ``palm`` (the handle's frame)."""
    try:
        return solve_fingers(hand, handle_surface(handle, stage), pose_stamped_to_matrix(palm),
                             config=FINGERS)
    except GraspError as exc:
        raise GraspStageError(stage, f'the fingers do not close at the planned palm pose: '
                              f'{exc}') from exc


def close_angles(model: RobotModel, active_angles, squeeze: float) -> np.ndarray:
    """The closing command (5,) [rad]: the solved active angles, the pinch pressed by
    ``squeeze`` [rad] (a position servo presses only as far as its target lies past the
    contact), inside the limits."""
    active = np.array(active_angles, dtype=float)
    if active.shape != (len(model.finger_active_names),):
        raise GraspStageError('close', f'the finger solution has {active.size} active angles; '
                              f'{len(model.finger_active_names)} are needed')
    for name in PINCH_FINGERS:
        active[model.finger_names.index(name)] += squeeze
    return np.clip(active, model.finger_lower, model.finger_upper)


def start_state(model: RobotModel, joints: JointState, shape: np.ndarray) -> JointState:
    """The arm's joints of ``joints`` and the hand's active joints at ``shape`` (5,) [rad]:
    the planner then checks the hand that will move."""
    arm = pick_joint_positions(joints, model.arm_joint_names)
    return arrays_to_joint_state([*model.arm_joint_names, *model.finger_active_names],
                                 np.concatenate([arm, np.asarray(shape, dtype=float)]),
                                 stamp=0.0)
