"""Objects to grasp: the five shipped URDFs and any user URDF that describes one rigid body.

An object URDF must have exactly one link (with mass, a valid inertia and collision geometry)
and no joints. Its link origin is the object's pose: the shipped objects put it at the bottom
centre of the resting footprint, so a pose (x, y, yaw) on a table top at height h is the
position (x, y, h). Mind that PyBullet reports a body's pose at its centre of mass, not at the
link origin: use :func:`object_origin_pose` to read the origin back.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ar601m_grasp.errors import SimulationError, UrdfError, check_finite
from ar601m_grasp.paths import urdf_path

OBJECT_NAMES: tuple[str, ...] = ('bottle', 'vitamin_box', 'juice_box', 'ladle', 'cup')

# Relative tolerance of the inertia triangle inequality (I1 + I2 >= I3), for the rounding of
# six printed digits in a URDF.
_INERTIA_TOLERANCE = 1e-6


class ObjectUrdfError(SimulationError, UrdfError):
    """An object URDF cannot be used: it is missing, does not parse or is not one rigid body."""


@dataclass(frozen=True)
class ObjectInfo:
    """What the simulator and the scene need to know of an object URDF.

    bbox_min, bbox_max: the axis-aligned box around the collision geometry in the object's
    (link) frame [m].
    """

    name: str
    path: Path
    mass: float  # [kg]
    bbox_min: tuple[float, float, float]
    bbox_max: tuple[float, float, float]

    @property
    def size(self) -> tuple[float, float, float]:
        """Bounding box extent along the object's x, y, z [m]."""
        low, high = np.asarray(self.bbox_min), np.asarray(self.bbox_max)
        x, y, z = (high - low).tolist()
        return x, y, z

    @property
    def height(self) -> float:
        """Height of the object's top above its origin [m]."""
        return self.bbox_max[2]


def object_urdf_path(name_or_path: str | os.PathLike[str]) -> Path:
    """The URDF of a shipped object (by name) or any existing URDF file (by path)."""
    text = os.fspath(name_or_path)
    if text in OBJECT_NAMES:
        return urdf_path(f'objects/{text}.urdf')
    path = Path(text).expanduser()
    if path.is_file():
        return path
    raise ObjectUrdfError(
        f'unknown object {text!r}: not one of the shipped objects '
        f'({", ".join(OBJECT_NAMES)}) and not an existing URDF file')


def object_info(name_or_path: str | os.PathLike[str]) -> ObjectInfo:
    """Validate an object (name or path) and describe it."""
    return validate_object_urdf(object_urdf_path(name_or_path))


def validate_object_urdf(path: str | os.PathLike[str]) -> ObjectInfo:
    """Check that a URDF describes one rigid body the simulator can load, and describe it.

    Raises:
        ObjectUrdfError (a SimulationError): the file is missing or not well-formed XML, is
            not a <robot>, or is not exactly one link with mass > 0, a physical inertia and
            collision geometry, and no joints.
    """
    import yourdfpy

    path = Path(path)
    if not path.is_file():
        raise ObjectUrdfError(f'object URDF {path} does not exist or is not a file')
    try:
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as exc:
        raise ObjectUrdfError(f'object URDF {path} is not well-formed XML: {exc}') from exc
    if root.tag != 'robot':
        raise ObjectUrdfError(f'object URDF {path}: the root element is <{root.tag}>, '
                              'a URDF needs <robot>')
    try:
        model = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    except (ValueError, KeyError, AttributeError, TypeError, IndexError) as exc:
        raise ObjectUrdfError(f'object URDF {path} does not parse as URDF: {exc!r}') from exc
    links, joints = model.robot.links, model.robot.joints
    if len(links) != 1 or joints:
        raise ObjectUrdfError(
            f'object URDF {path} has {len(links)} link(s) '
            f'({", ".join(link.name for link in links) or "none"}) and {len(joints)} '
            f'joint(s) ({", ".join(joint.name for joint in joints) or "none"}); an object '
            'must be a single rigid body: exactly one link and no joints')
    link = links[0]
    mass = _check_inertial(path, link)
    if not link.collisions:
        raise ObjectUrdfError(f'object URDF {path}: link {link.name!r} has no <collision> '
                              'geometry, so it would fall through the table')
    low, high = _collision_bounds(path, link)
    return ObjectInfo(name=link.name, path=path, mass=mass,
                      bbox_min=(low[0], low[1], low[2]), bbox_max=(high[0], high[1], high[2]))


def load_object(
    client_id: int, name_or_path: str | os.PathLike[str], *,
    position: tuple[float, float, float] | np.ndarray, yaw: float = 0.0,
) -> int:
    """Validate an object URDF and load it as a free body; returns the PyBullet body id.

    Args:
        client_id: a connected PyBullet client.
        name_or_path: one of OBJECT_NAMES or a URDF path.
        position: the world position of the object's link origin (3,) [m].
        yaw: rotation about world z [rad].
    """
    import pybullet

    info = object_info(name_or_path)
    origin = check_finite('position', position, shape=(3,))
    yaw = float(check_finite('yaw', yaw, shape=()))
    if not pybullet.isConnected(physicsClientId=client_id):
        raise SimulationError(f'PyBullet client {client_id} is not connected')
    quaternion_xyzw = pybullet.getQuaternionFromEuler((0.0, 0.0, yaw))
    # Inertia from the file (PyBullet otherwise recomputes it from the collision shapes);
    # exact cylinders: as convex hulls they get a 1 mm margin and rest 1 mm above the table.
    load_flags = pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_USE_IMPLICIT_CYLINDER
    try:
        body_id = pybullet.loadURDF(
            str(info.path), basePosition=origin.tolist(), baseOrientation=quaternion_xyzw,
            useFixedBase=False, flags=load_flags, physicsClientId=client_id)
    except pybullet.error as exc:
        raise SimulationError(f'PyBullet could not load {info.path}: {exc}') from exc
    return int(body_id)


def object_origin_pose(client_id: int, body_id: int) -> tuple[np.ndarray, np.ndarray]:
    """World pose of a body's link origin: position (3,) [m], quaternion (4,) xyzw.

    PyBullet's base pose is that of the inertial frame; this undoes the URDF's inertial offset.
    """
    import pybullet

    position_com, orientation_com = pybullet.getBasePositionAndOrientation(
        body_id, physicsClientId=client_id)
    dynamics = pybullet.getDynamicsInfo(body_id, -1, physicsClientId=client_id)
    inverse_position, inverse_orientation = pybullet.invertTransform(dynamics[3], dynamics[4])
    position, orientation_xyzw = pybullet.multiplyTransforms(
        position_com, orientation_com, inverse_position, inverse_orientation)
    return np.array(position), np.array(orientation_xyzw)


def _check_inertial(path: Path, link) -> float:
    """The link's mass [kg], after checking it and the inertia tensor are physical."""
    inertial = link.inertial
    mass = None if inertial is None else inertial.mass
    if mass is None or not math.isfinite(mass) or mass <= 0.0:
        raise ObjectUrdfError(
            f'object URDF {path}: link {link.name!r} needs an <inertial> with a mass > 0 '
            f'[kg], found {"no <inertial>" if inertial is None else f"mass {mass}"}')
    tensor = np.asarray(inertial.inertia, dtype=float)
    if tensor.shape != (3, 3) or not np.all(np.isfinite(tensor)):
        raise ObjectUrdfError(f'object URDF {path}: link {link.name!r} has no valid <inertia>')
    principal = np.sort(np.linalg.eigvalsh((tensor + tensor.T) / 2.0))
    if principal[0] <= 0.0 or (
            principal[0] + principal[1] < principal[2] * (1.0 - _INERTIA_TOLERANCE)):
        raise ObjectUrdfError(
            f'object URDF {path}: link {link.name!r} has a non-physical inertia (principal '
            f'moments {principal.tolist()} [kg m^2]); they must be > 0 and any two must sum '
            'to at least the third')
    return float(mass)


def _collision_bounds(path: Path, link) -> tuple[list[float], list[float]]:
    """Axis-aligned bounds (min, max) [m] of the link's collision geometry in the link frame."""
    lows, highs = [], []
    for collision in link.collisions:
        transform = np.eye(4) if collision.origin is None else np.asarray(collision.origin)
        rotation, centre = transform[:3, :3], transform[:3, 3]
        geometry = collision.geometry
        if geometry is None:
            raise ObjectUrdfError(f'object URDF {path}: a <collision> of {link.name!r} has '
                                  'no geometry')
        if geometry.box is not None:
            half = np.abs(rotation) @ (np.asarray(geometry.box.size, dtype=float) / 2.0)
        elif geometry.cylinder is not None:
            axis = rotation[:, 2]
            radius, length = geometry.cylinder.radius, geometry.cylinder.length
            # A disc of radius r with unit normal a spans r * sqrt(1 - a_i^2) along axis i.
            half = np.abs(axis) * length / 2.0 + radius * np.sqrt(
                np.clip(1.0 - axis**2, 0.0, 1.0))
        elif geometry.sphere is not None:
            half = np.full(3, geometry.sphere.radius)
        elif geometry.mesh is not None:
            low, high = _mesh_bounds(path, geometry.mesh, transform)
            lows.append(low)
            highs.append(high)
            continue
        else:
            raise ObjectUrdfError(f'object URDF {path}: a <collision> of {link.name!r} has '
                                  'no box, cylinder, sphere or mesh')
        lows.append(centre - half)
        highs.append(centre + half)
    return np.min(lows, axis=0).tolist(), np.max(highs, axis=0).tolist()


def _mesh_bounds(path: Path, mesh, transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of a collision mesh's vertices (scaled, placed) in the link frame [m]."""
    import trimesh
    import yourdfpy

    file_name = yourdfpy.filename_handler_magic(mesh.filename, dir=str(path.parent))
    if not Path(file_name).is_file():
        raise ObjectUrdfError(f'object URDF {path}: collision mesh {mesh.filename!r} not found '
                              f'(looked for {file_name})')
    try:
        loaded = trimesh.load(file_name, force='mesh')
    except (ValueError, OSError) as exc:
        raise ObjectUrdfError(f'object URDF {path}: cannot read mesh {file_name}: {exc}') from exc
    scale = np.ones(3) if mesh.scale is None else np.broadcast_to(
        np.asarray(mesh.scale, dtype=np.float64), (3,))
    vertices = np.asarray(loaded.vertices, dtype=np.float64) * scale  # type: ignore[attr-defined]
    placed = vertices @ transform[:3, :3].T + transform[:3, 3]
    return placed.min(axis=0), placed.max(axis=0)
