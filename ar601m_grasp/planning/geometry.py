"""Collision shapes of the planning scene: the target object, the table, convex hulls of the hand.

All poses are in base_link. coal's primitives are centred on their own frame: a Box has full
sizes along x, y, z; a Cylinder has its axis along z.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

import coal
import numpy as np
import pinocchio as pin

from ar601m_grasp.arrays import frozen_array as _frozen
from ar601m_grasp.errors import InvalidInputError, UrdfError, check_finite
from ar601m_grasp.planning.config import SceneConfig
from ar601m_grasp.scene import TableConfig, down_to_floor

ObjectKind = Literal['cylinder', 'box']
ROTATION_TOLERANCE = 1e-6
# A cylinder enters a hull as two regular polygons circumscribing its end circles (so the
# hull contains the cylinder): 12 sides overestimate the radius by 1/cos(pi/12) - 1 = 3.5 %.
HULL_POLYGON_SIDES = 12



def _rotation_with_z(axis: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) whose third column is the unit ``axis``."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


@dataclass(frozen=True, eq=False)
class SceneObject:
    """The target object as the planner sees it, in base_link.

    kind: 'cylinder' (axis = third column of ``rotation``, ``size`` = (2 r, 2 r, length)) or
    'box' (``size`` = full sizes along the box's own x, y, z); center (3,) [m];
    rotation (3, 3) R_base_object; size (3,) [m]. Build with ``cylinder`` or ``box``.
    parts: more shapes of the same object (the ladle's bowl beside its handle), treated like
    this one; add with ``with_parts``.
    """

    kind: ObjectKind
    center: np.ndarray
    rotation: np.ndarray
    size: np.ndarray
    parts: tuple[SceneObject, ...] = ()

    def with_parts(self, parts: Iterable[SceneObject]) -> SceneObject:
        """This shape with ``parts`` (single shapes) as further parts of the object."""
        parts = tuple(parts)
        if any(part.parts for part in parts):
            raise InvalidInputError('an object part must be a single shape (no parts)')
        return SceneObject(self.kind, self.center, self.rotation, self.size,
                           self.parts + parts)

    def shapes(self) -> tuple[SceneObject, ...]:
        """This shape and its parts, each a single shape."""
        single = SceneObject(self.kind, self.center, self.rotation, self.size)
        return (single, *self.parts)

    @classmethod
    def cylinder(cls, center: np.ndarray, axis: np.ndarray, radius: float,
                 length: float) -> SceneObject:
        """A cylinder of ``radius`` and ``length`` [m] centred at ``center`` along ``axis``."""
        center = check_finite('cylinder center', center, shape=(3,))
        axis = check_finite('cylinder axis', axis, shape=(3,))
        norm = float(np.linalg.norm(axis))
        if norm < 1e-9:
            raise InvalidInputError(f'cylinder axis must be non-zero, got {axis.tolist()}')
        for name, value in (('radius', radius), ('length', length)):
            if not np.isfinite(value) or value <= 0.0:
                raise InvalidInputError(f'cylinder {name} must be finite and > 0 m, got {value}')
        return cls('cylinder', _frozen(center), _frozen(_rotation_with_z(axis / norm)),
                   _frozen([2.0 * radius, 2.0 * radius, length]))

    @classmethod
    def box(cls, center: np.ndarray, rotation: np.ndarray, size: np.ndarray) -> SceneObject:
        """A box of full ``size`` (3,) [m] along the columns of ``rotation`` R_base_box."""
        center = check_finite('box center', center, shape=(3,))
        rotation = check_finite('box rotation', rotation, shape=(3, 3))
        size = check_finite('box size', size, shape=(3,))
        if np.abs(rotation.T @ rotation - np.eye(3)).max() > ROTATION_TOLERANCE or \
                np.linalg.det(rotation) < 0.0:
            raise InvalidInputError('box rotation must be orthonormal with det +1')
        if np.any(size <= 0.0):
            raise InvalidInputError(f'box size must be > 0 m on every axis, got {size.tolist()}')
        return cls('box', _frozen(center), _frozen(rotation), _frozen(size))

    @property
    def placement(self) -> pin.SE3:
        """T_base_object as a Pinocchio SE3."""
        return pin.SE3(np.array(self.rotation), np.array(self.center))

    def shape(self) -> coal.ShapeBase:
        """The coal shape in the object's own frame."""
        if self.kind == 'cylinder':
            return coal.Cylinder(float(self.size[0]) / 2.0, float(self.size[2]))
        return coal.Box(*(float(s) for s in self.size))


def scene_object_from_handle(handle, *, floor: float | None = None) -> SceneObject:
    """The collision shape of a detected handle (perception's Handle): its box, or its
    cylinder over the whole object's span along the axis (``handle.object_span``, where
    known), with a box part for each of ``handle.object_parts`` (wider than the handle).

    floor: the table top's height [m] in the handle's frame, or None. An upright cylinder
    then reaches down to it (ar601m_grasp.scene.down_to_floor): arm paths through the part
    of the object the detector did not fit pushed the bottle off the table; so did fingers
    passing over the handle's top through the bottle's upper half (bench seed 8, and by its
    message one CI run's default-pose trial).
    """
    if handle.kind == 'box' and handle.box_size is not None and handle.box_rotation is not None:
        return SceneObject.box(handle.center, handle.box_rotation, handle.box_size)
    center, extent = np.asarray(handle.center, dtype=float), float(handle.extent)
    span = getattr(handle, 'object_span', None)
    if span is not None:
        lo, hi = min(float(span[0]), -0.5 * extent), max(float(span[1]), 0.5 * extent)
        unit = np.asarray(handle.axis, dtype=float)
        center = center + 0.5 * (lo + hi) * unit / max(float(np.linalg.norm(unit)), 1e-12)
        extent = hi - lo
    if floor is not None:
        center, extent = down_to_floor(center, handle.axis, extent, floor)
    return SceneObject.cylinder(center, handle.axis, float(handle.radius), extent).with_parts(
        SceneObject.box(part.center, part.rotation, part.size)
        for part in getattr(handle, 'object_parts', ()))


def table_top(config: SceneConfig) -> float | None:
    """The height of the scene's table top [m] (None without a table)."""
    return float(config.table.top_z) if config.table.enabled else None


def table_shape(table: TableConfig) -> tuple[coal.Box, pin.SE3]:
    """The table top as a coal Box and its placement T_base_table."""
    size = (table.x_max - table.x_min, table.y_max - table.y_min, table.thickness)
    center = np.array([(table.x_min + table.x_max) / 2.0, (table.y_min + table.y_max) / 2.0,
                       table.top_z - table.thickness / 2.0])
    return coal.Box(*size), pin.SE3(np.eye(3), center)


def outer_points(shape: coal.CollisionGeometry) -> np.ndarray:
    """Points (N, 3) in the shape's frame whose convex hull contains the shape [m]."""
    kind = type(shape).__name__
    if kind == 'Box':
        half_sides = np.asarray(shape.halfSide, dtype=float)
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return signs * half_sides
    if kind in ('Cylinder', 'Capsule'):
        sides = HULL_POLYGON_SIDES
        angles = 2.0 * np.pi * np.arange(sides) / sides
        radius = float(shape.radius) / np.cos(np.pi / sides)
        ring = np.column_stack([radius * np.cos(angles), radius * np.sin(angles),
                                np.zeros(sides)])
        half = float(shape.halfLength) + (float(shape.radius) if kind == 'Capsule' else 0.0)
        return np.vstack([ring + [0.0, 0.0, -half], ring + [0.0, 0.0, half]])
    if kind == 'Sphere':
        # The bounding cube: conservative, and no hand link of ours is a sphere.
        return outer_points(coal.Box(*(2.0 * float(shape.radius),) * 3))
    raise UrdfError(f'collision shape {kind} cannot join a hand hull; supported: Box, '
                    'Cylinder, Capsule, Sphere')


def convex_hull(points: Iterable[np.ndarray]) -> coal.ConvexBase:
    """coal's convex hull (qhull) of points (N, 3) [m]."""
    vertices = coal.StdVec_Vec3s()
    for point in np.asarray(list(points), dtype=float).reshape(-1, 3):
        vertices.append(point)
    return coal.Convex.convexHull(vertices, False, '')
