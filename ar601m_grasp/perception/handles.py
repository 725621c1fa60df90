"""Handles: aligned shells made into one pose each, refined by a cylinder fit to their points.

Alignment as in handle_detector: a seed shell gathers the shells whose axes are nearly
parallel to its own, whose centres lie near its axis line and whose radii are similar; the
largest set is a handle, its shells are removed, and the search repeats. What we add: the
set's axis, centre and radius are refined by a least-squares cylinder fit (Gauss-Newton) to
all the object's points near the set's surface, and the handle gets an extent and a score.
The refinement also fits a taper (the radius changing linearly along the axis): a tapered
handle such as the cup's cone (half-angle 7.5 deg) seen from one side, plus its far inner
wall seen over the rim, otherwise pulls a plain cylinder's axis 2-3.5 deg off (measured in
test_perception_sim); the handle's radius is the taper's radius at the handle's centre.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ar601m_grasp.arrays import frozen_array
from ar601m_grasp.perception.shells import ShellArray
from ar601m_grasp.perception.vectors import cross, median, percentiles

HandleKind = Literal['cylinder', 'box']
_STEEP = 0.5  # |axis . z| from which an axis is signed to point up (within 60 deg of z)
_EXTENT_PERCENTILES = (1.0, 99.0)  # the inlier points' axial range, robust to strays
_SPAN_PERCENTILES = (0.5, 99.5)    # the object's points' axial range, robust to strays
_FIT_MIN_POINTS = 12
# An object part beyond a handle's end: points wider than the handle's surface by this [m]
# (well above the Kinect's noise at the table, a few mm), at least this many of them.
_PART_WIDER_BY = 0.01
_PART_MIN_POINTS = 20
_ZERO_LENGTH = 1e-9
_PART_MIN_SIZE = 1e-3  # [m]: a part's box is at least this thick along each of its axes
_REGATHER_ROUNDS = 2
_PREFILTER_REACH = 1.0  # the fit's points: within this x (radius + band) of the shells' surface
TAPER_MIN_LENGTH = 1.0  # [radii] of shell centres' span for a taper to be fitted
SILHOUETTE_PERCENTILES = (1.0, 99.0)  # the inliers' width across the view, robust to strays
# [m]: a half width this much narrower than the fit corrects it (on synthetic clouds the
# two agree within 1 mm; on the real mOSD mugs the fit is 5-8 mm wider)
SILHOUETTE_MARGIN = 0.002
_SILHOUETTE_EDGE_FRACTION = 0.8  # both edges seen: points reach this x the half width each side
_MIN_VIEW_ACROSS = 0.2  # sine of the view-axis angle below which there is no silhouette


def canonical_axis(axis: np.ndarray) -> np.ndarray:
    """Unit axes (..., 3) signed to point up if within 60 deg of vertical, else to +x
    (+y if exactly along y): the grasp does not care, but the same handle should print the
    same."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    flip = np.where(np.abs(z) >= _STEEP, z < 0, np.where(x != 0, x < 0, y < 0))
    return axis * np.where(flip, -1.0, 1.0)[..., None]


@dataclass(frozen=True, eq=False)
class ObjectPart:
    """A box around part of an object, in base_link: center (3,) [m], rotation (3, 3)
    R_base_part (first column along the handle's axis), size (3,) full sides [m]."""

    center: np.ndarray
    rotation: np.ndarray
    size: np.ndarray


@dataclass(frozen=True, eq=False)
class Handle:
    """A graspable handle in base_link: the hand's fingers wrap around axis at center.

    kind: 'cylinder' (aligned shells) or 'box' (an object's oriented box: axis along its
    vertical edges, radius half its smaller horizontal side); center (3,) [m], the middle
    of the handle on its axis; axis (3,) unit (see canonical_axis); radius [m]; extent [m]
    along the axis; score in [0, 1], higher is better; shells: the aligned shells (axes
    signed like axis; empty for a box); cluster_id: the object (cluster) it belongs to;
    num_points: object points that support it; box_size (3,) [m] (long horizontal side,
    short horizontal side, height) and box_rotation (3, 3) R_base_box, columns along those
    sides, for a box (None for a cylinder); object_span (lo, hi) [m]: where the object's
    points end along axis, from center (lo <= -extent/2 <= extent/2 <= hi), or None
    (unknown: the handle's own extent). The handle is the part the fingers can wrap, often
    a third of the object; the planner needs the whole object as its obstacle.
    object_parts: boxes around what lies beyond the handle's ends and is wider than it (the
    ladle's bowl), for the planner's obstacle too (see wide_parts).
    """

    kind: HandleKind
    center: np.ndarray
    axis: np.ndarray
    radius: float
    extent: float
    score: float
    shells: ShellArray
    cluster_id: int
    num_points: int
    box_size: np.ndarray | None = None
    box_rotation: np.ndarray | None = None
    object_span: tuple[float, float] | None = None
    object_parts: tuple[ObjectPart, ...] = ()

    @property
    def diameter(self) -> float:
        """2 radius [m]: the width the thumb and index close on."""
        return 2.0 * self.radius


def align_shells(shells: ShellArray, *, distance: float, orientation: float,
                 radius_tolerance: float, min_shells: int, max_sets: int) -> list[np.ndarray]:
    """Index sets (into shells) of aligned shells, largest first, at most max_sets.

    Shell j joins seed i when sin(angle(a_i, a_j)) <= orientation, the distance of c_j
    from i's axis line <= distance [m], and |r_j - r_i| <= radius_tolerance [m]; shells
    of different clusters never align. A set needs at least min_shells shells.
    """
    a, r = shells.axis, shells.radius
    c = shells.center - shells.center.mean(axis=0) if len(shells) else shells.center
    cosine = np.clip(np.abs(a @ a.T), 0.0, 1.0)
    sine = np.sqrt(1.0 - cosine**2)
    # d[i, j] = c_j - c_i without the (S, S, 3) array: |d|^2 and a_i . d from Gram matrices.
    cc = np.einsum('ij,ij->i', c, c)
    d2 = cc[None, :] + cc[:, None] - 2.0 * (c @ c.T)
    along = a @ c.T - np.einsum('ij,ij->i', a, c)[:, None]
    off_axis = np.sqrt(np.maximum(d2 - along**2, 0.0))
    compatible = ((sine <= orientation) & (off_axis <= distance)
                  & (np.abs(r[None, :] - r[:, None]) <= radius_tolerance)
                  & (shells.cluster[None, :] == shells.cluster[:, None]))
    alive = np.ones(len(shells), dtype=bool)
    sets: list[np.ndarray] = []
    while len(sets) < max_sets and alive.any():
        counts = (compatible & alive[None, :]).sum(axis=1) * alive
        seed = int(np.argmax(counts))
        if counts[seed] < min_shells:
            break
        members = np.flatnonzero(compatible[seed] & alive)
        for _ in range(_REGATHER_ROUNDS):
            # Re-gather around the set's mean line: a seed's own axis is noisy, and a long
            # handle would otherwise split into pieces along it.
            members = _regather(shells, members, alive, distance=distance,
                                orientation=orientation, radius_tolerance=radius_tolerance)
        alive[members] = False
        sets.append(members)
    return sets


def _regather(shells: ShellArray, members: np.ndarray, alive: np.ndarray, *, distance: float,
              orientation: float, radius_tolerance: float) -> np.ndarray:
    """The alive shells of the members' cluster aligned with the members' mean line."""
    axes = shells.axis[members]
    axis = (axes * np.where(axes @ axes[0] < 0, -1.0, 1.0)[:, None]).mean(axis=0)
    axis /= np.linalg.norm(axis)
    point = shells.center[members].mean(axis=0)
    radius = median(shells.radius[members])
    d = shells.center - point
    off_axis = np.linalg.norm(d - np.outer(d @ axis, axis), axis=1)
    sine = np.sqrt(np.maximum(1.0 - (shells.axis @ axis) ** 2, 0.0))
    aligned = (alive & (shells.cluster == shells.cluster[members[0]])
               & (sine <= orientation) & (off_axis <= distance)
               & (np.abs(shells.radius - radius) <= radius_tolerance))
    return np.flatnonzero(aligned) if aligned.sum() >= len(members) else members


def _perpendicular_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    e1 = cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    return e1, cross(axis, e1)


@dataclass(frozen=True)
class CylinderFit:
    """A least-squares cylinder: point (3,) on the axis [m], unit axis (3,), radius [m] at
    point, rms residual [m], the mask (N,) of the points that were fitted, and the taper
    [m/m]: the radius at s [m] along axis from point is radius + taper s (0 unless fitted)."""

    point: np.ndarray
    axis: np.ndarray
    radius: float
    rms: float
    inliers: np.ndarray
    taper: float = 0.0

    def radius_at(self, along: float) -> float:
        """The radius [m] at a coordinate along axis from point [m]."""
        return self.radius + self.taper * along


def _cylinder_residuals(points, point, axis, radius, taper=0.0):
    d = points - point
    along = d @ axis
    radial_vec = d - along[:, None] * axis
    dist = np.linalg.norm(radial_vec, axis=1)
    return d, along, radial_vec, dist, dist - (radius + taper * along)


def fit_cylinder(points: np.ndarray, point: np.ndarray, axis: np.ndarray, radius: float, *,
                 band: float, axial_range: tuple[float, float], iterations: int,
                 fit_taper: bool = False) -> CylinderFit | None:
    """Refine a cylinder to points (N, 3) [m] by Gauss-Newton on the radial residuals.

    The points within band [m] of the surface and within axial_range [m] (along axis from
    point) take part; the selection is redone after each iteration. With fit_taper the
    radius may change linearly along the axis (a cone's frustum). None if too few points.
    """
    point, axis = np.asarray(point, float), np.asarray(axis, float) / np.linalg.norm(axis)
    lo, hi = axial_range
    taper = 0.0
    inliers = np.zeros(len(points), dtype=bool)
    for iteration in range(iterations + 1):
        _, along, radial_vec, dist, residual = _cylinder_residuals(points, point, axis, radius,
                                                                   taper)
        inliers = (np.abs(residual) <= band) & (along >= lo) & (along <= hi)
        if np.count_nonzero(inliers) < _FIT_MIN_POINTS:
            return None
        if iteration == iterations:
            break
        e1, e2 = _perpendicular_basis(axis)
        u = radial_vec[inliers] / np.maximum(dist[inliers], 1e-12)[:, None]
        s = along[inliers]
        # d(dist)/d(point shift e_k) = -u.e_k; d(dist)/d(axis tilt e_k) = -s u.e_k.
        # d(residual)/d(radius) = -1; d(residual)/d(taper) = -s.
        u1, u2 = u @ e1, u @ e2
        columns = [-u1, -u2, -s * u1, -s * u2, -np.ones(len(s))]
        if fit_taper:
            columns.append(-s)
        J = np.column_stack(columns)
        try:  # normal equations: a 5-6 unknown solve, not an SVD of the (N, 6) Jacobian
            step = np.linalg.solve(J.T @ J, -(J.T @ residual[inliers]))
        except np.linalg.LinAlgError:
            step, *_ = np.linalg.lstsq(J, -residual[inliers], rcond=None)
        point = point + step[0] * e1 + step[1] * e2
        axis = axis + step[2] * e1 + step[3] * e2
        axis /= np.linalg.norm(axis)
        radius = float(radius + step[4])
        if fit_taper:
            taper = float(taper + step[5])
        # Keep the reference point level with the inliers' middle so that tilts stay small.
        middle = float(np.mean(s))
        point = point + axis * middle
        radius += taper * middle
        lo, hi = lo - middle, hi - middle
    rms = float(np.sqrt(np.mean(residual[inliers] ** 2)))
    return CylinderFit(point, axis, radius, rms, inliers, taper)


def cylinder_handle(shells: ShellArray, points: np.ndarray, *, cluster_id: int, band: float,
                    iterations: int, min_shells: int, viewpoint: np.ndarray | None = None
                    ) -> Handle | None:
    """The handle of one set of aligned shells, refined on its object's points (N, 3) [m];
    with the camera's viewpoint (3,) [m], its radius is checked by its silhouette (see
    silhouette_radius)."""
    seed_axis = shells.axis[0]
    signs = np.where(shells.axis @ seed_axis < 0, -1.0, 1.0)
    axis = (shells.axis * signs[:, None]).mean(axis=0)
    axis /= np.linalg.norm(axis)
    point = shells.center.mean(axis=0)
    radius = median(shells.radius)
    # Only between the shells' centres: beyond them a cap's rim would pass the band test.
    along = (shells.center - point) @ axis
    axial_range = (float(along.min()), float(along.max()))
    # A taper and a tilt both explain a radius that changes along a short, half-seen patch:
    # on one shorter than TAPER_MIN_LENGTH radii, the taper is not fitted.
    long_enough = axial_range[1] - axial_range[0] >= TAPER_MIN_LENGTH * radius
    # The fit looks only near the shells (it tilts and shifts little): the rest of a big
    # object's points need not be visited at every iteration.
    offsets = points - point
    along_all = offsets @ axis
    radial_all = np.linalg.norm(offsets - np.outer(along_all, axis), axis=1)
    reach = radius + _PREFILTER_REACH * (radius + band)
    nearby = np.flatnonzero((radial_all <= reach) & (along_all >= axial_range[0] - reach)
                            & (along_all <= axial_range[1] + reach))
    fit = fit_cylinder(points[nearby], point, axis, radius, band=band,
                       axial_range=axial_range, iterations=iterations, fit_taper=long_enough)
    if fit is None or not fit.radius > 0:
        return None
    inliers = np.zeros(len(points), dtype=bool)
    inliers[nearby[fit.inliers]] = True
    fit = dataclasses.replace(fit, inliers=inliers)
    axis = canonical_axis(fit.axis)
    flipped = float(axis @ fit.axis) < 0.0  # the taper runs along fit.axis
    along_points = (points[fit.inliers] - fit.point) @ axis
    p_lo, p_hi = percentiles(along_points, _EXTENT_PERCENTILES)
    along_shells = (shells.center - fit.point) @ axis
    lo = max(float(p_lo), float((along_shells - shells.half_length).min()))
    hi = min(float(p_hi), float((along_shells + shells.half_length).max()))
    if hi <= lo:
        return None
    middle = (lo + hi) / 2
    center = fit.point + axis * middle
    radius = fit.radius_at(-middle if flipped else middle)
    if viewpoint is not None:
        offsets = points - center
        along_c = offsets @ axis
        radial = np.linalg.norm(offsets - np.outer(along_c, axis), axis=1)
        near = (np.abs(along_c) <= (hi - lo) / 2) & (radial <= radius + band)
        center, radius = silhouette_radius(points[near], center, axis, radius,
                                           np.asarray(viewpoint, dtype=float))
    if not radius > 0:
        return None
    support = len(shells) / (len(shells) + min_shells)
    quality = max(0.0, 1.0 - fit.rms / band)
    signed = shells.axis * np.where(shells.axis @ axis < 0, -1.0, 1.0)[:, None]
    shells = dataclasses.replace(shells, axis=signed)
    object_lo, object_hi = percentiles((points - center) @ axis, _SPAN_PERCENTILES)
    half = (hi - lo) / 2
    taper = -fit.taper if flipped else fit.taper  # radius change per metre along axis
    return Handle('cylinder', frozen_array(center), frozen_array(axis), radius, hi - lo,
                  float(support * quality), shells, cluster_id,
                  int(np.count_nonzero(fit.inliers)),
                  object_span=(min(float(object_lo), -half), max(float(object_hi), half)),
                  object_parts=wide_parts(points, center, axis, radius, taper, half))


def silhouette_radius(points: np.ndarray, center: np.ndarray, axis: np.ndarray,
                      radius: float, viewpoint: np.ndarray) -> tuple[np.ndarray, float]:
    """The centre (3,) and radius [m] of a fitted cylinder corrected by its silhouette.

    A real Kinect v1 flattens a convex surface's depth (its disparity is matched over a
    window): on the real mOSD mugs the surface facing the camera fits a cylinder 5-8 mm too
    wide, while the visible width across the line of sight stays within 1-2 mm of the
    diameter. So the radius becomes half the width across the view (between the
    SILHOUETTE_PERCENTILES) of points (N, 3) [m] (the object's, inside the fitted surface
    plus its band over the handle's extent, grazing ones included: they are the edges), the
    centre moves sideways to the middle of that width and along the view so that the
    surface point nearest the camera stays; only if the width is narrower than the fit by
    more than SILHOUETTE_MARGIN (a wider one means a part sticks out, such as a mug's
    handle; within the margin the fit is the better estimate: edge pixels are sparse) and
    both edges were seen (the points spread to either side of the fitted centre).
    """
    view = center - viewpoint
    view -= (view @ axis) * axis
    norm = float(np.linalg.norm(view))
    if norm < _MIN_VIEW_ACROSS * float(np.linalg.norm(center - viewpoint)):
        return center, radius  # looking along the axis: no silhouette across it
    view /= norm
    side = cross(axis, view)
    lateral = (points - center) @ side
    if len(lateral) < _FIT_MIN_POINTS:
        return center, radius
    lo, hi = percentiles(lateral, SILHOUETTE_PERCENTILES)
    width_radius = float(hi - lo) / 2
    both_edges = min(-lo, hi) >= _SILHOUETTE_EDGE_FRACTION * width_radius
    if not both_edges or not 0 < width_radius < radius - SILHOUETTE_MARGIN:
        return center, radius
    shifted = center + side * float(hi + lo) / 2 + view * (width_radius - radius)
    return shifted, width_radius


def wide_parts(points: np.ndarray, center: np.ndarray, axis: np.ndarray, radius: float,
               taper: float, half: float) -> tuple[ObjectPart, ...]:
    """Boxes around the object's points (N, 3) [m] beyond each end of a handle (centre,
    unit axis, radius and taper at the centre, half its extent) that stand out of the
    handle's surface continued (the ladle's bowl, the hook at its handle's end).

    The handle's cylinder continued over the object's span models a bottle's other thirds,
    not the ladle's bowl, 8.5 cm wide, which the planner would otherwise let the arm pass
    through. A box is fitted, not a wider cylinder about the handle's axis: the bowl lies
    below the axis, and such a cylinder would fill the space above the handle where the palm
    goes. Box axes: the handle's axis, the horizontal across it and the third, so
    a lying handle's parts are boxes flat on the table.

    What stands out beside the handle, within its ends, is boxed too, one box a side (axes:
    the handle's axis, the direction from it to those points, the third): a mug's loop
    beside its body. Without it the planner took the loop for free space, and the open
    hand's little finger, coming down on the rim, landed on the loop's upper bar with 52-68 N
    (tuning raw draws 207, 209: the arm blocked, 'path tolerance violated'). A side's box
    that would reach the handle's surface (points all round it, a flange) is not made.
    """
    offsets = points - center
    along = offsets @ axis
    across = np.linalg.norm(offsets - along[:, None] * axis, axis=1)
    up = np.array([0.0, 0.0, 1.0]) - axis[2] * axis
    if np.linalg.norm(up) < 0.3:  # a nearly upright axis: any direction across it
        up = cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    up /= np.linalg.norm(up)
    rotation = np.column_stack([axis, cross(up, axis), up])
    wider = across > radius + taper * along + _PART_WIDER_BY
    parts = []
    for side in (-1.0, 1.0):
        wide = (side * along > half) & wider
        if np.count_nonzero(wide) < _PART_MIN_POINTS:
            continue
        low, high = np.percentile(offsets[wide] @ rotation, _SPAN_PERCENTILES, axis=0)
        parts.append(_spanned_part(center, rotation, low, high))
    beside = (np.abs(along) <= half) & wider
    if np.count_nonzero(beside) < _PART_MIN_POINTS:
        return tuple(parts)
    offsets_beside = offsets[beside]
    radial = offsets_beside - along[beside, None] * axis
    direction = np.sum(radial / across[beside, None], axis=0)
    if np.linalg.norm(direction) < _ZERO_LENGTH:
        return tuple(parts)
    direction /= np.linalg.norm(direction)
    for side in (-1.0, 1.0):
        out = side * direction
        mine = radial @ out > 0.0
        if np.count_nonzero(mine) < _PART_MIN_POINTS:
            continue
        frame = np.column_stack([axis, out, cross(axis, out)])
        low, high = np.percentile(offsets_beside[mine] @ frame, _SPAN_PERCENTILES, axis=0)
        if low[1] < radius + _PART_WIDER_BY / 2:  # it would reach into the handle
            continue
        parts.append(_spanned_part(center, frame, low, high))
    return tuple(parts)


def _spanned_part(center: np.ndarray, frame: np.ndarray, low: np.ndarray,
                  high: np.ndarray) -> ObjectPart:
    """The box spanning ``low``..``high`` (3,) [m] along the columns of ``frame`` (3, 3),
    measured from ``center``."""
    return ObjectPart(frozen_array(center + frame @ ((low + high) / 2)), frozen_array(frame),
                      frozen_array(np.maximum(high - low, _PART_MIN_SIZE)))


def suppress_duplicates(handles: list[Handle], *, distance: float, orientation: float,
                        radius_tolerance: float) -> list[Handle]:
    """Handles without those that repeat a better one of the same object: nearly parallel,
    centre within distance [m] of its axis line, similar radius, overlapping extents."""
    kept: list[Handle] = []
    for handle in sorted(handles, key=lambda h: -h.score):
        duplicate = False
        for better in kept:
            if better.cluster_id != handle.cluster_id or better.kind != handle.kind:
                continue
            d = handle.center - better.center
            along = float(d @ better.axis)
            off_axis = float(np.linalg.norm(d - along * better.axis))
            sine = float(np.sqrt(max(0.0, 1.0 - float(handle.axis @ better.axis) ** 2)))
            overlap = abs(along) <= (handle.extent + better.extent) / 2
            duplicate = (sine <= orientation and off_axis <= distance and overlap
                         and abs(handle.radius - better.radius) <= radius_tolerance)
            if duplicate:
                break
        if not duplicate:
            kept.append(handle)
    return kept
