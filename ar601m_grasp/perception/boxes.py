"""Upright boxes from what a camera sees of them: 2-3 faces and the table they stand on.

The bounding box of the visible points is wrong for a box: the hidden faces have no points.
We use what is known instead: the box stands on the table (its bottom is the table plane,
its vertical axis the table normal), its yaw comes from the side faces' normals, each
visible side face gives its own plane, and a hidden face follows from a face that spans the
box: the points of the top (and of a side parallel to an axis) are spread evenly over the
box's length along that axis, so their mean is the middle of that length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from ar601m_grasp.perception.table import TablePlane
from ar601m_grasp.perception.vectors import cross, mean_std, median, percentiles

_MIN_FACE_POINTS = 10  # fewer points on a face: it is not seen
_MIN_SIDE_NORMALS = 5  # fewer side-face normals: the yaw comes from the footprint
_REFINEMENTS = 3  # face assignment and refit rounds
_UNIFORM_HALF_WIDTH = math.sqrt(3.0)  # half width / std of a uniform distribution
_TOP_PERCENTILE = 98.0  # the first guess of the top's height
_MIN_FACE_SPREAD = 0.15  # a seen side's points spread (std) over this x its width; an
# evenly covered face spreads 1 / sqrt(12) = 0.29 x its width
_TOP_BAND = 2.0  # a seen side has points this x the fit distance below the top


@dataclass(frozen=True)
class BoxFit:
    """An upright box: centre (3,) [m], rotation (3, 3) R_base_box with columns (long side,
    short side, up), size (3,) [m] (long, short, height), fit_fraction of the points within
    the fit distance of its surface, and the number of points it was fitted to."""

    center: np.ndarray
    rotation: np.ndarray
    size: np.ndarray
    fit_fraction: float
    num_points: int


def _horizontal_basis(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.array([1.0, 0.0, 0.0]) - up[0] * up
    x /= np.linalg.norm(x)
    return x, cross(up, x)


def _yaw_from_normals(normals: np.ndarray, b1: np.ndarray, b2: np.ndarray) -> float:
    """The yaw [rad] (mod 90 deg) of side normals: circular mean of 4 x their angles."""
    phi = np.arctan2(normals @ b2, normals @ b1)
    weight = np.hypot(normals @ b1, normals @ b2)
    return float(np.angle(np.sum(weight * np.exp(4j * phi))) / 4)


def _yaw_from_footprint(xy: np.ndarray) -> float:
    """The yaw [rad] of the minimum-area rectangle around 2D points (N, 2)."""
    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return 0.0
    edges = np.roll(hull, -1, axis=0) - hull
    angles = np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2)
    c, s = np.cos(angles), np.sin(angles)
    u = hull @ np.stack([c, s])  # (H, A)
    v = hull @ np.stack([-s, c])
    area = np.ptp(u, axis=0) * np.ptp(v, axis=0)
    return float(angles[int(np.argmin(area))])


def _interval(coord: np.ndarray, spanning: np.ndarray, low_face: np.ndarray,
              high_face: np.ndarray) -> tuple[float, float]:
    """The box's interval along one horizontal axis from the coordinates (N,) of its points:
    spanning marks points on faces that span the axis, low/high_face those on the faces
    across it."""
    if np.count_nonzero(spanning) >= _MIN_FACE_POINTS:
        mean, std = mean_std(coord[spanning])
    else:
        mean, std = mean_std(coord)
    half = _UNIFORM_HALF_WIDTH * std
    lo, hi = mean - half, mean + half
    low_seen = np.count_nonzero(low_face) >= _MIN_FACE_POINTS
    high_seen = np.count_nonzero(high_face) >= _MIN_FACE_POINTS
    if low_seen:
        lo = median(coord[low_face])
    if high_seen:
        hi = median(coord[high_face])
    if low_seen and not high_seen:
        hi = max(2 * mean - lo, lo)
    if high_seen and not low_seen:
        lo = min(2 * mean - hi, hi)
    return lo, hi


def box_surface_distance(points: np.ndarray, center: np.ndarray, rotation: np.ndarray,
                         size: np.ndarray) -> np.ndarray:
    """Unsigned distance [m] of points (N, 3) to the surface of a box."""
    q = np.abs((points - center) @ rotation) - np.asarray(size) / 2
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return np.abs(outside + inside)


def fit_upright_box(points: np.ndarray, sample_normals: np.ndarray, table: TablePlane, *,
                    side_normal_cos: float, fit_distance: float) -> BoxFit | None:
    """The upright box standing on table that best explains an object's points (N, 3) [m].

    Args:
        sample_normals: (M, 3) unit normals (any sign) at some of the points: the sides'
            give the yaw (without them, the minimum-area rectangle of the footprint does).
        side_normal_cos: |normal . up| at most this marks a normal as a side's.
        fit_distance: points within this [m] of the box surface fit it; points are
            assigned to the nearest face, then each face is refitted, a few rounds.
    """
    if len(points) < _MIN_FACE_POINTS:
        return None
    up = table.normal
    b1, b2 = _horizontal_basis(up)
    height = table.height(points)
    cos_up = np.abs(sample_normals @ up) if len(sample_normals) else np.empty(0)
    side = sample_normals[cos_up <= side_normal_cos]
    origin = -table.offset * up
    xy = np.column_stack([(points - origin) @ b1, (points - origin) @ b2])
    yaw = (_yaw_from_normals(side, b1, b2) if len(side) >= _MIN_SIDE_NORMALS
           else _yaw_from_footprint(xy))
    ex = math.cos(yaw) * b1 + math.sin(yaw) * b2
    ey = cross(up, ex)
    X, Y = (points - origin) @ ex, (points - origin) @ ey
    top = float(percentiles(height, [_TOP_PERCENTILE])[0])
    box = (*percentiles(X, [2, 98]), *percentiles(Y, [2, 98]), top)
    for _ in range(_REFINEMENTS):
        x_lo, x_hi, y_lo, y_hi, top = box
        distance = np.abs(np.stack([height - top, X - x_lo, X - x_hi, Y - y_lo, Y - y_hi]))
        face = np.argmin(distance, axis=0)
        # A side is seen only if its points reach well below the top and spread across it:
        # the points that a hidden side's (too small) plane attracts lie along the rim of
        # the top or the corner of a seen side. Those points go to their next nearest face.
        across = (Y, Y, X, X)
        widths = (y_hi - y_lo, y_hi - y_lo, x_hi - x_lo, x_hi - x_lo)
        low = height < top - _TOP_BAND * fit_distance
        for side in range(1, 5):
            mine = (face == side) & low
            spread = mean_std(across[side - 1][mine])[1] if mine.any() else 0.0
            if (np.count_nonzero(mine) < _MIN_FACE_POINTS
                    or spread < _MIN_FACE_SPREAD * widths[side - 1]):
                distance[side] = np.inf
        face = np.argmin(distance, axis=0)
        on_top = face == 0
        level = on_top & (np.abs(height - top) <= fit_distance)
        if np.count_nonzero(level) >= _MIN_FACE_POINTS:
            top = median(height[level])
        x_lo, x_hi = _interval(X, on_top | (face == 3) | (face == 4), face == 1, face == 2)
        y_lo, y_hi = _interval(Y, on_top | (face == 1) | (face == 2), face == 3, face == 4)
        box = (x_lo, x_hi, y_lo, y_hi, top)
    x_lo, x_hi, y_lo, y_hi, top = box
    size_x, size_y = x_hi - x_lo, y_hi - y_lo
    if not (size_x > 0 and size_y > 0 and top > 0):
        return None
    center = origin + ex * (x_lo + x_hi) / 2 + ey * (y_lo + y_hi) / 2 + up * top / 2
    long_dir, short_dir = (ex, ey) if size_x >= size_y else (ey, -ex)
    rotation = np.column_stack([long_dir, short_dir, up])
    size = np.array([max(size_x, size_y), min(size_x, size_y), top])
    fraction = float(np.mean(box_surface_distance(points, center, rotation, size)
                             <= fit_distance))
    return BoxFit(center, rotation, size, fraction, len(points))
