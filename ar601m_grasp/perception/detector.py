"""detect_handles: a cloud in base_link in, handles out, best first.

The stages (each timed into ``timings`` when given):
crop (validation; workspace box and range, which also drop NaN) -> table (seeded RANSAC
plane; the objects above it, the table near them) -> voxel (object points on the base
grid) -> cluster (DBSCAN on a coarse grid) -> quadric1 (Taubin fits at the first radius on
seeded samples: curvature) -> quadric2 (second fits with the radius scaled to each sample's
curvature radius, on the scale level made for it; circle fits: shells) -> clearance ->
align (cylinder fits: handles) -> refine (duplicates dropped) -> box (objects without a
cylinder handle) -> retry (objects without a cylinder handle: their upright shells ignoring
the table; a cylinder found so replaces the object's box if it fits the box's footprint).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from ar601m_grasp.errors import check_finite
from ar601m_grasp.perception.boxes import fit_upright_box
from ar601m_grasp.perception.cloud import (
    VoxelGrid,
    as_cloud_array,
    cap_points,
    check_some_finite,
    voxel_downsample,
    voxel_downsample_rows,
    workspace_mask,
)
from ar601m_grasp.perception.config import HandleDetectorConfig
from ar601m_grasp.perception.handles import (
    Handle,
    align_shells,
    canonical_axis,
    cylinder_handle,
    frozen_array,
    suppress_duplicates,
)
from ar601m_grasp.perception.neighbourhoods import (
    TABLE_LABEL,
    Neighbourhoods,
    build_level,
    gather,
    level_radii,
)
from ar601m_grasp.perception.quadric import fit_quadrics_taubin, surface_patches
from ar601m_grasp.perception.sensor import depth_sigma
from ar601m_grasp.perception.shells import (
    ShellArray,
    clearance_of_levels,
    fit_shells,
)
from ar601m_grasp.perception.table import TablePlane, cluster_on_grid, fit_table_plane

# A cylinder and a box on one object agree when both box sides are within this fraction of
# the cylinder's diameter. Measured: the real mOSD mugs' boxes are 0-20 % narrower than the
# mugs (a Kinect flattens curved surfaces; the handle loop widens the long side by 9-14 %);
# a simulated vitamin box (62 x 35 mm) got a cylinder 63 mm across at its foot: 45 % off.
FOOTPRINT_TOLERANCE = 0.3
# A box is fitted to at most this many of an object's voxel points, an even stride over
# them: the fit's cost grows with the points (2.5 ms for a 5,200-point tin on a real scan,
# 1.4 ms for every second point) and a strided half gave the same box to 0.5 mm and its fit
# fraction to 0.01 (measured on learn33's four objects). Simulated grasp objects have fewer
# points (their boxes are unchanged).
BOX_FIT_MAX_POINTS = 2_000


class _Clock:
    """Stage times [s] into a dict, if one is given: wall ('<stage>_s') and the calling
    thread's CPU ('<stage>_cpu_s': on a shared machine the wall clock mostly measures the
    wait for a core), and counts ('n_<what>')."""

    def __init__(self, timings: dict | None) -> None:
        self.timings = timings
        self.start = time.perf_counter()
        self.start_cpu = time.thread_time()

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        begin, begin_cpu = time.perf_counter(), time.thread_time()
        try:
            yield
        finally:
            if self.timings is not None:
                for key, spent in ((f'{stage}_s', time.perf_counter() - begin),
                                   (f'{stage}_cpu_s', time.thread_time() - begin_cpu)):
                    self.timings[key] = self.timings.get(key, 0.0) + spent

    def count(self, what: str, value: int) -> None:
        if self.timings is not None:
            self.timings[f'n_{what}'] = int(value)

    def finish(self, handles: list[Handle]) -> list[Handle]:
        if self.timings is not None:
            self.timings['n_handles'] = len(handles)
            self.timings['total_s'] = time.perf_counter() - self.start
            self.timings['total_cpu_s'] = time.thread_time() - self.start_cpu
        return handles


def detect_handles(points_base, config: HandleDetectorConfig | None = None, *,
                   rng: np.random.Generator | None = None,
                   timings: dict | None = None, viewpoint=None) -> list[Handle]:
    """Handles in a point cloud, best first (highest score).

    Args:
        points_base: (N, 3) or organised (H, W, 3) x, y, z [m] in base_link (z up); NaN
            rows (no return) are ignored.
        config: the detector's parameters; the defaults if None.
        rng: the random source of the sampling; a Generator seeded with config.seed if None,
            so that the same cloud gives the same handles.
        timings: if given, filled with each stage's wall and CPU time ('<stage>_s' and
            '<stage>_cpu_s' [s], and 'total_s', 'total_cpu_s') and counts ('n_input',
            'n_cropped', 'n_table_near', 'n_objects', 'n_voxels', 'n_clusters', 'n_samples',
            'n_curved', 'n_shells', 'n_clear', 'n_handles').
        viewpoint: the camera's position (3,) [m] in base_link; config.viewpoint if None.
            It sets the depth noise the thresholds allow for and the view angles.

    Raises:
        PerceptionError: the cloud is not (N, 3) / (H, W, 3) numbers, or has no finite point.
        A valid cloud with nothing graspable in the workspace gives an empty list.
    """
    config = config or HandleDetectorConfig()
    camera = check_finite('viewpoint', config.viewpoint if viewpoint is None else viewpoint,
                          shape=(3,))
    rng = rng if rng is not None else np.random.default_rng(config.seed)
    clock = _Clock(timings)
    with clock('crop'):
        flat = as_cloud_array(points_base)
        # float32 rows: what a depth camera's PointCloud2 holds (0.1 um at 1 m), and half the
        # memory traffic of float64 for the passes over the whole frame.
        columns = np.ascontiguousarray(flat.T, dtype=np.float32)
        inside = workspace_mask(columns, lower=config.workspace_min,
                                upper=config.workspace_max, max_range=config.max_range)
        if not inside.any():
            check_some_finite(flat)
        inside = cap_points(inside, config.max_points, rng)
        cropped = np.flatnonzero(inside)
    clock.count('input', len(flat))
    clock.count('cropped', len(cropped))
    if len(cropped) == 0:
        return clock.finish([])
    with clock('table'):
        subset = cropped if len(cropped) <= config.table_ransac_points else rng.choice(
            cropped, config.table_ransac_points, replace=False)
        table = fit_table_plane(
            flat[subset].astype(np.float64), distance=config.table_distance,
            iterations=config.table_ransac_iterations, sample_points=config.table_ransac_points,
            max_tilt_deg=config.table_max_tilt_deg, min_fraction=config.table_min_fraction,
            rng=rng)
        # Only the workspace's points from here on: on a real frame half of them. Objects
        # and table stay (3, N) rows: the voxel grid reads them so, without a transposed copy.
        kept = _rows(columns, inside)
        if table is None:
            objects, table_rows = kept.astype(np.float64), np.empty((3, 0), dtype=np.float32)
        else:
            height = table.height_of_columns(kept)
            objects = _rows(kept, (height >= config.object_min_height)
                            & (height <= config.object_max_height)).astype(np.float64)
            table_rows = _table_near(kept, np.abs(height) <= config.table_distance, objects,
                                     config.table_margin)
    clock.count('table_near', table_rows.shape[1])
    clock.count('objects', objects.shape[1])
    with clock('voxel'):
        grid = voxel_downsample_rows(objects, config.voxel_size)
        if len(grid.points) > config.max_object_voxels:
            keep = np.sort(rng.choice(len(grid.points), config.max_object_voxels,
                                      replace=False))
            grid = VoxelGrid(grid.points[keep], grid.labels[keep], grid.counts[keep],
                             np.empty(0, dtype=np.int64))
    clock.count('voxels', len(grid.points))
    with clock('cluster'):
        labels = cluster_on_grid(grid.points, distance=config.cluster_distance,
                                 min_neighbours=config.cluster_min_neighbours,
                                 min_points=config.cluster_min_points)
        on_object = labels >= 0
        object_points, object_labels = grid.points[on_object], labels[on_object]
        table_grid = _table_nearby(object_points, object_labels, table_rows, config)
        # The scale levels hold the table near the objects too: fits only gather their own
        # cluster's points, the clearance test counts the table's.
        base_points = np.concatenate([object_points, table_grid.points])
        base_labels = np.concatenate([object_labels,
                                      np.full(len(table_grid.points), TABLE_LABEL)])
        base_weights = np.concatenate([grid.counts[on_object], table_grid.counts])
    num_clusters = int(object_labels.max()) + 1 if len(object_labels) else 0
    clock.count('clusters', num_clusters)
    if num_clusters == 0:
        return clock.finish([])
    with clock('quadric1'):
        chosen = _sample_per_cluster(object_labels, num_clusters, config, rng)
        count = len(chosen)
        samples, sample_labels = object_points[chosen], object_labels[chosen]
        patches, curvature_radius, curved = _first_pass(
            samples, sample_labels, object_points, object_labels, grid.counts[on_object],
            config)
    clock.count('samples', count)
    clock.count('curved', int(np.count_nonzero(curved)))
    with clock('quadric2'):
        levels, shells_by_level = _second_pass(
            samples[curved], sample_labels[curved], curvature_radius[curved], base_points,
            base_labels, base_weights, config, camera)
    clock.count('shells', sum(len(s) for s in shells_by_level))
    with clock('clearance'):
        upright_cos = math.cos(math.radians(config.clearance_upright_deg))
        upright = None if table is None else [
            np.abs(shells_l.axis @ table.normal) >= upright_cos for shells_l in shells_by_level]
        clear, exempt = clearance_of_levels(shells_by_level, levels,
                                            table_exempt_by_level=upright,
                                            **_clearance_rule(config))
        shells = ShellArray.concatenate([s.take(c) for s, c in zip(shells_by_level, clear,
                                                                    strict=True)])
        exempt_shells = ShellArray.concatenate([] if exempt is None else [
            s.take(e & ~c) for s, e, c in zip(shells_by_level, exempt, clear, strict=True)])
    clock.count('clear', len(shells))
    with clock('align'):
        handles = _cylinder_handles(shells, object_points, object_labels, config, camera, rng)
    with clock('refine'):
        handles = suppress_duplicates(handles, distance=config.alignment_distance,
                                      orientation=config.alignment_orientation,
                                      radius_tolerance=config.alignment_radius)
    with clock('box'):
        if config.box_enabled and table is not None:
            with_handle = {h.cluster_id for h in handles}
            for cluster_id in range(num_clusters):
                if cluster_id in with_handle:
                    continue
                mine = sample_labels == cluster_id
                box = _box_handle(object_points[object_labels == cluster_id],
                                  patches.normal[mine & patches.valid], table, cluster_id,
                                  config)
                if box is not None:
                    handles.append(box)
    with clock('retry'):
        # Objects without a cylinder handle try again with their upright shells ignoring
        # the table: it lies across such a shell's end, not around it (on a real scan the
        # table at a mug's foot blocked every upright shell reaching down to it). A
        # cylinder found with the table counted (the fingers need room above it) is kept
        # as it was. On an object that got a box, a retry's cylinder replaces the box only
        # if its diameter fits the box's footprint (_fits_footprint): on a simulated
        # vitamin box the retry found a cylinder at its foot, twice as wide as the box.
        with_cylinder = np.array(sorted({h.cluster_id for h in handles
                                         if h.kind == 'cylinder'}), dtype=np.int64)
        retry = exempt_shells.take(~np.isin(exempt_shells.cluster, with_cylinder))
        if len(retry):
            own = shells.take(~np.isin(shells.cluster, with_cylinder))
            found = suppress_duplicates(
                _cylinder_handles(ShellArray.concatenate([own, retry]), object_points,
                                  object_labels, config, camera, rng),
                distance=config.alignment_distance, orientation=config.alignment_orientation,
                radius_tolerance=config.alignment_radius)
            boxes = {h.cluster_id: h for h in handles if h.kind == 'box'}
            for handle in found:
                box = boxes.get(handle.cluster_id)
                if box is not None:
                    if not _fits_footprint(handle, box):
                        continue
                    if box in handles:  # the cylinder describes the object: not the box
                        handles.remove(box)
                handles.append(handle)
    handles.sort(key=lambda h: (-h.score, h.cluster_id))
    return clock.finish(handles)


def _fits_footprint(cylinder: Handle, box: Handle) -> bool:
    """An upright cylinder's footprint is a circle: both horizontal sides of the box fitted
    to the same object are about its diameter (within FOOTPRINT_TOLERANCE of it)."""
    assert box.box_size is not None
    diameter = cylinder.diameter
    return all(abs(float(side) - diameter) <= FOOTPRINT_TOLERANCE * diameter
               for side in box.box_size[:2])


def _clearance_rule(config: HandleDetectorConfig) -> dict:
    """The clearance test's thresholds from the config, as keyword arguments."""
    return {'gap': config.affordance_gap, 'step': config.clearance_step,
            'max_growth': config.clearance_max_growth, 'max_gap_points': config.gap_max_points,
            'min_inner_points': config.shell_min_points}


def _cylinder_handles(shells: ShellArray, object_points: np.ndarray,
                      object_labels: np.ndarray, config: HandleDetectorConfig,
                      camera: np.ndarray, rng: np.random.Generator) -> list[Handle]:
    """Clear shells aligned into sets and refined into cylinder handles."""
    if len(shells) > config.alignment_max_shells:
        shells = shells.take(np.sort(rng.choice(len(shells), config.alignment_max_shells,
                                                replace=False)))
    sets = align_shells(shells, distance=config.alignment_distance,
                        orientation=config.alignment_orientation,
                        radius_tolerance=config.alignment_radius,
                        min_shells=config.alignment_min_shells, max_sets=config.max_handles)
    handles = []
    for members in sets:
        cluster_id = int(shells.cluster[members[0]])
        handle = cylinder_handle(
            shells.take(members), object_points[object_labels == cluster_id],
            cluster_id=cluster_id, band=config.refine_band,
            iterations=config.refine_iterations, min_shells=config.alignment_min_shells,
            viewpoint=camera if config.refine_silhouette else None)
        if handle is not None:
            handles.append(handle)
    return handles


def _rows(columns: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The masked columns (3, M) of (3, N) rows, row by row: a 1-D boolean selection per
    row is about 4x faster than numpy's 2-D one (columns[:, mask]) on a frame's 300,000
    points (0.7 against 3.5 ms CPU, measured), with the same values."""
    return np.stack([row[mask] for row in columns])


def _table_near(columns: np.ndarray, on_table: np.ndarray, objects: np.ndarray,
                margin: float) -> np.ndarray:
    """The table points (mask on_table over (3, N) rows) within margin [m] (xy) of all
    objects ((3, M) rows), as (3, K) rows of the input's type."""
    if objects.shape[1] == 0:
        return np.empty((3, 0), dtype=columns.dtype)
    lo, hi = objects[:2].min(axis=1) - margin, objects[:2].max(axis=1) + margin
    near = on_table & (columns[0] >= lo[0]) & (columns[0] <= hi[0])
    near &= (columns[1] >= lo[1]) & (columns[1] <= hi[1])
    return _rows(columns, near)


def _table_nearby(points, labels, table_rows, config) -> VoxelGrid:
    """The table points ((3, N) rows) within table_margin (xy) of each object's box, on the
    voxel grid.

    The raw table points are selected first and only those are put on the grid: the table
    round a whole scene's objects is most of a real frame (90,000 points on mOSD). The
    float32 rows are compared with the float64 bounds in float64 (the same masks as
    numpy's mixed comparison), converted once: numpy cast the row anew in each of an
    object's four comparisons, twice the time of the comparisons themselves (0.59 against
    0.30 ms for seven objects on 90,000 points, measured; the conversion 0.03 ms).
    """
    if table_rows.shape[1] == 0 or len(points) == 0:
        return voxel_downsample(np.empty((0, 3)), config.voxel_size)
    order = np.argsort(labels, kind='stable')
    starts = np.flatnonzero(np.r_[True, np.diff(labels[order]) != 0])
    xy = points[order, :2]
    lo = np.minimum.reduceat(xy, starts, axis=0) - config.table_margin
    hi = np.maximum.reduceat(xy, starts, axis=0) + config.table_margin
    tx, ty = table_rows[0].astype(np.float64), table_rows[1].astype(np.float64)
    near = np.zeros(table_rows.shape[1], dtype=bool)
    for (x0, y0), (x1, y1) in zip(lo, hi, strict=True):
        near |= (tx >= x0) & (tx <= x1) & (ty >= y0) & (ty <= y1)
    return voxel_downsample_rows(_rows(table_rows, near).astype(np.float64), config.voxel_size)


def _sample_per_cluster(labels: np.ndarray, num_clusters: int, config: HandleDetectorConfig,
                        rng: np.random.Generator) -> np.ndarray:
    """Sorted indices of the sample points: num_samples drawn over all the objects' points
    (so shared by their sizes), then each cluster topped up to cluster_min_samples (all its
    points if fewer), so that a small object beside a big bowl still gets enough shells."""
    count = min(config.num_samples, len(labels))
    chosen = rng.choice(len(labels), count, replace=False)
    have = np.bincount(labels[chosen], minlength=num_clusters)
    sizes = np.bincount(labels, minlength=num_clusters)
    short = np.flatnonzero(have < np.minimum(sizes, config.cluster_min_samples))
    if len(short) == 0:
        return np.sort(chosen)
    taken = np.zeros(len(labels), dtype=bool)
    taken[chosen] = True
    extra = []
    for cluster_id in short:
        free = np.flatnonzero((labels == cluster_id) & ~taken)
        wanted = min(int(sizes[cluster_id]), config.cluster_min_samples) - int(have[cluster_id])
        extra.append(rng.choice(free, wanted, replace=False))
    return np.sort(np.concatenate([chosen, *extra]))


def _first_pass(samples, labels, object_points, object_labels, object_weights,
                config: HandleDetectorConfig):
    """Quadrics at the first radius: (patches, curvature radius [m], which go on).

    Its grid holds the objects' points only, not the table near them: a fit reads its own
    cluster's points, so the table's only took places among a neighbourhood's
    max_neighbours nearest (at an object's foot), and they are most of a real scan's base
    grid (that grid, with the table, took about a tenth of a real frame's CPU time).
    A sample goes on to the second pass if its curvature radius is near the target's, or
    if its patch is too flat to tell at this radius (then it is looked at with the largest).
    """
    level = build_level(object_points, object_labels, object_weights,
                        radius=config.neighbourhood_radius,
                        points_per_radius=config.points_per_radius,
                        min_voxel=config.voxel_size)
    near = gather(level, samples, labels, max_neighbours=config.max_neighbours)
    patches = surface_patches(fit_quadrics_taubin(near.local, near.weights))
    curvature_radius = config.neighbourhood_radius / np.maximum(
        np.abs(patches.curvature_max), 1e-12)
    enough = patches.valid & (near.count >= config.min_neighbours)
    near_target = ((curvature_radius >= config.target_radius_min
                    / config.curvature_radius_factor)
                   & (curvature_radius <= config.target_radius_max
                      * config.curvature_radius_factor))
    unsure = enough & ~patches.curvature_valid
    curved = (enough & patches.curvature_valid & near_target) | unsure
    return patches, np.where(unsure, np.inf, curvature_radius), curved


def _second_pass(samples, labels, curvature_radius, base_points, base_labels, base_weights,
                 config: HandleDetectorConfig, camera: np.ndarray):
    """Shells fitted at each sample's own scale level: (levels, shells per level).

    A shell's circle fit may leave an rms residual of shell_max_rms, or shell_rms_noise x
    the depth noise at the sample's range from the camera if that is more (a real Kinect
    1.5 m away has sigma_z = 3.6 mm).
    """
    max_rms = np.maximum(config.shell_max_rms, config.shell_rms_noise * depth_sigma(
        np.linalg.norm(samples - camera, axis=1)))
    radii = level_radii(config.neighbourhood_radius_min, config.neighbourhood_radius_max,
                        config.scale_level_ratio)
    wanted = np.clip(config.adaptive_scale * curvature_radius, radii[0], radii[-1])
    choice = np.argmin(np.abs(np.log(wanted[:, None] / radii[None, :])), axis=1)
    levels, parts, members = [], [], []
    finer = (base_points, base_labels, base_weights, config.voxel_size)
    for index in range(int(choice.max()) + 1 if len(choice) else 0):
        level = build_level(*finer[:3], radius=float(radii[index]),
                            points_per_radius=config.points_per_radius, min_voxel=finer[3])
        finer = (level.points, level.labels, level.weights, level.voxel)
        mine = np.flatnonzero(choice == index)
        if len(mine) == 0:
            continue
        parts.append(gather(level, samples[mine], labels[mine],
                            max_neighbours=config.max_neighbours))
        levels.append(level)
        members.append(mine)
    if not parts:
        return [], []
    # Every level's fits in one call (each fit is its neighbourhood's alone).
    near = Neighbourhoods.concatenate(parts)
    order = np.concatenate(members)
    patches = surface_patches(fit_quadrics_taubin(near.local, near.weights))
    fitted = fit_shells(near, patches, samples[order], labels[order])
    good = (patches.curvature_valid & (near.count >= config.min_neighbours)
            & (fitted.radius >= config.target_radius_min)
            & (fitted.radius <= config.target_radius_max)
            & (fitted.rms <= max_rms[order]))
    ends = np.cumsum([len(mine) for mine in members])
    shells = [fitted.take(np.flatnonzero(good[end - len(mine):end]) + end - len(mine))
              for mine, end in zip(members, ends, strict=True)]
    return levels, shells


def _box_handle(points: np.ndarray, normals: np.ndarray, table: TablePlane, cluster_id: int,
                config: HandleDetectorConfig) -> Handle | None:
    """The box handle of an object's points (N, 3) [m] (a stride of at most
    BOX_FIT_MAX_POINTS of them fitted) with normals (M, 3) of its samples, or None."""
    stride = max(1, -(-len(points) // BOX_FIT_MAX_POINTS))
    box = fit_upright_box(points[::stride], normals, table,
                          side_normal_cos=config.box_side_normal_cos,
                          fit_distance=config.box_fit_distance)
    if box is None or box.fit_fraction < config.box_min_fit_fraction:
        return None
    long_side, short_side, height = (float(v) for v in box.size)
    if short_side > config.box_max_width or height < config.box_min_height:
        return None
    return Handle('box', frozen_array(box.center),
                  frozen_array(canonical_axis(box.rotation[:, 2])), short_side / 2, height,
                  box.fit_fraction * config.box_score_scale, ShellArray.concatenate([]),
                  cluster_id, len(points),
                  box_size=frozen_array(box.size), box_rotation=frozen_array(box.rotation))
