"""What the planner measures of the hand from the kinematics: its palm normal, its pinch point.

Measured rather than read off the palm frame's axes, so that a URDF whose palm frame is
turned otherwise (the shipped one's z points towards the index, not out of the palm) still
gives the right directions.
"""

from __future__ import annotations

import numpy as np

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.robot.model import RobotModel

# A flexion small enough that the fingertips move along the tangent of their arc [rad].
PROBE_FLEXION = 1e-4


def palm_normal(model: RobotModel, fingers: tuple[str, ...]) -> np.ndarray:
    """The palm's normal (3,) in the palm frame: the way the tips of ``fingers`` start to move
    when they close from the open hand (the hand faces that way)."""
    chosen = [k for k, name in enumerate(model.finger_names) if name in fingers]
    if not chosen:
        raise InvalidInputError(f'fingers {fingers} name none of {model.finger_names}')
    tips = [model.fingers[k].tip_frame for k in chosen]
    q = np.clip(np.zeros(model.n_arm), model.arm_lower, model.arm_upper)
    open_hand = model.open_hand()
    flexed = open_hand.copy()
    flexed[chosen] += PROBE_FLEXION
    before = model.frame_poses(q, [model.palm_frame, *tips], open_hand)
    after = model.frame_poses(q, tips, flexed)
    T_palm = before[model.palm_frame]
    motion = np.mean([after[t][:3, 3] - before[t][:3, 3] for t in tips], axis=0)
    # The pads sit off the fingers' axes, so their motion leans along the fingers a little:
    # keep the part across the finger direction (palm origin to the mean tip).
    along = np.mean([before[t][:3, 3] for t in tips], axis=0) - T_palm[:3, 3]
    along /= np.linalg.norm(along)
    normal = T_palm[:3, :3].T @ (motion - (motion @ along) * along)
    return normal / np.linalg.norm(normal)


def pinch_point(model: RobotModel) -> np.ndarray:
    """The paper's point B in the palm frame (3,) [m]: midway between the tips of the first two
    fingers (thumb and index) with the hand open."""
    if len(model.fingers) < 2:
        raise InvalidInputError('the pinch point needs two fingers (thumb and index)')
    q = np.clip(np.zeros(model.n_arm), model.arm_lower, model.arm_upper)
    tips = [model.fingers[0].tip_frame, model.fingers[1].tip_frame]
    poses = model.frame_poses(q, [model.palm_frame, *tips])
    T_palm = poses[model.palm_frame]
    middle = 0.5 * (poses[tips[0]][:3, 3] + poses[tips[1]][:3, 3])
    return T_palm[:3, :3].T @ (middle - T_palm[:3, 3])
