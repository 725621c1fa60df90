"""Benchmark of detect_handles on real Kinect v1 scans: the mOSD "cylindric objects" learn
scans (learn33-44, labelled per object) and PCL's mug scan (with its tutorial's cylinder).

Our own ground truth, from the labels and not from the detector:
- Levelling: the table plane is fitted (least squares, refitted on the points within
  PLANE_INLIER_SIGMAS of it) to the table's labels (1-9); base_link gets z along its normal
  (up, towards the camera), x along the camera's view direction across the table, and its
  origin such that the table top is at scene.TABLE_TOP_Z_M and the objects' middle at
  OBJECTS_XY_BASE, inside the detector's default workspace box (no workspace is passed).
- Objects (label // 10 for labels >= 20): a robust (soft-L1, scale FIT_LOSS_SCALE 3 mm)
  least-squares closed cylinder (side and both caps: a can's lid, a mug's inside bottom)
  fitted to each object's points in base_link, started upright and lying along and across
  its footprint, the lowest cost kept. An object is cylinder-like when at least
  CYLINDER_INLIER_FRACTION (70 %) of its points lie within CYLINDER_INLIER_DISTANCE (4 mm;
  the Kinect's sigma_z is 1.3-2 mm at these 0.6-1 m) of that surface and its radius is a
  handle's (the detector's target range, 5-50 mm); a good fit whose radius is out of range
  (the tins and pots, r 57-100 mm) is 'wide', counted neither way (its cylinder handles
  are counted apart); every other object (bowls, pots with ears) is not cylinder-like.
- The detector is given the camera's position in base_link (its viewpoint argument).
- Scoring: a handle belongs to the object with the most points inside its cylinder (radius
  + HANDLE_MARGIN, over its extent). A cylinder-like object is found as a cylinder when a
  cylinder handle of it has its centre within max(CENTRE_TOL_MIN, CENTRE_TOL_FRACTION x r) of
  the object's axis (errors: radius, axis angle, centre off the axis); else found as other
  handles (boxes, or cylinders off its axis) or missed. A cylinder handle on an object that is
  not cylinder-like is a false cylinder.
The mug: the published plane levels the scan (its inliers refitted like the table labels),
the mug's points are those above the table within MUG_SELECT_RADIUS of the published axis,
and the handles are scored against the published cylinder (and our own fit beside it).

Tuning set learn33-40; held out (looked at for checking only) learn41-44 and the mug.
One thread: BLAS/OpenMP limited before numpy loads. Times: median wall clock and thread CPU
time of --runs; the process keeps freed memory for the next frame as the handle_detector
node does (perception.allocator; --default-allocator: glibc's defaults).

    .venv/bin/python bench/real_scans.py [--data ../shared/data] [--set tuning|held-out|all]
        [--runs 3] [--json FILE] [--default-allocator]
"""

from __future__ import annotations

import os

for _variable in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_variable] = '1'

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
from dataclasses import asdict, dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

if __package__ in (None, ''):  # run as a script: the repository on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ar601m_grasp.perception import HandleDetectorConfig, detect_handles  # noqa: E402
from ar601m_grasp.perception.allocator import retain_freed_memory  # noqa: E402
from ar601m_grasp.perception.files import load_pcd_fields  # noqa: E402
from ar601m_grasp.scene import TABLE_TOP_Z_M  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DATA_DIR = REPO.parent / 'shared' / 'data'
MOSD_DIR = 'mosd_learn_cylinders'
MUG_FILE = Path('pcl_mug') / 'table_scene_mug_stereo_textured.pcd'
TUNING = tuple(f'learn{i}' for i in range(33, 41))
HELD_OUT = (*(f'learn{i}' for i in range(41, 45)), 'mug')

TABLE_LABELS = (1, 9)  # mOSD: labels 1-9 are the table
FIRST_OBJECT_LABEL = 20  # and label // 10 is the object for labels from 20 on
OBJECTS_XY_BASE = (0.45, -0.14)  # [m] where the objects' middle goes: the synthetic default
PLANE_INLIER_SIGMAS = 3.0
PLANE_REFITS = 3
CYLINDER_INLIER_DISTANCE = 0.004  # [m]: "within a few mm" (Kinect sigma_z 1.5-2.6 mm here)
CYLINDER_INLIER_FRACTION = 0.7  # a mug's handle loop and inner wall: up to 25 % of it
FIT_LOSS_SCALE = 0.003  # [m] soft-L1 scale of the ground-truth fit
END_PERCENTILES = (0.5, 99.5)  # an object's caps: robust to stray points
MIN_OBJECT_POINTS = 50
HANDLE_MARGIN = 0.005  # [m]
CENTRE_TOL_MIN = 0.01  # [m]
CENTRE_TOL_FRACTION = 0.5

# PCL's cylinder segmentation tutorial, camera frame (../shared/data/README.md).
MUG_PLANE = (np.array([-0.0161854, 0.837724, 0.545855]), -0.528787)
MUG_POINT = np.array([0.0452105, 0.0924601, 0.790215])
MUG_AXIS = np.array([0.20495, -0.721649, -0.661225])
MUG_RADIUS = 0.0396354
MUG_PLANE_BAND = 0.01  # [m] points this near the published plane are the table
MUG_SELECT_RADIUS = 0.1  # [m] from the published axis: the mug's points
MUG_MIN_HEIGHT = 0.01  # [m] above the table
# Test fixtures (test/fixtures/<name>.npz): windows (image rows, columns) of tuning scans with
# the table round their objects. learn33_mugs: the two mugs of learn33 and an edge of a pot.
FIXTURES = {'learn33_mugs': ('learn33', ((220, 390), (345, 500)))}


# --- ground truth -------------------------------------------------------------------------

def fit_plane(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Plane n . p + d = 0 (n unit) fitted to points (N, 3) [m], refitted on its inliers."""
    keep = np.ones(len(points), dtype=bool)
    for _ in range(PLANE_REFITS):
        centre = points[keep].mean(axis=0)
        _, _, vt = np.linalg.svd(points[keep] - centre, full_matrices=False)
        normal = vt[-1]
        distance = (points - centre) @ normal
        keep = np.abs(distance) <= PLANE_INLIER_SIGMAS * np.std(distance[keep])
    return normal, float(-normal @ centre)


def levelled_pose(normal: np.ndarray, offset: float, objects_cam: np.ndarray) -> np.ndarray:
    """T_base_cam (4, 4): base z up along the table normal (towards the camera at the
    origin), x along the optical axis across the table, the table at TABLE_TOP_Z_M and the
    objects' middle (N, 3 camera points [m]) at OBJECTS_XY_BASE."""
    up = normal if offset > 0 else -normal  # the camera (origin) is above the table
    forward = np.array([0.0, 0.0, 1.0]) - up[2] * up
    forward /= np.linalg.norm(forward)
    R_base_cam = np.stack([forward, np.cross(up, forward), up])  # rows: base axes in cam
    middle = np.median(objects_cam, axis=0)
    on_table = middle - (middle @ up + abs(offset)) * up  # its foot on the table plane
    T = np.eye(4)
    T[:3, :3] = R_base_cam
    T[:3, 3] = np.array([*OBJECTS_XY_BASE, TABLE_TOP_Z_M]) - R_base_cam @ on_table
    return T


def transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (..., 3) mapped by a 4x4 transform."""
    return points @ T[:3, :3].T + T[:3, 3]


@dataclass(frozen=True)
class ObjectCylinder:
    """Ground truth of one labelled object in base_link: its cylinder fit (point on the
    axis, unit axis, radius [m]), the fraction of its points within CYLINDER_INLIER_DISTANCE,
    the axial span (lo, hi) [m] of its points from point, and its class."""

    object_id: int
    num_points: int
    point: np.ndarray
    axis: np.ndarray
    radius: float
    inlier_fraction: float
    span: tuple[float, float]
    kind: str  # 'cylinder', 'wide' (good fit, radius out of range) or 'other'
    depth: float  # median camera depth [m]


def _perpendicular(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def _circle_fit(u: np.ndarray, v: np.ndarray) -> tuple[float, float, float]:
    """Algebraic (Kasa) circle fit: centre u, v and radius."""
    A = np.column_stack([u, v, np.ones_like(u)])
    (a, b, c), *_ = np.linalg.lstsq(A, u * u + v * v, rcond=None)
    cu, cv = a / 2, b / 2
    return float(cu), float(cv), float(math.sqrt(max(c + cu * cu + cv * cv, 1e-12)))


def surface_distance(points: np.ndarray, point: np.ndarray, axis: np.ndarray,
                     radius: float) -> np.ndarray:
    """Unsigned distance [m] of points (N, 3) to the closed cylinder (side and both caps)
    about the line (point, unit axis) of radius [m], its caps at the points' axial range
    (END_PERCENTILES): a can's lid and a mug's inside bottom are part of its shape."""
    q = points - point
    along = q @ axis
    radial = np.linalg.norm(q - np.outer(along, axis), axis=1)
    lo, hi = np.percentile(along, END_PERCENTILES)
    inside = (radial <= radius) & (along >= lo) & (along <= hi)
    inner = np.minimum(radius - radial, np.minimum(along - lo, hi - along))
    outer = np.hypot(np.maximum(radial - radius, 0.0),
                     np.maximum(np.maximum(lo - along, along - hi), 0.0))
    return np.where(inside, inner, outer)


def fit_robust_cylinder(points: np.ndarray, axis0: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Soft-L1 least-squares closed cylinder (surface_distance) to points (N, 3) [m]
    started with axis0: (point, axis, radius, robust cost per point)."""
    axis0 = axis0 / np.linalg.norm(axis0)
    e1, e2 = _perpendicular(axis0)
    centre = points.mean(axis=0)
    d = points - centre
    cu, cv, r0 = _circle_fit(d @ e1, d @ e2)
    base = centre + cu * e1 + cv * e2

    def unpack(x):
        axis = axis0 + x[2] * e1 + x[3] * e2
        axis = axis / np.linalg.norm(axis)
        return base + x[0] * e1 + x[1] * e2, axis, x[4]

    def residual(x):
        return surface_distance(points, *unpack(x))

    result = least_squares(residual, np.array([0.0, 0.0, 0.0, 0.0, r0]), loss='soft_l1',
                           f_scale=FIT_LOSS_SCALE)
    point, axis, radius = unpack(result.x)
    return point, axis, float(abs(radius)), float(result.cost / len(points))


def object_truth(object_id: int, points: np.ndarray, depth: float,
                 config: HandleDetectorConfig) -> ObjectCylinder:
    """The ground-truth cylinder and class of one object's points (N, 3) in base_link.

    Started upright and lying along and across the footprint's principal direction (the
    scans have cans and tins standing and lying); the lowest robust cost wins.
    """
    centred = points[:, :2] - points[:, :2].mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    starts = [np.array([0.0, 0.0, 1.0]), np.array([*vt[0], 0.0]), np.array([*vt[1], 0.0])]
    fits = [fit_robust_cylinder(points, start) for start in starts]
    point, axis, radius, _ = min(fits, key=lambda f: f[3])
    if axis[2] < 0 or (abs(axis[2]) < 1e-9 and axis[0] < 0):
        axis = -axis
    along = (points - point) @ axis
    fraction = float(np.mean(surface_distance(points, point, axis, radius)
                             <= CYLINDER_INLIER_DISTANCE))
    good = fraction >= CYLINDER_INLIER_FRACTION
    in_range = config.target_radius_min <= radius <= config.target_radius_max
    kind = 'cylinder' if good and in_range else ('wide' if good else 'other')
    return ObjectCylinder(object_id, len(points), point, axis, radius, fraction,
                          (float(along.min()), float(along.max())), kind, depth)


# --- scoring ------------------------------------------------------------------------------

def owner(handle, objects: list[ObjectCylinder], object_points: list[np.ndarray]) -> int:
    """Index of the object with the most points inside the handle's cylinder (-1: none)."""
    best, best_count = -1, 0
    for index, points in enumerate(object_points):
        q = points - handle.center
        along = q @ handle.axis
        radial = np.linalg.norm(q - np.outer(along, handle.axis), axis=1)
        count = int(np.count_nonzero((radial <= handle.radius + HANDLE_MARGIN)
                                     & (np.abs(along) <= handle.extent / 2 + HANDLE_MARGIN)))
        if count > best_count:
            best, best_count = index, count
    return best


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle [deg] between two lines."""
    cosine = abs(float(a @ b)) / float(np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(min(1.0, cosine)))


def off_axis(point: np.ndarray, line_point: np.ndarray, line_axis: np.ndarray) -> float:
    """Distance [m] of a point from a line."""
    d = point - line_point
    return float(np.linalg.norm(d - (d @ line_axis) * line_axis))


@dataclass
class ObjectScore:
    """How the detector did on one object."""

    scan: str
    object_id: int
    kind: str
    truth_radius_mm: float
    inlier_fraction: float
    depth_m: float
    # 'cylinder', 'other', 'missed' (cylinder-like); 'false cylinder', 'cylinder on wide', 'ok'
    verdict: str
    radius_error_mm: float | None = None
    axis_error_deg: float | None = None
    centre_error_mm: float | None = None
    handles: list[str] = field(default_factory=list)


def score_object(scan: str, truth: ObjectCylinder, handles: list) -> ObjectScore:
    """The verdict and errors on one object, given the handles it owns."""
    score = ObjectScore(scan, truth.object_id, truth.kind, 1e3 * truth.radius,
                        truth.inlier_fraction, truth.depth, 'missed',
                        handles=[f'{h.kind} r={1e3 * h.radius:.1f}' for h in handles])
    cylinders = [h for h in handles if h.kind == 'cylinder']
    if truth.kind == 'wide':  # a cylinder too wide for the hand: a handle on a part of it
        score.verdict = 'cylinder on wide' if cylinders else 'ok'
        return score
    if truth.kind != 'cylinder':
        score.verdict = 'false cylinder' if cylinders else 'ok'
        return score
    tolerance = max(CENTRE_TOL_MIN, CENTRE_TOL_FRACTION * truth.radius)
    on_axis = [h for h in cylinders
               if off_axis(h.center, truth.point, truth.axis) <= tolerance]
    if on_axis:
        best = max(on_axis, key=lambda h: h.score)
        score.verdict = 'cylinder'
        score.radius_error_mm = 1e3 * abs(best.radius - truth.radius)
        score.axis_error_deg = angle_deg(best.axis, truth.axis)
        score.centre_error_mm = 1e3 * off_axis(best.center, truth.point, truth.axis)
    elif handles:
        score.verdict = 'other'
    return score


# --- scans --------------------------------------------------------------------------------

@dataclass(frozen=True)
class Scan:
    """A scan levelled into base_link: the organised cloud (H, W, 3) [m], the camera's
    position in base_link [m], and its objects' ground truth and points."""

    name: str
    cloud_base: np.ndarray
    camera_base: np.ndarray
    objects: list[ObjectCylinder]
    object_points: list[np.ndarray]


def _organised(fields: dict[str, np.ndarray]) -> np.ndarray:
    return np.stack([fields['x'], fields['y'], fields['z']], axis=-1).astype(np.float64)


def load_mosd(path: Path, config: HandleDetectorConfig) -> Scan:
    """A labelled mOSD scan, levelled on its table labels."""
    return labelled_scan(path.stem, load_pcd_fields(path, ('label',)), config)


def labelled_scan(name: str, fields: dict[str, np.ndarray], config: HandleDetectorConfig
                  ) -> Scan:
    """A scan from organised mOSD fields ('x', 'y', 'z', 'label'; camera frame), levelled
    on its table labels, with its objects' ground truth."""
    cloud = _organised(fields)
    label = fields['label'].astype(np.int64)
    finite = np.isfinite(cloud).all(axis=-1)
    table = finite & (label >= TABLE_LABELS[0]) & (label <= TABLE_LABELS[1])
    on_object = finite & (label >= FIRST_OBJECT_LABEL)
    normal, offset = fit_plane(cloud[table])
    T = levelled_pose(normal, offset, cloud[on_object])
    cloud_base = transform(T, cloud)
    objects, points = [], []
    ids = label // 10
    for object_id in np.unique(ids[on_object]):
        mine = on_object & (ids == object_id)
        if np.count_nonzero(mine) < MIN_OBJECT_POINTS:
            continue
        depth = float(np.median(cloud[mine][:, 2]))
        objects.append(object_truth(int(object_id), cloud_base[mine], depth, config))
        points.append(cloud_base[mine])
    return Scan(name, cloud_base, T[:3, 3].copy(), objects, points)


def load_mug(path: Path, config: HandleDetectorConfig) -> Scan:
    """PCL's mug scan, levelled on its published plane; the published cylinder as truth."""
    cloud = _organised(load_pcd_fields(path, ()))
    finite = np.isfinite(cloud).all(axis=-1)
    plane_normal, plane_offset = MUG_PLANE
    height = np.where(finite, cloud @ plane_normal + plane_offset, np.nan)
    table = finite & (np.abs(height) <= MUG_PLANE_BAND)
    normal, offset = fit_plane(cloud[table])
    axis = MUG_AXIS / np.linalg.norm(MUG_AXIS)
    q = np.where(finite[..., None], cloud - MUG_POINT, np.nan)
    radial = np.linalg.norm(q - (q @ axis)[..., None] * axis, axis=-1)
    up = normal if offset > 0 else -normal
    lift = np.where(finite, cloud @ up + abs(offset), np.nan)
    mug = finite & (radial <= MUG_SELECT_RADIUS) & (lift >= MUG_MIN_HEIGHT)
    T = levelled_pose(normal, offset, cloud[mug])
    cloud_base = transform(T, cloud)
    mug_points = cloud_base[mug]
    point_base = transform(T, MUG_POINT)
    axis_base = T[:3, :3] @ axis
    axis_base = -axis_base if axis_base[2] < 0 else axis_base
    along = (mug_points - point_base) @ axis_base
    ours = object_truth(1, mug_points, float(np.median(cloud[mug][:, 2])), config)
    published = ObjectCylinder(1, len(mug_points), point_base, axis_base, MUG_RADIUS,
                               ours.inlier_fraction, (float(along.min()), float(along.max())),
                               'cylinder', ours.depth)
    return Scan('mug', cloud_base, T[:3, 3].copy(), [published, ours], [mug_points])


def evaluate(scan: Scan, config: HandleDetectorConfig, runs: int
             ) -> tuple[list[ObjectScore], dict, list]:
    """The detector on one scan: object scores, median timings and the handles."""
    records, handles = [], []
    for _ in range(runs):
        timings: dict = {}
        handles = detect_handles(scan.cloud_base, config, timings=timings,
                                 viewpoint=scan.camera_base)
        # CPU time beside the wall clock: other jobs on a shared machine stretch the latter
        timings['cpu_s'] = timings['total_cpu_s']
        records.append(timings)
    timing = {key: float(np.median([r[key] for r in records])) for key in records[0]}
    if scan.name == 'mug':  # one object, scored against the published cylinder
        mine = [h for h in handles if owner(h, scan.objects[:1], scan.object_points) == 0]
        return [score_object('mug', scan.objects[0], mine)], timing, handles
    owners = [owner(h, scan.objects, scan.object_points) for h in handles]
    scores = [score_object(scan.name, truth, [h for h, o in zip(handles, owners, strict=True)
                                              if o == index])
              for index, truth in enumerate(scan.objects)]
    return scores, timing, handles


# --- report -------------------------------------------------------------------------------

def summary(scores: list[ObjectScore], times: list[float],
            cpu_times: list[float] | None = None) -> dict:
    """Totals over scores: counts, error medians and maxima, median wall and CPU time [ms]."""
    cylinders = [s for s in scores if s.kind == 'cylinder']
    found = [s for s in cylinders if s.verdict == 'cylinder']

    def stats(values):
        return (float(np.median(values)), float(np.max(values))) if values else (None, None)

    radius = stats([s.radius_error_mm for s in found])
    axis = stats([s.axis_error_deg for s in found])
    centre = stats([s.centre_error_mm for s in found])
    return {
        'cylinder_like': len(cylinders), 'found_as_cylinder': len(found),
        'found_only_other': sum(s.verdict == 'other' for s in cylinders),
        'missed': sum(s.verdict == 'missed' for s in cylinders),
        'wide': sum(s.kind == 'wide' for s in scores),
        'cylinders_on_wide': sum(s.verdict == 'cylinder on wide' for s in scores),
        'not_cylinder_like': sum(s.kind == 'other' for s in scores),
        'false_cylinders': sum(s.verdict == 'false cylinder' for s in scores),
        'radius_error_mm_median': radius[0], 'radius_error_mm_max': radius[1],
        'axis_error_deg_median': axis[0], 'axis_error_deg_max': axis[1],
        'centre_error_mm_median': centre[0], 'centre_error_mm_max': centre[1],
        'time_ms_median': float(np.median(times)) * 1e3 if times else None,
        'cpu_ms_median': float(np.median(cpu_times)) * 1e3 if cpu_times else None,
    }


def _fmt(value, digits=1) -> str:
    return '-' if value is None else f'{value:.{digits}f}'


def print_table(rows: list[tuple[str, dict]]) -> None:
    """Markdown table: one row per scan (or set) summary."""
    print('| scan | cyl-like | as cylinder | only other | missed | wide (cyl on) | not cyl-like '
          '| false cyl | '
          'radius err med/max [mm] | axis err med/max [deg] | centre err med/max [mm] | '
          'time [ms] | CPU [ms] |')
    print('|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|')
    for name, s in rows:
        print(f'| {name} | {s["cylinder_like"]} | {s["found_as_cylinder"]} | '
              f'{s["found_only_other"]} | {s["missed"]} | {s["wide"]} '
              f'({s["cylinders_on_wide"]}) | {s["not_cylinder_like"]} | '
              f'{s["false_cylinders"]} | {_fmt(s["radius_error_mm_median"])} / '
              f'{_fmt(s["radius_error_mm_max"])} | {_fmt(s["axis_error_deg_median"])} / '
              f'{_fmt(s["axis_error_deg_max"])} | {_fmt(s["centre_error_mm_median"])} / '
              f'{_fmt(s["centre_error_mm_max"])} | {_fmt(s["time_ms_median"])} | '
              f'{_fmt(s["cpu_ms_median"])} |')


def scan_names(which: str) -> tuple[str, ...]:
    """The scans of a set: 'tuning', 'held-out' or 'all'."""
    sets = {'tuning': TUNING, 'held-out': HELD_OUT, 'all': (*TUNING, *HELD_OUT)}
    return sets[which]


def load(name: str, data: Path, config: HandleDetectorConfig) -> Scan:
    """A scan by name ('learn33' ... 'learn44', 'mug') from the data folder."""
    if name == 'mug':
        return load_mug(data / MUG_FILE, config)
    return load_mosd(data / MOSD_DIR / f'{name}.pcd', config)


def write_fixture(data: Path, path: Path) -> None:
    """Write the test fixture named by path's stem (FIXTURES): its window of its scan's
    fields."""
    if path.stem not in FIXTURES:
        raise SystemExit(f'no fixture {path.stem!r}; valid: {", ".join(FIXTURES)}')
    scan, (rows, columns) = FIXTURES[path.stem]
    fields = load_pcd_fields(data / MOSD_DIR / f'{scan}.pcd', ('label',))
    window = (slice(*rows), slice(*columns))
    # x, y, z as the scan stores them (float32: the reader's float64 holds the same values)
    np.savez_compressed(path, label=fields['label'][window],
                        **{name: fields[name][window].astype(np.float32) for name in 'xyz'})


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', type=Path, default=DATA_DIR, help='the shared data folder')
    parser.add_argument('--set', choices=('tuning', 'held-out', 'all'), default='tuning',
                        help='which scans (held-out: for checking only)')
    parser.add_argument('--scans', nargs='*', help='these scans instead of a set')
    parser.add_argument('--runs', type=int, default=3, help='timed runs per scan')
    parser.add_argument('--objects', action='store_true', help='print every object too')
    parser.add_argument('--json', type=Path, help='write every figure to this file')
    parser.add_argument('--write-fixture', type=Path,
                        help='write the test fixture named by the file (FIXTURES) and stop')
    parser.add_argument('--default-allocator', action='store_true',
                        help="glibc's default malloc settings instead of the node's "
                        '(retain_freed_memory)')
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f'--runs takes a count >= 1, got {args.runs}')
    if not (args.data / MOSD_DIR).is_dir():
        print(f'no scans in {args.data / MOSD_DIR}: pass --data', file=sys.stderr)
        return 2
    if args.write_fixture:
        write_fixture(args.data, args.write_fixture)
        return 0
    allocator = 'default' if args.default_allocator or not retain_freed_memory() else 'retained'
    config = HandleDetectorConfig()
    names = tuple(args.scans) if args.scans else scan_names(args.set)
    rows, all_scores, all_times, all_cpu, per_scan = [], [], [], [], {}
    for name in names:
        scan = load(name, args.data, config)
        scores, timing, handles = evaluate(scan, config, args.runs)
        rows.append((name, summary(scores, [timing['total_s']], [timing['cpu_s']])))
        per_scan[name] = {'summary': rows[-1][1], 'timings': timing,
                          'objects': [asdict(s) for s in scores],
                          'handles': [{'kind': h.kind, 'center': h.center.tolist(),
                                       'axis': h.axis.tolist(), 'radius': h.radius,
                                       'extent': h.extent, 'score': h.score} for h in handles]}
        if name == 'mug':
            ours = scan.objects[1]
            per_scan[name]['our_fit'] = {
                'radius_mm': 1e3 * ours.radius, 'inlier_fraction': ours.inlier_fraction,
                'axis_vs_published_deg': angle_deg(ours.axis, scan.objects[0].axis)}
        else:
            all_scores += scores
            all_times.append(timing['total_s'])
            all_cpu.append(timing['cpu_s'])
        if args.objects:
            for s in scores:
                print(f'  {name} obj {s.object_id}: {s.kind} r={s.truth_radius_mm:.1f} '
                      f'fit={s.inlier_fraction:.2f} z={s.depth_m:.2f} -> {s.verdict} '
                      f'{_fmt(s.radius_error_mm)} mm {_fmt(s.axis_error_deg)} deg '
                      f'{_fmt(s.centre_error_mm)} mm {s.handles}', file=sys.stderr)
    total = summary(all_scores, all_times, all_cpu)
    print_table([*rows, ('**total (learn scans)**', total)])
    print(f'\nload average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; time: median of '
          f'{args.runs} runs per scan, one thread, {allocator} allocator')
    if args.json:
        args.json.write_text(json.dumps({'scans': per_scan, 'total': total,
                                         'config': asdict(config)}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
