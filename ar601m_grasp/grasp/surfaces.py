"""The handle as a surface the fingers close on: a truncated cone (a cylinder when untapered)
or an oriented box, with signed distances, closest points and inward normals.

A handle from the detector is a set of aligned cylindrical shells with one fitted radius. A
conical object (the cup) gives shells whose radii change along the axis: when a straight line
fitted to (axial position, radius) of the shells changes the radius by more than a threshold
over the extent, the surface is that cone; otherwise it is the cylinder of the handle's
radius. The surface only exists within the handle's extent: a finger beyond it touches
nothing (the solver does not know what the object is like there).

Distances to a cone are exact: the closest point of a surface of revolution lies in the
meridian half-plane of the query point, where the lateral surface is a segment.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ar601m_grasp.errors import InvalidInputError, check_finite
from ar601m_grasp.scene import down_to_floor, is_upright

HANDLE_KINDS = ('cylinder', 'box')
_ZERO_NORM = 1e-9
_ORTHONORMAL_ATOL = 1e-6


class HandleLike(Protocol):
    """What the grasp synthesis reads of a handle (ar601m_grasp.perception.handles.Handle):
    kind 'cylinder' or 'box', center (3,) [m], axis (3,), radius [m], extent [m], shells (a
    ShellArray or a sequence of shells with center and radius; may be empty or None), and
    for a box box_size (3,) [m] and box_rotation (3, 3)."""

    @property
    def kind(self) -> str: ...
    @property
    def center(self) -> np.ndarray: ...
    @property
    def axis(self) -> np.ndarray: ...
    @property
    def radius(self) -> float: ...
    @property
    def extent(self) -> float: ...
    @property
    def shells(self) -> Any: ...
    @property
    def box_size(self) -> np.ndarray | None: ...
    @property
    def box_rotation(self) -> np.ndarray | None: ...


@dataclass(frozen=True)
class SurfaceQuery:
    """Closest surface points of N query points.

    distance: (N,) signed distance [m], > 0 outside the object, +inf where the point lies
    beyond the handle's extent (no surface there); points: (N, 3) the closest surface points
    [m]; normals: (N, 3) unit inward normals (into the object, the way a finger pushes).
    """

    distance: np.ndarray
    points: np.ndarray
    normals: np.ndarray


@dataclass(frozen=True)
class ConeSurface:
    """Lateral surface of a truncated cone: radius r(s) = radius + slope * s for axial
    coordinate s in [-extent/2, extent/2] about ``center`` along the unit ``axis``.
    slope = 0 is a cylinder. center (3,) [m], radius at the centre [m], slope [-]."""

    center: np.ndarray
    axis: np.ndarray
    radius: float
    slope: float
    extent: float
    _fallback: np.ndarray = field(init=False, repr=False, compare=False)

    _profile: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        helper = np.eye(3)[int(np.argmin(np.abs(self.axis)))]
        fallback = np.cross(self.axis, helper)
        object.__setattr__(self, '_fallback', fallback / np.linalg.norm(fallback))
        # The meridian segment (s0, r0) -> (s1, r1) and its length.
        s0, s1 = -0.5 * self.extent, 0.5 * self.extent
        r0, r1 = self.radius + self.slope * s0, self.radius + self.slope * s1
        object.__setattr__(self, '_profile',
                           (s0, s1, r0, r1, s1 - s0, r1 - r0, float(np.hypot(s1 - s0, r1 - r0))))

    @property
    def pinch_diameter(self) -> float:
        """The diameter the thumb and index close on, at the centre [m]."""
        return 2.0 * self.radius

    def radius_at(self, s: np.ndarray) -> np.ndarray:
        """Radius [m] at axial coordinates s [m]."""
        return self.radius + self.slope * np.asarray(s, dtype=np.float64)

    def query(self, points: np.ndarray) -> SurfaceQuery:
        """Closest points on the lateral surface of points (N, 3) [m]."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        rel = p - self.center
        s = rel @ self.axis
        radial = rel - s[:, None] * self.axis
        rho = np.linalg.norm(radial, axis=1)
        w = _radial_units(radial, rho, self._fallback)
        s0, s1, r0, r1, ds, dr, length = self._profile
        t = np.clip(((s - s0) * ds + (rho - r0) * dr) / (length * length), 0.0, 1.0)
        qs, qr = s0 + t * ds, r0 + t * dr
        distance = np.hypot(s - qs, rho - qr)
        distance = np.where(rho >= self.radius + self.slope * s, distance, -distance)
        distance = np.where((s >= s0) & (s <= s1), distance, np.inf)
        outward = (-dr / length) * self.axis + (ds / length) * w
        surface = self.center + qs[:, None] * self.axis + qr[:, None] * w
        return SurfaceQuery(distance, surface, -outward)


@dataclass(frozen=True)
class BoxSurface:
    """An oriented box: center (3,) [m], R_base_box (3, 3) columns = box axes, half (3,) the
    half sizes [m]; ``pinch_axis`` (index of the box axis the thumb and index close along)."""

    center: np.ndarray
    R_base_box: np.ndarray
    half: np.ndarray
    pinch_axis: int
    axis: np.ndarray

    @property
    def pinch_diameter(self) -> float:
        """The box's width between the thumb and the index [m]."""
        return 2.0 * float(self.half[self.pinch_axis])

    @property
    def pinch_direction(self) -> np.ndarray:
        """(3,) unit: the box axis the thumb-index line must follow."""
        return self.R_base_box[:, self.pinch_axis]

    def query(self, points: np.ndarray) -> SurfaceQuery:
        """Closest points on the box's faces of points (N, 3) [m]."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        local = (p - self.center) @ self.R_base_box
        beyond = np.abs(local) - self.half
        inside = np.all(beyond <= 0.0, axis=1)
        face = np.argmax(beyond, axis=1)  # inside: the nearest face; outside: farthest beyond
        rows = np.arange(len(p))
        side = np.where(local[rows, face] >= 0.0, 1.0, -1.0)
        surface = np.where(inside[:, None], local, np.clip(local, -self.half, self.half))
        surface[rows, face] = side * self.half[face]
        outside_distance = np.linalg.norm(local - surface, axis=1)
        distance = np.where(inside, beyond[rows, face], outside_distance)
        normal_local = np.zeros_like(local)
        normal_local[rows, face] = -side
        return SurfaceQuery(distance, self.center + surface @ self.R_base_box.T,
                            normal_local @ self.R_base_box.T)


Surface = ConeSurface | BoxSurface


def _radial_units(radial: np.ndarray, rho: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Unit radial directions (N, 3); ``fallback`` (a perpendicular of the axis) on the axis."""
    safe = rho > _ZERO_NORM
    return np.where(safe[:, None], radial / np.where(safe, rho, 1.0)[:, None], fallback)


def _positive(name: str, value: Any, valid: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f'{name} must be {valid}, got {value!r}') from exc
    if not np.isfinite(number) or number <= 0.0:
        raise InvalidInputError(f'{name} must be {valid}, got {value!r}')
    return number


def unit_axis(name: str, value: Any) -> np.ndarray:
    """A finite, non-zero 3-vector made unit; InvalidInputError otherwise."""
    axis = check_finite(name, value, shape=(3,))
    norm = float(np.linalg.norm(axis))
    if norm < _ZERO_NORM:
        raise InvalidInputError(f'{name} must be a non-zero 3-vector (a direction), got {axis}')
    return axis / norm


def surface_from_handle(handle: HandleLike, *, taper_threshold: float) -> Surface:
    """The surface the fingers close on, from a detector handle; checks the handle.

    Args:
        handle: kind 'cylinder' or 'box', centre (3,) [m], axis (3,), radius [m] > 0 (the
            pinch diameter is 2 radius), extent [m] > 0; a box also needs box_size (3,) [m]
            and box_rotation (3, 3).
        taper_threshold: a cylinder whose shells' fitted radius changes by more than this
            over the extent [m] becomes a cone.
    Raises:
        InvalidInputError: what is wrong with the handle, and what is valid.
    """
    kind = getattr(handle, 'kind', None)
    if kind not in HANDLE_KINDS:
        raise InvalidInputError(f'handle kind must be one of {HANDLE_KINDS}, got {kind!r}')
    center = check_finite('handle center', handle.center, shape=(3,))
    axis = unit_axis('handle axis', handle.axis)
    radius = _positive('handle radius', handle.radius,
                       'finite and > 0 [m] (the diameter is 2 radius)')
    extent = _positive('handle extent', handle.extent, 'finite and > 0 [m]')
    if kind == 'box':
        return _box(handle, center, axis, radius)
    slope = _shell_slope(getattr(handle, 'shells', None), center, axis)
    if abs(slope) * extent <= taper_threshold:
        slope = 0.0
    elif radius - abs(slope) * extent / 2.0 <= 0.0:
        raise InvalidInputError(f'handle shells describe a cone of radius {radius} m and slope '
                                f'{slope} whose radius vanishes within the extent {extent} m')
    return ConeSurface(center=center, axis=axis, radius=radius, slope=slope, extent=extent)


def standing_on(surface: Surface, floor: float,
                span: tuple[float, float] | None = None) -> Surface:
    """An upright cylindrical handle's surface continued down to height ``floor`` [m] (the
    table top, ar601m_grasp.scene.down_to_floor) and, given the object's ``span`` (lo, hi)
    [m] along the axis from the handle's centre (Handle.object_span), up to the span's end
    above; any other surface unchanged.

    A finger below the detected extent found no surface and was commanded fully closed, into
    the object's unfitted part: the pinky at 1.5 rad turned the bottle and the cup in the
    hand. Above it the same: with the hand's little finger up, the ring and little fingers
    flexed beyond the bottle's handle, on its body, fully closed. Only cylinders: their
    radius, and so the pinch diameter, does not change along the axis. Where the object
    narrows above (a bottle's neck), a finger stops on the continued surface, in the air.
    """
    if not isinstance(surface, ConeSurface) or surface.slope != 0.0:
        return surface
    center, extent = down_to_floor(surface.center, surface.axis, surface.extent, floor)
    if span is not None and is_upright(surface.axis):
        # The axis end that is up, and how far the object's points reach beyond it.
        up = 1.0 if surface.axis[2] > 0.0 else -1.0
        beyond = (span[1] if up > 0.0 else -span[0]) - 0.5 * surface.extent
        if beyond > 0.0:
            center = center + 0.5 * beyond * up * surface.axis
            extent += beyond
    if extent == surface.extent:
        return surface
    return ConeSurface(center=center, axis=surface.axis, radius=surface.radius, slope=0.0,
                       extent=extent)


def finger_surface(handle: HandleLike, *, taper_threshold: float, floor: float) -> Surface:
    """The surface the fingers close on: the handle's (surface_from_handle), an upright
    cylinder's continued down to ``floor`` [m] and up to the top of its object's points
    (``handle.object_span``, see standing_on)."""
    return standing_on(surface_from_handle(handle, taper_threshold=taper_threshold), floor,
                       getattr(handle, 'object_span', None))


def _shell_arrays(shells: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (S, 3) [m], radii (S,) [m], weights (S,) of shells given as a ShellArray
    (arrays) or as a sequence of shell objects (each with center, radius, num_points)."""
    if shells is None:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0)
    if hasattr(shells, 'center') and hasattr(shells, 'radius'):
        centers = np.asarray(shells.center, dtype=float).reshape(-1, 3)
        radii = np.asarray(shells.radius, dtype=float).reshape(-1)
        weights = np.asarray(getattr(shells, 'num_points', np.ones(len(radii))), dtype=float)
    else:
        shells = list(shells)
        centers = np.array([np.asarray(sh.center, dtype=float) for sh in shells]).reshape(-1, 3)
        radii = np.array([float(sh.radius) for sh in shells])
        weights = np.array([float(getattr(sh, 'num_points', 1)) for sh in shells])
    return centers, radii, np.maximum(weights.reshape(-1), 1.0)


def _shell_slope(shells: Any, center: np.ndarray, axis: np.ndarray) -> float:
    """Slope dr/ds of the weighted least-squares line through the shells (0 without taper)."""
    centers, r, weight = _shell_arrays(shells)
    if len(r) < 2:
        return 0.0
    if not (np.all(np.isfinite(centers)) and np.all(np.isfinite(r))):
        raise InvalidInputError('handle shells contain NaN or infinite centres or radii')
    s = (centers - center) @ axis
    mean_s = float(np.average(s, weights=weight))
    spread = float(np.average((s - mean_s) ** 2, weights=weight))
    if spread < _ZERO_NORM ** 2:
        return 0.0
    mean_r = float(np.average(r, weights=weight))
    return float(np.average((s - mean_s) * (r - mean_r), weights=weight) / spread)


def _box(handle: HandleLike, center: np.ndarray, axis: np.ndarray, radius: float) -> BoxSurface:
    if handle.box_size is None or handle.box_rotation is None:
        raise InvalidInputError('a box handle needs box_size (3,) [m] and box_rotation (3, 3)')
    size = check_finite('handle box_size', handle.box_size, shape=(3,))
    if np.any(size <= 0.0):
        raise InvalidInputError(f'handle box_size must be positive [m], got {size}')
    R = check_finite('handle box_rotation', handle.box_rotation, shape=(3, 3))
    if not np.allclose(R.T @ R, np.eye(3), atol=_ORTHONORMAL_ATOL) or np.linalg.det(R) <= 0:
        raise InvalidInputError(f'handle box_rotation must be a rotation matrix, got {R}')
    along = int(np.argmax(np.abs(R.T @ axis)))
    across = [i for i in range(3) if i != along]
    pinch = min(across, key=lambda i: abs(size[i] - 2.0 * radius))
    return BoxSurface(center=center, R_base_box=R, half=size / 2.0, pinch_axis=pinch, axis=axis)
