"""The hand's frames, measured from the model's kinematics: the paper's pinch point B, the
palm normal, and the grasp frame G. The one definition of each; the planner, the grasp
synthesis and the simulator's reachable region all take them from here.

Measured rather than read off the palm frame's axes, so that a URDF whose palm frame is turned
otherwise still gives the right directions.

Grasp frame G (the convention of robot_api.md for ``r_palm``): origin at the palm frame's
origin, x = finger direction, y = towards the pinky, z = palm normal (out of the palm, towards
a grasped object); right-handed, so y = z cross x. A side grasp of an upright handle puts the
handle axis along G's y and the object on G's +z side. Its axes: x from the wrist towards the
mean base of the non-thumb fingers, z the way those fingertips move when the fingers start to
flex, y = z cross x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ar601m_grasp.errors import InvalidInputError, UrdfError
from ar601m_grasp.robot.model import RobotModel

# The grasp frame's probe: a small flexion of every finger [rad]; its tips move along the
# palm normal.
FRAME_PROBE_FLEXION = 0.2
# palm_normal's probe: a flexion small enough that the fingertips move along the tangent of
# their arc [rad].
PROBE_FLEXION = 1e-4
# Largest |cos| between the measured finger direction and palm normal still called orthogonal
# enough to build a frame from (they are ~perpendicular on any hand).
_MAX_AXIS_COSINE = 0.5


@dataclass(frozen=True)
class HandFrame:
    """The grasp frame G relative to the palm frame, and the open hand's pinch point.

    Attributes:
        R_palm_grasp: (3, 3) G's axes in the palm frame (columns x, y, z).
        pinch_grasp: (3,) [m] the midpoint B of the thumb and index tips with the hand open,
            in G (origin at the palm frame's origin): the point the paper puts on the handle.
    """

    R_palm_grasp: np.ndarray
    pinch_grasp: np.ndarray

    @property
    def palm_in_grasp(self) -> np.ndarray:
        """The palm frame in G (4, 4)."""
        transform = np.eye(4)
        transform[:3, :3] = self.R_palm_grasp.T
        return transform

    def palm_pose(self, T_base_grasp: np.ndarray) -> np.ndarray:
        """The palm frame's pose (4, 4) that puts G at ``T_base_grasp``."""
        return T_base_grasp @ self.palm_in_grasp


def _unit(vector: np.ndarray) -> np.ndarray:
    return vector / np.linalg.norm(vector)


def measure_hand_frame(model: RobotModel) -> HandFrame:
    """The grasp frame and pinch point of a model's hand, from its zero-pose kinematics."""
    q_arm = np.clip(np.zeros(model.n_arm), model.arm_lower, model.arm_upper)
    pm = model.pin_model
    data = pm.createData()
    palm_id = model.frame_id(model.palm_frame)
    wrist_joint = pm.frames[palm_id].parentJoint
    thumb = model.fingers[0]
    others = [f for f in model.fingers if f is not thumb]
    if not others:
        raise UrdfError('measuring the grasp frame needs a thumb and at least one finger')
    open_hand = model.open_hand()

    def poses(active: np.ndarray) -> tuple[pin.SE3, dict[str, np.ndarray], list[np.ndarray]]:
        pin.framesForwardKinematics(pm, data, model.configuration(q_arm, active))
        palm = data.oMf[palm_id]
        tips = {f.name: palm.actInv(data.oMf[model.frame_id(f.tip_frame)]).translation.copy()
                for f in model.fingers}
        bases = [palm.actInv(data.oMi[pm.getJointId(f.active_joint)]).translation.copy()
                 for f in others]
        return palm, tips, bases

    palm, tips_open, bases = poses(open_hand)
    wrist = palm.actInv(data.oMi[wrist_joint]).translation
    flexed = open_hand + FRAME_PROBE_FLEXION
    _, tips_flexed, _ = poses(np.minimum(flexed, model.finger_upper))
    x_axis = _unit(np.mean(bases, axis=0) - wrist)
    motion = np.mean([tips_flexed[f.name] - tips_open[f.name] for f in others], axis=0)
    normal = _unit(motion)
    if abs(float(normal @ x_axis)) > _MAX_AXIS_COSINE:
        raise UrdfError(f'{model.path}: the fingertips flex along {normal.round(3)}, too close '
                        f'to the finger direction {x_axis.round(3)} to define a palm normal')
    z_axis = _unit(normal - (normal @ x_axis) * x_axis)
    y_axis = np.cross(z_axis, x_axis)
    R_palm_grasp = np.column_stack([x_axis, y_axis, z_axis])
    return HandFrame(R_palm_grasp=R_palm_grasp, pinch_grasp=R_palm_grasp.T @ pinch_point(model))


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
