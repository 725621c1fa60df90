"""The hand as the grasp synthesis sees it: finger chains, phalanx capsules and grasp axes.

Everything is read from the URDF of a RobotModel (yourdfpy for the tree, the collision
geometry and the mimic rules), so any hand whose fingers are serial chains of revolute joints
with one active joint each and a named tip frame works, not only the AR-601M's. All poses are
in the palm frame (the model's ``palm_frame``): the hand's geometry does not depend on the arm.

Finger kinematics are evaluated here in numpy, vectorised over many angles at once (a scan
over 40 angles costs about as much as one call of Pinocchio from Python); a test checks them
against Pinocchio's.

The grasp axes are derived from the kinematics, not assumed from a frame convention:
  - ``wrap_axis_palm``: the index finger's flexion axis; the fingers wrap around a handle whose
    axis is parallel to it. Signed towards the remaining fingers (index -> pinky).
  - ``approach_palm``: the way the open index finger (its last joint) moves when it starts
    to close, made orthogonal to the wrap axis: the direction in which the palm faces.
  - ``B_palm``: the paper's B, the midpoint of the open thumb and index tips.
The first tip frame of the model is the thumb, the second the index (the paper's C and D).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ar601m_grasp.arrays import frozen_array as _frozen
from ar601m_grasp.errors import UrdfError
from ar601m_grasp.robot.hand_frame import pinch_point
from ar601m_grasp.robot.model import RobotModel

_MOVABLE = ('revolute', 'continuous')
_ZERO_NORM = 1e-9
_CLOSING_STEP = 1e-4  # rad: finite-difference step of the fingertip's closing direction
_MIN_FINGERS = 2      # a thumb and an index, the paper's pinch
_BOX_GRID = 5  # points per box edge on the sampled box faces (corners included)
_BOX_SURFACE = np.array([p for p in np.stack(np.meshgrid(
    *[np.linspace(-1.0, 1.0, _BOX_GRID)] * 3, indexing='ij'), axis=-1).reshape(-1, 3)
    if np.max(np.abs(p)) == 1.0])
"""Points of the unit cube's surface ([-1, 1]^3), to be scaled by a box's half sizes."""


@dataclass(frozen=True)
class FingerChain:
    """One finger in the palm frame.

    Attributes:
        name: finger name (from the model).
        joints: joint names, base to tip; ``multipliers``/``offsets`` (n_joints,) map the
            active angle onto them: theta_j = multiplier_j * active + offset_j [rad].
        links: child link of each joint (n_joints,).
        T_palm_base: pose (4, 4) of the first joint's parent link in the palm frame.
        origins: (n_joints, 4, 4) joint origins (parent link -> joint frame at zero angle).
        axes: (n_joints, 3) unit rotation axes in the joint frames.
        capsule_link: (n_capsules,) index into ``links`` of each phalanx capsule.
        capsule_ends: (n_capsules, 2, 3) capsule segment end points in their link's frame [m].
        capsule_radius: (n_capsules,) [m], from the URDF collision cylinders.
        tip_link: index into ``links`` of the link carrying the tip frame.
        T_link_tip: (4, 4) the tip frame in that link's frame.
        lower, upper: limits of the active joint [rad].
    """

    name: str
    joints: tuple[str, ...]
    multipliers: np.ndarray
    offsets: np.ndarray
    links: tuple[str, ...]
    T_palm_base: np.ndarray
    origins: np.ndarray
    axes: np.ndarray
    capsule_link: np.ndarray
    capsule_ends: np.ndarray
    capsule_radius: np.ndarray
    tip_link: int
    T_link_tip: np.ndarray
    lower: float
    upper: float

    def __post_init__(self) -> None:
        # Joint j's local rotation, origin R times Rodrigues: O + sin(t) O K + (1 - cos t) O K^2.
        terms = []
        for origin, axis in zip(self.origins, self.axes):
            x, y, z = axis
            K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
            R_origin = origin[:3, :3]
            terms.append([R_origin, R_origin @ K, R_origin @ K @ K])
        object.__setattr__(self, '_terms', _frozen(np.array(terms).reshape(-1, 3, 3, 3)))

    def link_frames(self, active: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (N, n_joints, 3, 3) and origins (N, n_joints, 3) [m] of the finger's
        links in the palm frame, for (N,) active angles [rad]."""
        active = np.atleast_1d(np.asarray(active, dtype=np.float64))
        n, count = active.shape[0], len(self.joints)
        rotations = np.empty((n, count, 3, 3))
        origins = np.empty((n, count, 3))
        terms = self._terms  # type: ignore[attr-defined]
        R = self.T_palm_base[:3, :3]  # (3, 3), then (N, 3, 3) after the first joint
        t = self.T_palm_base[:3, 3]
        for j in range(count):
            theta = self.multipliers[j] * active + self.offsets[j]
            local = (terms[j, 0] + np.sin(theta)[:, None, None] * terms[j, 1]
                     + (1.0 - np.cos(theta))[:, None, None] * terms[j, 2])
            t = R @ self.origins[j, :3, 3] + t
            R = R @ local
            rotations[:, j] = R
            origins[:, j] = t
        return rotations, origins

    def link_poses(self, active: np.ndarray | float) -> np.ndarray:
        """Poses of the finger's links in the palm frame, (N, n_joints, 4, 4), for (N,) angles."""
        rotations, origins = self.link_frames(active)
        poses = np.zeros((*origins.shape[:2], 4, 4))
        poses[..., :3, :3] = rotations
        poses[..., :3, 3] = origins
        poses[..., 3, 3] = 1.0
        return poses

    def tip_points(self, active: np.ndarray | float) -> np.ndarray:
        """Tip frame origins in the palm frame, (N, 3) [m], for (N,) active angles [rad]."""
        rotations, origins = self.link_frames(active)
        return (rotations[:, self.tip_link] @ self.T_link_tip[:3, 3]
                + origins[:, self.tip_link])

    def capsules(self, active: np.ndarray | float) -> np.ndarray:
        """Capsule segment ends in the palm frame, (N, n_capsules, 2, 3) [m]."""
        rotations, origins = self.link_frames(active)
        R, t = rotations[:, self.capsule_link], origins[:, self.capsule_link]   # (N, C, ...)
        return np.einsum('ncij,ckj->ncki', R, self.capsule_ends) + t[:, :, None, :]


@dataclass(frozen=True)
class HandKinematics:
    """The hand of a RobotModel for grasp synthesis; build it with ``from_model``.

    Attributes:
        model: the robot model.
        fingers: one FingerChain per model finger, in ``model.finger_names`` order
            (fingers[0] the thumb, fingers[1] the index).
        B_palm: (3,) midpoint of the open thumb and index tips in the palm frame [m].
        open_width: distance of the open thumb and index tips [m].
        wrap_axis_palm: (3,) unit, the axis the fingers wrap around, palm frame.
        approach_palm: (3,) unit, the palm's facing direction (orthogonal to the wrap axis).
        reach: an upper bound of the distance from the first arm joint to B [m].
        shoulder_base: (3,) the first arm joint's position in the root frame [m].
        rigid_hull_points, rigid_hull_radii: (M, 3) [m] and (M,) [m]: spheres (points on
            box faces, capsule ends) covering the collision shapes fixed to the palm (the
            palm itself), palm frame; ``hull`` adds the fingers' capsules.
    """

    model: RobotModel
    fingers: tuple[FingerChain, ...]
    B_palm: np.ndarray
    open_width: float
    wrap_axis_palm: np.ndarray
    approach_palm: np.ndarray
    reach: float
    shoulder_base: np.ndarray
    rigid_hull_points: np.ndarray
    rigid_hull_radii: np.ndarray
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_model(cls, model: RobotModel) -> HandKinematics:
        """Read the fingers, their capsules and the grasp axes from the model's URDF."""
        if len(model.fingers) < _MIN_FINGERS:
            raise UrdfError(f'{model.path}: grasp synthesis needs at least a thumb and an index '
                            f'tip frame, got {[f.tip_frame for f in model.fingers]}')
        description = model.description  # parsed once, by RobotModel
        tree = _Tree(description, model)
        fingers = tuple(tree.finger(index) for index in range(len(model.fingers)))
        thumb, index = fingers[0], fingers[1]
        thumb_open = thumb.tip_points(np.array([thumb.lower]))[0]
        index_open = index.tip_points(np.array([index.lower]))[0]
        B_palm = pinch_point(model)  # the one definition of B (robot.hand_frame)
        wrap = tree.joint_axis_in_palm(index, 0)
        others = [f.tip_points(np.array([f.lower]))[0] for f in fingers[2:]]
        if others and float((np.mean(others, axis=0) - index_open) @ wrap) < 0.0:
            wrap = -wrap
        step = min(_CLOSING_STEP, 0.5 * (index.upper - index.lower))
        angles = np.array([index.lower, index.lower + step])
        # The last joint lies on a straight open finger's axis, so it moves square to the
        # finger; the tip pad sits off that axis and would tilt the palm normal.
        moving = (index.link_poses(angles)[:, -1, :3, 3] if len(index.joints) > 1
                  else index.tip_points(angles))
        closing = moving[1] - moving[0]
        closing = closing - wrap * float(closing @ wrap)
        if np.linalg.norm(closing) < _ZERO_NORM * step:
            raise UrdfError(f'{model.path}: the index tip does not move across its flexion axis '
                            'when the finger closes; cannot tell where the palm faces')
        shoulder, reach = tree.reach(float(np.linalg.norm(B_palm)))
        points, radii = tree.rigid_hull()
        return cls(model=model, fingers=fingers, B_palm=_frozen(B_palm),
                   open_width=float(np.linalg.norm(thumb_open - index_open)),
                   wrap_axis_palm=_frozen(wrap),
                   approach_palm=_frozen(closing / np.linalg.norm(closing)), reach=reach,
                   shoulder_base=_frozen(shoulder),
                   rigid_hull_points=_frozen(np.array(points).reshape(-1, 3)),
                   rigid_hull_radii=_frozen(np.array(radii)))

    def hull(self, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounding spheres of the whole hand at active angles (n_fingers,) [rad]: centres
        (M, 3) in the palm frame [m] and radii (M,) [m]."""
        points, radii = [self.rigid_hull_points], [self.rigid_hull_radii]
        for finger, angle in zip(self.fingers, np.asarray(active, dtype=np.float64)):
            points.append(finger.capsules(np.array([angle]))[0].reshape(-1, 3))
            radii.append(np.repeat(finger.capsule_radius, 2))
        return np.concatenate(points), np.concatenate(radii)

    def cached(self, key: object, compute):
        """A value computed once per hand (hand constants that depend on solver settings)."""
        if key not in self._cache:
            self._cache[key] = compute()
        return self._cache[key]

    def expand(self, active: np.ndarray) -> np.ndarray:
        """All finger joint positions (model order, active and mimic) [rad] for (n_fingers,)."""
        return self.model.expand_fingers(np.asarray(active, dtype=np.float64))



class _Tree:
    """The URDF's kinematic tree, at the zero configuration, with palm-frame helpers."""

    def __init__(self, description, model: RobotModel) -> None:
        self.description = description
        self.model = model
        self.parent_joint = {j.child: j for j in description.joint_map.values()}
        self.T_root_palm = self.pose_in_root(model.palm_frame)

    def pose_in_root(self, link: str) -> np.ndarray:
        """Pose of a link in the root frame with every joint at zero."""
        T = np.eye(4)
        while link in self.parent_joint:
            joint = self.parent_joint[link]
            T = joint.origin @ T if joint.origin is not None else T
            link = joint.parent
        return T

    def _ancestors(self, link: str) -> list:
        joints = []
        while link in self.parent_joint:
            joints.append(self.parent_joint[link])
            link = joints[-1].parent
        return joints

    def pose_in_palm(self, link: str) -> np.ndarray:
        """A link's pose in the palm frame; no movable joint may lie between them."""
        palm_chain = {j.name for j in self._ancestors(self.model.palm_frame)}
        link_chain = {j.name for j in self._ancestors(link)}
        between = [self.description.joint_map[name] for name in palm_chain ^ link_chain]
        movable = [j.name for j in between if j.type != 'fixed']
        if movable:
            raise UrdfError(f'{self.model.path}: link {link!r} moves relative to the palm frame '
                            f'{self.model.palm_frame!r} through joint(s) {movable}; a finger '
                            'must start on the link that carries the palm frame')
        return np.linalg.inv(self.T_root_palm) @ self.pose_in_root(link)

    def finger(self, index: int) -> FingerChain:
        finger = self.model.fingers[index]
        joints = [self.description.joint_map[name] for name in finger.joints]
        for joint in joints:
            if joint.type not in _MOVABLE:
                raise UrdfError(f'{self.model.path}: finger joint {joint.name!r} is '
                                f'{joint.type}; the finger solver handles revolute joints only')
        for parent, child in zip(joints[:-1], joints[1:]):
            if child.parent != parent.child:
                raise UrdfError(f'{self.model.path}: finger {finger.name!r} is not a serial '
                                f'chain ({child.name!r} does not follow {parent.name!r})')
        links = tuple(j.child for j in joints)
        rules = [self.model.mimic.get(j.name) for j in joints]
        multipliers = np.array([1.0 if r is None else r.multiplier for r in rules])
        offsets = np.array([0.0 if r is None else r.offset for r in rules])
        cap_link, cap_ends, cap_radius = [], [], []
        for position, link in enumerate(links):
            for ends, radius in _capsules(self.description.link_map[link], self.model.path):
                cap_link.append(position)
                cap_ends.append(ends)
                cap_radius.append(radius)
        tip_link, T_link_tip = self._tip(finger.tip_frame, links)
        active = self.model.finger_active_names.index(finger.active_joint)
        return FingerChain(
            name=finger.name, joints=tuple(finger.joints), multipliers=_frozen(multipliers),
            offsets=_frozen(offsets), links=links,
            T_palm_base=_frozen(self.pose_in_palm(joints[0].parent)),
            origins=_frozen(np.array([j.origin if j.origin is not None else np.eye(4)
                                      for j in joints])),
            axes=_frozen(np.array([_unit_axis(j, self.model.path) for j in joints])),
            capsule_link=np.array(cap_link, dtype=int),
            capsule_ends=_frozen(np.array(cap_ends).reshape(-1, 2, 3)),
            capsule_radius=_frozen(np.array(cap_radius)), tip_link=tip_link,
            T_link_tip=_frozen(T_link_tip), lower=float(self.model.finger_lower[active]),
            upper=float(self.model.finger_upper[active]))

    def _tip(self, tip_frame: str, links: tuple[str, ...]) -> tuple[int, np.ndarray]:
        T = np.eye(4)
        link = tip_frame
        while link not in links:
            joint = self.parent_joint.get(link)
            if joint is None or joint.type != 'fixed':
                raise UrdfError(f'{self.model.path}: tip frame {tip_frame!r} must hang on the '
                                f'last link of its finger by fixed joints')
            T = joint.origin @ T
            link = joint.parent
        return links.index(link), T

    def joint_axis_in_palm(self, finger: FingerChain, joint: int) -> np.ndarray:
        """A finger joint's axis (3,) in the palm frame at the open hand."""
        pose = finger.link_poses(np.array([finger.lower]))[0, joint]
        axis = pose[:3, :3] @ finger.axes[joint]
        return axis / np.linalg.norm(axis)

    def rigid_hull(self) -> tuple[list[np.ndarray], list[float]]:
        """Spheres (palm frame) covering the collision shapes fixed to the palm."""
        children: dict[str, list] = {}
        for joint in self.description.joint_map.values():
            children.setdefault(joint.parent, []).append(joint)
        seen, stack = set(), [self.model.palm_frame]
        while stack:  # the links joined to the palm frame by fixed joints, up and down
            link = stack.pop()
            if link in seen:
                continue
            seen.add(link)
            up = self.parent_joint.get(link)
            if up is not None and up.type == 'fixed':
                stack.append(up.parent)
            stack.extend(j.child for j in children.get(link, []) if j.type == 'fixed')
        points: list[np.ndarray] = []
        radii: list[float] = []
        for link in sorted(seen):
            T = self.pose_in_palm(link)
            for collision in self.description.link_map[link].collisions:
                origin = collision.origin if collision.origin is not None else np.eye(4)
                box = collision.geometry.box
                if box is not None:  # points on its faces (a capsule would hang below it)
                    pose = T @ origin
                    surface = _BOX_SURFACE * (0.5 * np.asarray(box.size, dtype=float))
                    points.extend(surface @ pose[:3, :3].T + pose[:3, 3])
                    radii.extend([0.0] * len(surface))
                    continue
                ends, radius = _capsule(collision, link, self.model.path)
                points.extend(ends @ T[:3, :3].T + T[:3, 3])
                radii.extend([radius, radius])
        return points, radii

    def reach(self, b_offset: float) -> tuple[np.ndarray, float]:
        """(first arm joint position (3,), an upper bound of its distance to B [m])."""
        arm = self.model.arm_joint_names
        if not arm:
            return self.pose_in_root(self.model.palm_frame)[:3, 3], float(b_offset)
        first = self.description.joint_map[arm[0]]
        shoulder = self.pose_in_root(first.child)[:3, 3]
        length = 0.0
        link = self.model.palm_frame
        while link != first.child:  # triangle inequality along the chain
            joint = self.parent_joint[link]
            length += float(np.linalg.norm(joint.origin[:3, 3]))
            link = joint.parent
        return shoulder, length + float(b_offset)


def _unit_axis(joint, path) -> np.ndarray:
    axis = np.array(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
    norm = np.linalg.norm(axis)
    if norm < _ZERO_NORM:
        raise UrdfError(f'{path}: joint {joint.name!r} has a zero axis')
    return axis / norm


def _capsules(link, path) -> list[tuple[np.ndarray, float]]:
    """Segments (2, 3) and radii [m] of a link's collision shapes, in the link frame."""
    return [_capsule(collision, link.name, path) for collision in link.collisions]


def _capsule(collision, link_name: str, path) -> tuple[np.ndarray, float]:
    """The capsule (segment ends (2, 3) in the link frame, radius [m]) around one shape.

    A cylinder becomes the capsule around its axis (slightly larger at the ends), a sphere a
    capsule of zero length, a box the capsule along its longest side with the larger other
    half-side as radius.
    """
    origin = collision.origin if collision.origin is not None else np.eye(4)
    geometry = collision.geometry
    if geometry.cylinder is not None:
        half = 0.5 * float(geometry.cylinder.length) * origin[:3, 2]
        radius = float(geometry.cylinder.radius)
    elif geometry.sphere is not None:
        half, radius = np.zeros(3), float(geometry.sphere.radius)
    elif geometry.box is not None:
        size = np.asarray(geometry.box.size, dtype=float)
        long = int(np.argmax(size))
        half = 0.5 * size[long] * origin[:3, long]
        radius = 0.5 * float(np.max(np.delete(size, long)))
    else:
        raise UrdfError(f'{path}: link {link_name!r} has a mesh collision; the grasp synthesis '
                        'needs cylinders, spheres or boxes on the hand')
    centre = origin[:3, 3]
    return np.array([centre - half, centre + half]), radius
