"""The robot model read from a URDF: joints, limits, the mimic map, and Pinocchio kinematics.

yourdfpy reads the description (it validates the file and gives us names, limits and mimic
tags); Pinocchio, built from the same file with ``mimic=True``, does the kinematics. The
model is generic: the arm is the chain of actuated joints from the root to the palm frame,
and each finger is the set of joints between the arm and one named fingertip frame. The
AR-601M's names are only defaults.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pinocchio as pin

from ar601m_grasp.errors import InvalidInputError, UrdfError, check_finite
from ar601m_grasp.paths import urdf_path

AR601M_PALM_FRAME = 'r_palm'
AR601M_TIP_FRAMES = ('r_thumb_tip', 'r_index_tip', 'r_middle_tip', 'r_ring_tip', 'r_pinky_tip')
AR601M_CAMERA_FRAME = 'camera_depth_optical_frame'


@dataclass(frozen=True)
class Mimic:
    """follower = multiplier * master + offset [rad]."""

    master: str
    multiplier: float
    offset: float


@dataclass(frozen=True)
class Finger:
    """One finger: its name, tip frame, active joint and its followers, base to tip."""

    name: str
    tip_frame: str
    active_joint: str
    joints: tuple[str, ...]


class RobotModel:
    """Kinematic model of an arm with a mimic-joint hand, from one URDF file.

    Joint vectors used by this class:
      - ``q_arm`` (n_arm,) [rad]: the arm's joints in chain order (``arm_joint_names``).
      - ``finger_active`` (n_fingers,) [rad]: one active angle per finger, in
        ``finger_names`` order.
      - ``finger_positions`` (n_finger_joints,) [rad]: every finger joint, active and mimic,
        in ``finger_joint_names`` order (what a JointState for the hand carries).
    """

    def __init__(self, path: str | Path | None = None, *, palm_frame: str = AR601M_PALM_FRAME,
                 tip_frames: Sequence[str] = AR601M_TIP_FRAMES) -> None:
        self.path = Path(path) if path is not None else urdf_path()
        description = _load_description(self.path)
        # The parsed URDF (yourdfpy), kept: the grasp layer reads the fingers' geometry from
        # it rather than parsing the file again.
        self.description = description
        self.pin_model = _load_pinocchio(self.path)
        self._data = self.pin_model.createData()
        self.palm_frame = palm_frame
        missing = [f for f in (palm_frame, *tip_frames) if f not in description.link_map]
        if missing:
            raise UrdfError(f'{self.path}: frame(s) {missing} not found; links are '
                            f'{sorted(description.link_map)}')
        self.mimic: Mapping[str, Mimic] = MappingProxyType(_mimic_map(description))
        self.arm_joint_names = tuple(
            j for j in _chain_joints(description, palm_frame) if j not in self.mimic)
        self.fingers = tuple(self._finger(description, tip) for tip in tip_frames)
        self.finger_names = tuple(f.name for f in self.fingers)
        self.finger_joint_names = tuple(j for f in self.fingers for j in f.joints)
        self.finger_active_names = tuple(f.active_joint for f in self.fingers)
        self._check_pinocchio_joints()

        lower, upper, velocity, effort = _limits(description)
        arm = list(self.arm_joint_names)
        self.arm_lower = np.array([lower[j] for j in arm])
        self.arm_upper = np.array([upper[j] for j in arm])
        self.arm_velocity_limit = np.array([velocity[j] for j in arm])
        self.arm_effort_limit = np.array([effort[j] for j in arm])
        active = list(self.finger_active_names)
        self.finger_lower = np.array([lower[j] for j in active])
        self.finger_upper = np.array([upper[j] for j in active])
        self.finger_joint_lower = np.array([lower[j] for j in self.finger_joint_names])
        self.finger_joint_upper = np.array([upper[j] for j in self.finger_joint_names])

        # Where each of our joints sits in Pinocchio's configuration vector.
        # dtype=int: an empty list (a hand without an arm) must still index.
        self._arm_q_index = np.array([self._q_index(j) for j in arm], dtype=int)
        self._finger_q_index = np.array([self._q_index(j) for j in active], dtype=int)
        self._arm_v_index = np.array([self._v_index(j) for j in arm], dtype=int)
        # Expansion from active angles to all finger joints: positions = E @ active + o.
        self._expand_matrix = np.zeros((len(self.finger_joint_names), len(active)))
        self._expand_offset = np.zeros(len(self.finger_joint_names))
        for row, joint in enumerate(self.finger_joint_names):
            rule = self.mimic.get(joint, Mimic(joint, 1.0, 0.0))
            self._expand_matrix[row, active.index(rule.master)] = rule.multiplier
            self._expand_offset[row] = rule.offset

    # --- joint vectors --------------------------------------------------------------------
    @property
    def n_arm(self) -> int:
        return len(self.arm_joint_names)

    def open_hand(self) -> np.ndarray:
        """Active finger angles of the fully open hand (the lower limits) [rad]."""
        return self.finger_lower.copy()

    def expand_fingers(self, finger_active: np.ndarray) -> np.ndarray:
        """All finger joint positions (active and mimic) from the active angles [rad]."""
        active = self._check_vector('finger_active', finger_active, len(self.fingers))
        return self._expand_matrix @ active + self._expand_offset

    def configuration(self, q_arm: np.ndarray, finger_active: np.ndarray | None = None
                      ) -> np.ndarray:
        """Pinocchio's configuration vector for an arm configuration and active finger angles."""
        q = pin.neutral(self.pin_model)
        q[self._arm_q_index] = self._check_vector('q_arm', q_arm, self.n_arm)
        active = self.open_hand() if finger_active is None else self._check_vector(
            'finger_active', finger_active, len(self.fingers))
        q[self._finger_q_index] = active
        return q

    def within_limits(self, q_arm: np.ndarray, tolerance: float = 1e-9) -> bool:
        """True if every arm joint lies within its limits (+ tolerance [rad])."""
        q = self._check_vector('q_arm', q_arm, self.n_arm)
        return bool(np.all(q >= self.arm_lower - tolerance)
                    and np.all(q <= self.arm_upper + tolerance))

    def random_arm_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration drawn uniformly within the arm's joint limits [rad]."""
        return rng.uniform(self.arm_lower, self.arm_upper)

    # --- kinematics -----------------------------------------------------------------------
    def frame_id(self, frame: str) -> int:
        """Pinocchio's id of a frame, with an error listing the valid names."""
        if not self.pin_model.existFrame(frame):
            raise InvalidInputError(f'unknown frame {frame!r}; frames are '
                                    f'{sorted({f.name for f in self.pin_model.frames})}')
        return self.pin_model.getFrameId(frame)

    def forward_kinematics(self, q_arm: np.ndarray, frame: str | None = None,
                           finger_active: np.ndarray | None = None) -> np.ndarray:
        """Pose of ``frame`` (default: the palm) in the root frame, 4x4 homogeneous [m]."""
        frame_id = self.frame_id(frame or self.palm_frame)
        q = self.configuration(q_arm, finger_active)
        pin.forwardKinematics(self.pin_model, self._data, q)
        return pin.updateFramePlacement(self.pin_model, self._data, frame_id).homogeneous

    def frame_poses(self, q_arm: np.ndarray, frames: Sequence[str],
                    finger_active: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Poses (4x4, root frame) of several frames from one forward-kinematics pass."""
        ids = [self.frame_id(f) for f in frames]
        pin.framesForwardKinematics(self.pin_model, self._data,
                                    self.configuration(q_arm, finger_active))
        return {f: self._data.oMf[i].homogeneous.copy() for f, i in zip(frames, ids)}

    def jacobian(self, q_arm: np.ndarray, frame: str | None = None,
                 finger_active: np.ndarray | None = None) -> np.ndarray:
        """Geometric Jacobian (6, n_arm) of ``frame`` w.r.t. the arm joints.

        Rows are (linear velocity of the frame's origin, angular velocity), both expressed
        in the root frame's axes (Pinocchio's LOCAL_WORLD_ALIGNED).
        """
        frame_id = self.frame_id(frame or self.palm_frame)
        q = self.configuration(q_arm, finger_active)
        full = pin.computeFrameJacobian(self.pin_model, self._data, q, frame_id,
                                        pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return full[:, self._arm_v_index]

    # --- internals ------------------------------------------------------------------------
    def _check_vector(self, name: str, value: np.ndarray, length: int) -> np.ndarray:
        array = check_finite(name, value)
        if array.shape != (length,):
            raise InvalidInputError(f'{name} must have {length} values, got shape {array.shape}')
        return array

    def _finger(self, description, tip_frame: str) -> Finger:
        chain = _chain_joints(description, tip_frame)
        arm = set(_chain_joints(description, self.palm_frame))
        joints = tuple(j for j in chain if j not in arm)
        active = [j for j in joints if j not in self.mimic]
        if len(active) != 1:
            raise UrdfError(f'{self.path}: finger of {tip_frame!r} must have exactly one active '
                            f'(non-mimic) joint, found {active} among {list(joints)}')
        for joint in joints:
            master = self.mimic.get(joint)
            if master is not None and master.master != active[0]:
                raise UrdfError(f'{self.path}: mimic joint {joint!r} follows {master.master!r}, '
                                f"not its finger's active joint {active[0]!r}")
        name = tip_frame.removesuffix('_tip').removeprefix('r_').removeprefix('l_')
        return Finger(name=name, tip_frame=tip_frame, active_joint=active[0], joints=joints)

    def _q_index(self, joint: str) -> int:
        return int(self.pin_model.idx_qs[self.pin_model.getJointId(joint)])

    def _v_index(self, joint: str) -> int:
        return int(self.pin_model.idx_vs[self.pin_model.getJointId(joint)])

    def _check_pinocchio_joints(self) -> None:
        for joint in (*self.arm_joint_names, *self.finger_active_names):
            if not self.pin_model.existJointName(joint):
                raise UrdfError(f'{self.path}: Pinocchio did not build joint {joint!r}')


def _load_description(path: Path):
    import yourdfpy

    if not path.is_file():
        raise UrdfError(f'URDF file not found: {path}')
    try:
        description = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False,
                                         build_collision_scene_graph=False)
    except Exception as exc:  # yourdfpy raises lxml, KeyError, ValueError... on bad files
        raise UrdfError(f'{path}: not a valid URDF ({type(exc).__name__}: {exc})') from exc
    if not description.joint_map:
        raise UrdfError(f'{path}: the robot has no joints')
    return description


def _load_pinocchio(path: Path) -> pin.Model:
    try:
        return pin.buildModelFromUrdf(str(path), mimic=True)
    except (RuntimeError, ValueError) as exc:
        raise UrdfError(f'{path}: Pinocchio could not build the model: {exc}') from exc


def _mimic_map(description) -> dict[str, Mimic]:
    result = {}
    for name, joint in description.joint_map.items():
        if joint.mimic is not None:
            result[name] = Mimic(joint.mimic.joint, float(joint.mimic.multiplier or 1.0),
                                 float(joint.mimic.offset or 0.0))
    return result


def _chain_joints(description, frame: str) -> list[str]:
    """Movable joints from the root to ``frame``, root first."""
    parent_joint = {j.child: j for j in description.joint_map.values()}
    chain = []
    link = frame
    while link in parent_joint:
        joint = parent_joint[link]
        if joint.type in ('revolute', 'continuous', 'prismatic'):
            chain.append(joint.name)
        link = joint.parent
    return chain[::-1]


def _limits(description) -> tuple[dict, dict, dict, dict]:
    lower, upper, velocity, effort = {}, {}, {}, {}
    for name, joint in description.joint_map.items():
        if joint.type == 'fixed':
            continue
        limit = joint.limit
        if joint.type == 'continuous' or limit is None:
            lower[name], upper[name] = -np.pi, np.pi
        else:
            lower[name], upper[name] = float(limit.lower), float(limit.upper)
        velocity[name] = float(limit.velocity) if limit is not None and limit.velocity else np.inf
        effort[name] = float(limit.effort) if limit is not None and limit.effort else np.inf
    return lower, upper, velocity, effort
