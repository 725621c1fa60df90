"""The arm alone as a Pinocchio model: the arm's joints, the fingers locked at given angles.

The planner's collision scene and the IK use it: the fingers do not move while the arm is
planned or solved for, and forward kinematics of 7 joints costs less than of the 20 of the
full hand (the IK's descent: about a third less per iteration, measured in docs/speed.md).
"""

from __future__ import annotations

import functools
import os
from collections import OrderedDict

import numpy as np
import pinocchio as pin

from ar601m_grasp.errors import UrdfError
from ar601m_grasp.robot.model import RobotModel

# Reduced models kept, by URDF version and finger angles (one per hand shape in use).
MAX_ARM_MODELS = 16


def arm_model(model: RobotModel, finger_active: np.ndarray
              ) -> tuple[pin.Model, pin.GeometryModel]:
    """The arm alone (n_arm joints) with the fingers locked at ``finger_active``, and its shapes.

    The fingers do not move while the arm is planned, so locking them makes forward
    kinematics and shape placement cheaper (7 joints instead of 20). Pinocchio's
    buildReducedModel crashes on a model built with mimic=True, so this builds the same URDF
    without the mimic map and sets every finger joint, active and follower, to the angle the
    mimic map gives (RobotModel.expand_fingers).
    """
    try:
        stat = os.stat(model.path)
        full, geometry = _parsed_urdf(str(model.path), stat.st_mtime_ns, stat.st_size)
    except (OSError, RuntimeError, ValueError) as exc:
        raise UrdfError(f'{model.path}: Pinocchio could not build the collision model: '
                        f'{exc}') from exc
    q = pin.neutral(full)
    for name, angle in zip(model.finger_joint_names, model.expand_fingers(finger_active)):
        q[full.idx_qs[full.getJointId(name)]] = angle
    lock = [full.getJointId(name) for name in model.finger_joint_names]
    arm, arm_geometry = pin.buildReducedModel(full, geometry, lock, q)
    names = tuple(arm.names[i] for i in range(1, arm.njoints))
    if names != model.arm_joint_names:
        raise UrdfError(f'{model.path}: the arm model has joints {names}, expected '
                        f'{model.arm_joint_names} (a joint that is neither arm nor finger?)')
    return arm, arm_geometry


@functools.lru_cache(maxsize=4)
def _parsed_urdf(path: str, mtime_ns: int, size: int) -> tuple[pin.Model, pin.GeometryModel]:
    """The full model and collision geometry of a URDF, parsed once per file version (a
    scene per hand shape is built per handle; parsing is half of that). Read-only: only
    buildReducedModel reads them."""
    full = pin.buildModelFromUrdf(path)
    return full, pin.buildGeomFromUrdf(full, path, pin.GeometryType.COLLISION)


_shared: OrderedDict[tuple, pin.Model] = OrderedDict()


def shared_arm_model(model: RobotModel, finger_active: np.ndarray) -> pin.Model:
    """``arm_model(model, finger_active)``'s kinematics, built once per URDF version, arm,
    fingers and finger angles [rad], and shared (read-only: each user makes its own Data).
    The last MAX_ARM_MODELS are kept."""
    stat = os.stat(model.path)
    key = (str(model.path), stat.st_mtime_ns, stat.st_size, model.arm_joint_names,
           model.finger_joint_names,
           tuple(float(a) for a in np.asarray(finger_active, dtype=float)))
    if key in _shared:
        _shared.move_to_end(key)
        return _shared[key]
    _shared[key] = arm_model(model, finger_active)[0]
    while len(_shared) > MAX_ARM_MODELS:
        _shared.popitem(last=False)
    return _shared[key]
