"""Synthetic depth clouds: a ray-cast Kinect v1 looking at primitive shapes on a table.

A reusable generator for tests and benchmarks: each pixel's ray is intersected with analytic
primitives (boxes, capped cylinders, cone frustums with an optional open top), so only what a
camera would see is returned (the visible half of a cylinder, the inside of a cup through its
opening, 2-3 faces of a box). Depth noise follows the Kinect v1 model of Nguyen, Izadi and
Lovell (2012), sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 [m], applied along the view ray; the
optional lateral noise shifts the pixel [px]. The result is organised, (H, W, 3) in base_link,
with NaN where there is no return, as the simulated or a real Kinect gives it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.perception.sensor import (  # noqa: F401 (re-exported for the tests)
    HEAD_CAMERA_XYZ,
    KINECT_HEIGHT_PX,
    KINECT_HFOV_DEG,
    KINECT_MAX_RANGE_M,
    KINECT_MIN_RANGE_M,
    KINECT_VFOV_DEG,
    KINECT_WIDTH_PX,
    NOISE_DEPTH0,
    NOISE_QUADRATIC,
    NOISE_SIGMA0,
)

# The noise model and the head camera's place: one definition, in sensor.py.
HEAD_CAMERA_RPY = (0.0, math.radians(55.0), math.radians(-20.0))  # [rad], URDF fixed axes
OPTICAL_RPY = (-math.pi / 2, 0.0, -math.pi / 2)
# Our synthetic table top in base_link [m]: where that camera sees it 0.6-1.0 m away.
DEFAULT_TABLE_Z = -0.10
# Where the head camera's optical axis meets that table [m] (x, y in base_link).
DEFAULT_OBJECT_XY = (0.45, -0.14)

_MISS = np.inf
_EPS = 1e-12


@dataclass(frozen=True)
class DepthCamera:
    """A pinhole depth camera with the Kinect v1's image, range and noise model."""

    width: int = KINECT_WIDTH_PX
    height: int = KINECT_HEIGHT_PX
    fov_x_deg: float = KINECT_HFOV_DEG
    fov_y_deg: float = KINECT_VFOV_DEG
    min_depth: float = KINECT_MIN_RANGE_M  # [m]
    max_depth: float = KINECT_MAX_RANGE_M  # [m]
    noise_sigma0: float = NOISE_SIGMA0  # [m]
    noise_quadratic: float = NOISE_QUADRATIC  # [1/m]
    noise_depth0: float = NOISE_DEPTH0  # [m]
    lateral_noise_px: float = 0.0  # [px]; OBJECTS.md gives about 0.8 for a real Kinect

    @property
    def fx(self) -> float:
        """Focal length [px] along the image's x (columns)."""
        return self.width / 2 / math.tan(math.radians(self.fov_x_deg) / 2)

    @property
    def fy(self) -> float:
        """Focal length [px] along the image's y (rows)."""
        return self.height / 2 / math.tan(math.radians(self.fov_y_deg) / 2)

    def depth_sigma(self, depth: np.ndarray) -> np.ndarray:
        """Axial noise standard deviation [m] at depth [m]."""
        return self.noise_sigma0 + self.noise_quadratic * (depth - self.noise_depth0) ** 2

    def rays_optical(self) -> np.ndarray:
        """Unnormalised ray directions (H, W, 3) in the optical frame, z component 1."""
        u = (np.arange(self.width) + 0.5 - self.width / 2) / self.fx
        v = (np.arange(self.height) + 0.5 - self.height / 2) / self.fy
        rays = np.empty((self.height, self.width, 3))
        rays[..., 0] = u[None, :]
        rays[..., 1] = v[:, None]
        rays[..., 2] = 1.0
        return rays


def pose_from_xyz_rpy(xyz, rpy) -> np.ndarray:
    """4x4 transform from a translation [m] and URDF fixed-axis roll, pitch, yaw [rad]."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler('xyz', rpy).as_matrix()
    T[:3, 3] = xyz
    return T


def head_camera_pose() -> np.ndarray:
    """T_base_optical (4, 4) of the URDF's head Kinect (camera_depth_optical_frame)."""
    return pose_from_xyz_rpy(HEAD_CAMERA_XYZ, HEAD_CAMERA_RPY) @ pose_from_xyz_rpy(
        (0.0, 0.0, 0.0), OPTICAL_RPY)


def look_at(eye_base, target_base, up_base=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_base_optical (4, 4) of a camera at eye [m] whose optical axis (z) points at target."""
    eye = np.asarray(eye_base, dtype=float)
    z = np.asarray(target_base, dtype=float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up_base, dtype=float))  # image x (right) = forward x up
    if np.linalg.norm(x) < 1e-9:
        raise InvalidInputError('look_at: view direction is parallel to up; choose another up')
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = eye
    return T


class Primitive(Protocol):
    """A shape that rays can hit."""

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Ray parameter t (N,) of the first hit of origin + t dirs, inf where none."""
        ...

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre (3,) [m] and radius [m] of a sphere that holds the shape."""
        ...


def _nearest(*candidates: np.ndarray) -> np.ndarray:
    stacked = np.stack(candidates)
    stacked[~(stacked > _EPS)] = _MISS
    return stacked.min(axis=0)


@dataclass(frozen=True)
class Box:
    """A box: centre [m], size (3,) [m] along the columns of rotation (R_base_box)."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    rotation: tuple[tuple[float, ...], ...] = ((1, 0, 0), (0, 1, 0), (0, 0, 1))

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        R = np.asarray(self.rotation, dtype=float)
        o = (origin - np.asarray(self.center)) @ R
        d = np.einsum('ij,jk->ik', dirs, R)
        half = np.asarray(self.size) / 2
        t_near = np.full(len(d), -np.inf)
        t_far = np.full(len(d), np.inf)
        with np.errstate(divide='ignore', invalid='ignore'):
            for axis in range(3):  # the slab method, one axis at a time
                inverse = 1.0 / d[:, axis]
                t1 = (-half[axis] - o[axis]) * inverse
                t2 = (half[axis] - o[axis]) * inverse
                np.fmax(t_near, np.minimum(t1, t2), out=t_near)
                np.fmin(t_far, np.maximum(t1, t2), out=t_far)
        hit = (t_near <= t_far) & (t_far > _EPS)
        t = np.where(t_near > _EPS, t_near, t_far)
        return np.where(hit, t, _MISS)

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        return np.asarray(self.center, dtype=float), float(np.linalg.norm(self.size)) / 2


def _axis_frame(axis) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    return a / np.linalg.norm(a)


@dataclass(frozen=True)
class Cylinder:
    """A capped cylinder: centre (mid-length) [m], axis, radius [m], length [m]."""

    center: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    length: float

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        return Frustum(tuple(np.asarray(self.center) - _axis_frame(self.axis) * self.length / 2),
                       self.axis, self.radius, self.radius, self.length,
                       open_top=False).intersect(origin, dirs)

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        return np.asarray(self.center, dtype=float), math.hypot(self.radius, self.length / 2)


@dataclass(frozen=True)
class Frustum:
    """A cone frustum from base [m] along axis: radii at the bottom and top [m], height [m].

    With open_top the top disk is missing (a cup): rays entering there see the inner wall and
    the bottom's inside; the wall is taken as infinitely thin.
    """

    base: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius_bottom: float
    radius_top: float
    height: float
    open_top: bool = False

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        a = _axis_frame(self.axis)
        w = origin - np.asarray(self.base, dtype=float)
        slope = (self.radius_top - self.radius_bottom) / self.height
        w_a = float(w @ a)
        d_a = np.einsum('ij,j->i', dirs, a)
        w_perp = w - w_a * a
        d_perp = dirs - d_a[:, None] * a
        rad0 = self.radius_bottom + slope * w_a
        qa = np.einsum('ij,ij->i', d_perp, d_perp) - slope**2 * d_a**2
        qb = 2 * (np.einsum('ij,j->i', d_perp, w_perp) - slope * d_a * rad0)
        qc = float(w_perp @ w_perp) - rad0**2
        disc = qb**2 - 4 * qa * qc
        with np.errstate(divide='ignore', invalid='ignore'):
            root = np.sqrt(np.where(disc >= 0, disc, np.nan))
            walls = []
            for sign in (-1.0, 1.0):
                t = (-qb + sign * root) / (2 * qa)
                s = w_a + t * d_a
                walls.append(np.where((s >= 0) & (s <= self.height), t, _MISS))
            caps = [self._cap(w, w_a, d_a, dirs, a, 0.0, self.radius_bottom)]
            if not self.open_top:
                caps.append(self._cap(w, w_a, d_a, dirs, a, self.height, self.radius_top))
        return _nearest(*walls, *caps)

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        center = np.asarray(self.base, dtype=float) + _axis_frame(self.axis) * self.height / 2
        return center, math.hypot(max(self.radius_bottom, self.radius_top), self.height / 2)

    @staticmethod
    def _cap(w, w_a, d_a, dirs, a, s_cap, radius) -> np.ndarray:
        t = (s_cap - w_a) / d_a
        p = w[None, :] + t[:, None] * dirs
        p_perp = p - np.einsum('ij,j->i', p, a)[:, None] * a
        inside = np.einsum('ij,ij->i', p_perp, p_perp) <= radius**2
        return np.where(inside, t, _MISS)


@dataclass(frozen=True)
class RenderedCloud:
    """An organised synthetic cloud: points (H, W, 3) [m] in base_link (NaN: no return) and
    labels (H, W): index of the primitive each pixel hit, -1 for none."""

    points: np.ndarray
    labels: np.ndarray


def render(primitives, T_base_optical: np.ndarray, *, camera: DepthCamera | None = None,
           rng: np.random.Generator | None = None) -> RenderedCloud:
    """Ray-cast primitives with a depth camera at T_base_optical (4, 4).

    Args:
        primitives: shapes with ``intersect``, in base_link.
        T_base_optical: the camera's optical frame (z forward, x right, y down) in base_link.
        camera: image size, range and noise model; the Kinect v1 by default.
        rng: noise source; None gives a noise-free cloud.
    """
    camera = camera or DepthCamera()
    T = check_pose(T_base_optical)
    rays_opt = camera.rays_optical().reshape(-1, 3)
    origin = T[:3, 3].copy()
    R = T[:3, :3]
    dirs = _rotate(rays_opt, R)  # optical z is 1, so t is the depth [m]
    depth = np.full(len(dirs), _MISS)
    labels = np.full(len(dirs), -1, dtype=np.int64)
    unit = dirs / np.sqrt(np.einsum('ij,ij->i', dirs, dirs))[:, None]
    for index, primitive in enumerate(primitives):
        # Cull rays that miss the bounding sphere: objects cover a few % of the image.
        center, radius = primitive.bounding_sphere()
        offset = center - origin
        along = np.einsum('ij,j->i', unit, offset)
        near = (float(offset @ offset) - along**2 <= radius**2) & (along > -radius)
        rows = np.flatnonzero(near)
        t = primitive.intersect(origin, dirs[rows])
        closer = t < depth[rows]
        depth[rows[closer]] = t[closer]
        labels[rows[closer]] = index
    valid = (depth >= camera.min_depth) & (depth <= camera.max_depth)
    labels[~valid] = -1
    rays = rays_opt.copy()
    if rng is not None:
        noise = rng.standard_normal(len(depth))
        depth = np.where(valid, depth, np.nan)
        depth = depth + camera.depth_sigma(depth) * noise
        if camera.lateral_noise_px > 0:
            shift = rng.standard_normal((len(depth), 2)) * camera.lateral_noise_px
            rays[:, 0] += shift[:, 0] / camera.fx
            rays[:, 1] += shift[:, 1] / camera.fy
    points_opt = rays * np.where(valid, depth, np.nan)[:, None]  # NaN: no return
    points = _rotate(points_opt, R) + origin
    shape = (camera.height, camera.width)
    return RenderedCloud(points.reshape(*shape, 3), labels.reshape(shape))


def _rotate(vectors: np.ndarray, R: np.ndarray) -> np.ndarray:
    """R @ v for each row v of vectors (N, 3). einsum rather than matmul: a tall (N, 3)
    product goes to multi-threaded BLAS, which stalls on a busy machine."""
    return np.einsum('ij,kj->ik', vectors, R)


def check_pose(T) -> np.ndarray:
    """T as a (4, 4) float array, or InvalidInputError."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InvalidInputError(f'a camera pose must be a finite 4x4 matrix, got {T.shape}')
    return T


@dataclass(frozen=True)
class TabletopScene:
    """Primitives on a horizontal table top at table_z [m] in base_link."""

    objects: tuple = ()
    table_z: float = DEFAULT_TABLE_Z
    table_center_xy: tuple[float, float] = (0.55, -0.1)
    table_size_xy: tuple[float, float] = (1.6, 2.0)
    table_thickness: float = 0.03
    extra: tuple = field(default=())

    @property
    def table(self) -> Box:
        """The table top as a box whose upper face is at table_z."""
        cx, cy = self.table_center_xy
        sx, sy = self.table_size_xy
        return Box((cx, cy, self.table_z - self.table_thickness / 2),
                   (sx, sy, self.table_thickness))

    def primitives(self) -> tuple:
        """The table first (label 0), then the objects in order (labels 1, 2, ...)."""
        return (self.table, *self.objects, *self.extra)


def upright_cylinder(xy, radius: float, height: float, table_z: float = DEFAULT_TABLE_Z):
    """A cylinder standing on the table at xy [m]."""
    return Cylinder((xy[0], xy[1], table_z + height / 2), (0.0, 0.0, 1.0), radius, height)


def lying_cylinder(xy, radius: float, length: float, yaw: float, clearance: float,
                   table_z: float = DEFAULT_TABLE_Z):
    """A horizontal cylinder along yaw [rad], its lowest line clearance [m] above the table."""
    axis = (math.cos(yaw), math.sin(yaw), 0.0)
    return Cylinder((xy[0], xy[1], table_z + clearance + radius), axis, radius, length)


def cup(xy, radius_bottom: float = 0.025, radius_top: float = 0.0375, height: float = 0.095,
        table_z: float = DEFAULT_TABLE_Z) -> Frustum:
    """An open-top conical cup standing on the table (OBJECTS.md's plastic cup by default)."""
    return Frustum((xy[0], xy[1], table_z), (0.0, 0.0, 1.0), radius_bottom, radius_top, height,
                   open_top=True)


def upright_box(xy, size, yaw: float, table_z: float = DEFAULT_TABLE_Z) -> Box:
    """A box of size (x, y, z) [m] standing on the table, turned by yaw [rad]."""
    R = Rotation.from_euler('z', yaw).as_matrix()
    return Box((xy[0], xy[1], table_z + size[2] / 2), tuple(size),
               tuple(tuple(row) for row in R))


def render_scene(scene: TabletopScene, *, T_base_optical: np.ndarray | None = None,
                 camera: DepthCamera | None = None, seed: int | None = 0) -> RenderedCloud:
    """Render a table-top scene with the head camera (default) and seeded noise (None: none)."""
    T = head_camera_pose() if T_base_optical is None else T_base_optical
    rng = None if seed is None else np.random.default_rng(seed)
    return render(scene.primitives(), T, camera=camera, rng=rng)
