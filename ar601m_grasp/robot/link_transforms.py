"""Each URDF joint as a transform parent link -> child link (the robot_state_publisher role).

A joint's transform T_parent_child is its origin times its motion at the joint's position;
here it comes from Pinocchio's forward kinematics of the whole tree (oMf[parent]^-1 *
oMf[child]), so mimic joints follow their masters exactly as RobotModel computes them.
Fixed joints never change: ``fixed_transforms`` gives them once (for /tf_static). Moving
joints are given for the positions known so far (``moving_transforms``): like
robot_state_publisher, a joint whose position (or whose mimic master's) has not been
received yet is left out rather than guessed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ar601m_grasp.errors import InvalidInputError, UrdfError
from ar601m_grasp.robot.model import RobotModel

# URDF joint types with one degree of freedom along one axis; 'continuous' is a revolute
# joint without limits (Pinocchio stores it as (cos, sin): two configuration values).
MOVING_JOINT_TYPES = ('revolute', 'continuous', 'prismatic')


@dataclass(frozen=True)
class LinkTransform:
    """T_parent_child (4x4 homogeneous [m]) of one URDF joint."""

    joint: str
    parent: str
    child: str
    matrix: np.ndarray


class JointTransforms:
    """The per-joint transforms of a RobotModel's URDF tree."""

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        joints = model.description.joint_map
        unsupported = sorted(j.name for j in joints.values()
                             if j.type != 'fixed' and j.type not in MOVING_JOINT_TYPES)
        if unsupported:
            raise UrdfError(f'{model.path}: joint(s) {unsupported} are of a type with no '
                            f'single position; supported: fixed, {", ".join(MOVING_JOINT_TYPES)}')
        self._fixed = tuple(j for j in joints.values() if j.type == 'fixed')
        self._moving = tuple(j for j in joints.values() if j.type != 'fixed')
        self.root_link = next(iter(set(model.description.link_map)
                                   - {j.child for j in joints.values()}))
        self.moving_joint_names = tuple(j.name for j in self._moving)
        # Joints a JointState sets: the moving ones that follow no other joint.
        self.independent_joint_names = tuple(
            j.name for j in self._moving if j.name not in model.mimic)
        self._data = model.pin_model.createData()

    def fixed_transforms(self) -> tuple[LinkTransform, ...]:
        """The fixed joints' transforms (their URDF origins)."""
        return tuple(LinkTransform(j.name, j.parent, j.child, _origin(j)) for j in self._fixed)

    def moving_transforms(self, positions: Mapping[str, float]) -> tuple[LinkTransform, ...]:
        """The moving joints' transforms at ``positions`` ({joint: [rad] or [m]}).

        Joints absent from ``positions`` (or whose mimic master is) are left out; a name that
        is no moving joint of the URDF, or a value that is not finite, is an error.
        """
        unknown = sorted(set(positions) - set(self.independent_joint_names))
        if unknown:
            raise InvalidInputError(
                f'joint(s) {unknown} are not independent moving joints of '
                f'{self.model.path.name}; valid: {list(self.independent_joint_names)}')
        values = {name: float(value) for name, value in positions.items()}
        bad = sorted(name for name, value in values.items() if not np.isfinite(value))
        if bad:
            raise InvalidInputError(f'joint position(s) of {bad} are not finite')
        pin_model = self.model.pin_model
        q = pin.neutral(pin_model)
        for name, value in values.items():
            joint_id = pin_model.getJointId(name)
            index = int(pin_model.idx_qs[joint_id])
            if pin_model.nqs[joint_id] == 1:
                q[index] = value
            else:  # continuous: (cos, sin)
                q[index:index + 2] = (np.cos(value), np.sin(value))
        pin.framesForwardKinematics(pin_model, self._data, q)
        result = []
        for joint in self._moving:
            source = self.model.mimic[joint.name].master if joint.name in self.model.mimic \
                else joint.name
            if source not in values:
                continue
            T_root_parent = self._link_pose(joint.parent)
            T_root_child = self._link_pose(joint.child)
            result.append(LinkTransform(joint.name, joint.parent, joint.child,
                                        np.linalg.solve(T_root_parent, T_root_child)))
        return tuple(result)

    def _link_pose(self, link: str) -> np.ndarray:
        return self._data.oMf[self.model.frame_id(link)].homogeneous


def _origin(joint) -> np.ndarray:
    return np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
