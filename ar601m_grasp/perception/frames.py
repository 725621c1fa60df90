"""Clouds in a camera's frame: its pose given or levelled on the table, handles in either frame.

``detect_handles`` works in base_link (x forward, y left, z up, the table top at
``TABLE_TOP_Z_M``). A camera gives its cloud in its own frame (an optical frame: z forward,
x right, y down). ``detect_in_frame`` takes such a cloud with the camera's pose in
base_link (``T_base_camera``), or estimates that pose from the cloud (``level_on_table``),
detects, and returns the handles in the frame asked for ('base_link' or 'camera').

Levelling (our choice where the issue is silent): the dominant plane of the cloud is the
table; its normal, signed towards the camera, becomes +z; its points go to z =
TABLE_TOP_Z_M; x is the camera's viewing direction (its z) projected onto the table (the
image's up direction, its -y, if the camera looks straight down); y = z x x. The origin is
then shifted in x and y so that the median of the points standing on the table lands at
the middle of the detector's workspace box. The yaw and the x, y of such a frame are a
convention, not the robot's: levelled handles are right in shape, in height above the
table and in the camera frame, not in base_link's x, y.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from ar601m_grasp.errors import InvalidInputError, PerceptionError, check_rigid
from ar601m_grasp.perception.cloud import as_cloud_array
from ar601m_grasp.perception.config import HandleDetectorConfig
from ar601m_grasp.perception.detector import detect_handles
from ar601m_grasp.perception.handles import Handle, ObjectPart, frozen_array
from ar601m_grasp.perception.table import fit_table_plane
from ar601m_grasp.scene import TABLE_TOP_Z_M

Frame = Literal['base_link', 'camera']
FRAMES: tuple[Frame, ...] = ('base_link', 'camera')
# A pose typed by hand or taken from tf: its quaternion's norm is 1 to far better than this.
QUATERNION_NORM_TOLERANCE = 0.01
MAX_CAMERA_DISTANCE_M = 100.0  # a camera farther from base_link than this is a unit mistake
# A depth camera's points lie within a few metres; a median this far means other units.
_MILLIMETRE_HINT_M = 50.0
# The levelled table must be nearly the whole plane fit's choice: any tilt is allowed.
_ANY_TILT_DEG = 90.0
_LOOKING_DOWN_SINE = 0.1  # below this the view direction's projection on the table is noise
_TABLE_PERCENTILES = (2.0, 98.0)  # the table's extent, robust to stray inliers
# The detector's counts in stage order, each with the stage that produced it.
STAGE_COUNTS = (
    ('n_input', 'input', 'the file holds no point'),
    ('n_cropped', 'crop', 'no point inside the workspace box and range'),
    ('n_objects', 'table', 'nothing stands on the table (no point above it)'),
    ('n_voxels', 'voxel', 'no object voxel'),
    ('n_clusters', 'cluster', 'no cluster big enough to be an object'),
    ('n_samples', 'quadric1', 'no sample on the objects'),
    ('n_curved', 'quadric1', 'no sample curved like a graspable radius'),
    ('n_shells', 'quadric2', 'no cylindrical shell fitted'),
    ('n_clear', 'clearance', 'no shell with a clear gap around it'),
    ('n_handles', 'align/refine/box', 'no set of aligned shells made a handle'),
)


def transform_from_pose(position, quaternion_xyzw) -> np.ndarray:
    """T (4, 4) of a position (3,) [m] and a unit quaternion (4,) in the order x, y, z, w.

    Raises:
        InvalidInputError: not finite, position farther than MAX_CAMERA_DISTANCE_M, or a
            quaternion whose norm is not 1 within QUATERNION_NORM_TOLERANCE.
    """
    p = np.asarray(position, dtype=float)
    q = np.asarray(quaternion_xyzw, dtype=float)
    if p.shape != (3,) or q.shape != (4,):
        raise InvalidInputError(f'a pose needs a position x, y, z and a quaternion qx, qy, qz, '
                                f'qw, got {p.size} and {q.size} numbers')
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise InvalidInputError(f'a pose must be finite, got position {p.tolist()}, '
                                f'quaternion {q.tolist()}')
    # Scale before the norm: a component of 1e200 would make the plain norm overflow to inf.
    scale = float(np.abs(q).max())
    norm = scale * float(np.linalg.norm(q / scale)) if scale > 0 else 0.0
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InvalidInputError(f'the quaternion (x, y, z, w) {q.tolist()} has norm {norm:.4g}; '
                                f'a unit quaternion is needed (norm 1 +/- '
                                f'{QUATERNION_NORM_TOLERANCE})')
    distance = float(np.linalg.norm(p))
    if distance > MAX_CAMERA_DISTANCE_M:
        raise InvalidInputError(f'the position {p.tolist()} is {distance:.3g} m from base_link; '
                                f'valid: up to {MAX_CAMERA_DISTANCE_M} m (metres, not mm?)')
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q / norm).as_matrix()
    T[:3, 3] = p
    return T


def pose_from_transform(T: np.ndarray) -> tuple[list[float], list[float]]:
    """(position [m], quaternion x, y, z, w with w >= 0) of a rigid transform (4, 4)."""
    return (np.asarray(T[:3, 3], dtype=float).tolist(),
            Rotation.from_matrix(T[:3, :3]).as_quat(canonical=True).tolist())


def transform_points(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    """points (..., 3) [m] mapped by T (4, 4), float64, shape kept (NaN stays NaN)."""
    points = np.asarray(points, dtype=np.float64)
    # einsum, not matmul: a tall (N, 3) product goes to threaded BLAS, which stalls here.
    return np.einsum('...j,ij->...i', points, T[:3, :3]) + T[:3, 3]


def invert(T: np.ndarray) -> np.ndarray:
    """The inverse of a rigid transform (4, 4)."""
    inverse = np.eye(4)
    inverse[:3, :3] = T[:3, :3].T
    inverse[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inverse


@dataclass(frozen=True, eq=False)
class Levelling:
    """The camera pose estimated from the table: T_base_camera (4, 4); normal_camera (3,)
    the table's up normal in the camera frame; inliers of scored points on the plane;
    objects_median (3,) [m] in base_link of the points standing on the table (the table's
    middle if none)."""

    T_base_camera: np.ndarray
    normal_camera: np.ndarray
    inliers: int
    scored: int
    objects_median: np.ndarray

    def describe(self) -> str:
        """One line for a user: what was estimated and how to reuse it."""
        position, quaternion = pose_from_transform(self.T_base_camera)
        return (f'levelled on the dominant plane ({self.inliers} of {self.scored} sampled '
                f'points on it): its normal is +z, the table top at z = {TABLE_TOP_Z_M} m, '
                "x the camera's view direction on the table, the objects' median at "
                f'{np.round(self.objects_median, 3).tolist()}; camera pose in base_link '
                f'(x y z qx qy qz qw): {" ".join(f"{v:.4f}" for v in (*position, *quaternion))}')


def level_on_table(points_camera: np.ndarray, config: HandleDetectorConfig | None = None, *,
                   rng: np.random.Generator | None = None) -> Levelling:
    """Estimate T_base_camera from the dominant plane of a cloud in the camera frame.

    Args:
        points_camera: (N, 3) or (H, W, 3) [m] in the camera frame; NaN rows are ignored.
        config: the detector's parameters: its table RANSAC settings and workspace box.
        rng: random source of the RANSAC; seeded with config.seed if None.

    Raises:
        PerceptionError: no finite point, or no plane holding table_min_fraction of them.
    """
    config = config or HandleDetectorConfig()
    rng = rng if rng is not None else np.random.default_rng(config.seed)
    flat = as_cloud_array(points_camera)
    finite = flat[np.isfinite(flat).all(axis=1)].astype(np.float64)
    if len(finite) < 3:
        raise PerceptionError(f'cannot level a cloud of {len(finite)} finite points on a table')
    plane = fit_table_plane(finite, distance=config.table_distance,
                            iterations=config.table_ransac_iterations,
                            sample_points=config.table_ransac_points,
                            max_tilt_deg=_ANY_TILT_DEG, min_fraction=config.table_min_fraction,
                            rng=rng)
    if plane is None:
        raise PerceptionError(
            f'no plane holds {config.table_min_fraction:.0%} of the cloud: cannot level it on '
            'a table; pass the camera pose instead (--camera-pose)')
    normal, offset = plane.normal, plane.offset
    if offset < 0:  # the camera (its origin) must be above the table
        normal, offset = -normal, -offset
    view = np.array([0.0, 0.0, 1.0])  # the optical frame's z
    forward = view - (view @ normal) * normal
    if np.linalg.norm(forward) < _LOOKING_DOWN_SINE:
        image_up = np.array([0.0, -1.0, 0.0])
        forward = image_up - (image_up @ normal) * normal
    forward /= np.linalg.norm(forward)
    R_camera_base = np.column_stack([forward, np.cross(normal, forward), normal])
    T = np.eye(4)
    T[:3, :3] = R_camera_base.T
    T[:3, 3] = [0.0, 0.0, offset + TABLE_TOP_Z_M]
    levelled = transform_points(finite, T)
    height = levelled[:, 2] - TABLE_TOP_Z_M
    on_table = np.abs(height) <= config.table_distance
    if not on_table.any():  # the plane was fitted to a sample: cannot happen, but say so
        raise PerceptionError('the levelled table has no point near it: cannot level')
    lo, hi = np.percentile(levelled[on_table, :2], _TABLE_PERCENTILES, axis=0)
    standing = ((height >= config.object_min_height) & (height <= config.object_max_height)
                & np.all((levelled[:, :2] >= lo) & (levelled[:, :2] <= hi), axis=1))
    chosen = levelled[standing] if standing.any() else levelled[on_table]
    median = np.median(chosen, axis=0)
    middle = (np.asarray(config.workspace_min) + np.asarray(config.workspace_max)) / 2
    T[:2, 3] += middle[:2] - median[:2]
    median[:2] = middle[:2]
    return Levelling(frozen_array(T), frozen_array(normal), plane.num_inliers,
                     min(len(finite), config.table_ransac_points), frozen_array(median))


def handle_in_frame(handle: Handle, T_frame_base: np.ndarray) -> Handle:
    """The handle with its centre, axis, box rotation, shells and parts mapped by
    T_frame_base (4, 4); lengths, span, score and counts are kept."""
    R, t = T_frame_base[:3, :3], T_frame_base[:3, 3]
    shells = dataclasses.replace(handle.shells, center=transform_points(handle.shells.center,
                                                                        T_frame_base),
                                 axis=handle.shells.axis @ R.T)
    parts = tuple(ObjectPart(frozen_array(R @ part.center + t), frozen_array(R @ part.rotation),
                             part.size) for part in handle.object_parts)
    return dataclasses.replace(
        handle, center=frozen_array(R @ handle.center + t), axis=frozen_array(R @ handle.axis),
        box_rotation=None if handle.box_rotation is None else frozen_array(
            R @ handle.box_rotation), shells=shells, object_parts=parts)


@dataclass(frozen=True, eq=False)
class Detection:
    """What detect_in_frame found: handles in frame; T_base_cloud (4, 4) used; the
    levelling if the pose was estimated; timings (the detector's stage times and counts);
    empty_stage and empty_reason: when no handle was found, the first stage that left
    nothing and why (None otherwise)."""

    handles: tuple[Handle, ...]
    frame: Frame
    T_base_cloud: np.ndarray
    levelling: Levelling | None
    timings: Mapping[str, float]
    empty_stage: str | None
    empty_reason: str | None


def detect_in_frame(points, config: HandleDetectorConfig | None = None, *,
                    T_base_camera: np.ndarray | None = None, level: bool = False,
                    frame: Frame = 'base_link',
                    rng: np.random.Generator | None = None) -> Detection:
    """Handles of a cloud given in base_link or in a camera frame, in the frame asked for.

    Args:
        points: (N, 3) or (H, W, 3) x, y, z [m]: in the camera frame if T_base_camera or
            level is given, else in base_link.
        config: the detector's parameters; the defaults if None.
        T_base_camera: the camera's pose in base_link (4, 4) (see transform_from_pose).
        level: estimate T_base_camera from the table (level_on_table) instead.
        frame: 'base_link' or 'camera' (needs T_base_camera or level): the handles' frame.
        rng: random source of the levelling and the detector; config.seed if None.

    Raises:
        InvalidInputError: both or, for frame 'camera', neither of T_base_camera and level;
            an unknown frame.
        PerceptionError: the cloud is not x, y, z numbers, has no finite point, or has no
            plane to level on.
    """
    config = config or HandleDetectorConfig()
    if frame not in FRAMES:
        raise InvalidInputError(f'unknown frame {frame!r}; valid: {", ".join(FRAMES)}')
    if level and T_base_camera is not None:
        raise InvalidInputError('give the camera pose or ask for levelling, not both')
    if frame == 'camera' and not level and T_base_camera is None:
        raise InvalidInputError("handles in the camera frame need the camera's pose "
                                '(--camera-pose) or levelling (--level-on-table)')
    rng = rng if rng is not None else np.random.default_rng(config.seed)
    levelling = level_on_table(points, config, rng=rng) if level else None
    if levelling is not None:
        T = levelling.T_base_camera
    elif T_base_camera is not None:
        T = check_rigid('T_base_camera', T_base_camera)
    else:
        T = np.eye(4)
    if levelling is None and T_base_camera is None:
        points_base = points
    else:  # as_cloud_array: a PerceptionError for what is not a cloud; the shape is kept
        points_base = transform_points(as_cloud_array(points), T).reshape(np.shape(points))
    timings: dict[str, float] = {}
    handles = detect_handles(points_base, config, rng=rng, timings=timings)
    if frame == 'camera':
        T_camera_base = invert(T)
        handles = [handle_in_frame(h, T_camera_base) for h in handles]
    stage, reason = (None, None) if handles else _empty_stage(timings, points_base, config)
    return Detection(tuple(handles), frame, frozen_array(T), levelling, timings, stage, reason)


def _empty_stage(timings: Mapping[str, float], points_base,
                 config: HandleDetectorConfig) -> tuple[str, str]:
    """The first stage whose count is 0 (or missing: the detector stopped before it)."""
    after_clusters = False
    for key, stage, reason in STAGE_COUNTS:
        if timings.get(key, 0) == 0:
            if key == 'n_cropped':
                reason = outside_workspace_message(points_base, config)
            elif after_clusters:
                # Objects without a cylinder handle may still get a box: none did either.
                reason += ', and no object fitted a box handle'
            return stage, reason
        after_clusters = after_clusters or key == 'n_clusters'
    return STAGE_COUNTS[-1][1], STAGE_COUNTS[-1][2]


def outside_workspace_message(points_base, config: HandleDetectorConfig) -> str:
    """Why a cloud left no point in the crop: the box, the range, where the points are, and
    what may be wrong (a cloud in a camera frame)."""
    flat = np.asarray(points_base, dtype=np.float64).reshape(-1, 3)
    finite = flat[np.isfinite(flat).all(axis=1)]
    lo, hi = np.asarray(config.workspace_min), np.asarray(config.workspace_max)
    where = (f'the {len(finite):,} finite points span x {_span(finite[:, 0])}, y '
             f'{_span(finite[:, 1])}, z {_span(finite[:, 2])} m, median '
             f'{np.round(np.median(finite, axis=0), 3).tolist()} m') if len(finite) else \
        'no point is finite'
    far = len(finite) and float(np.median(np.linalg.norm(finite, axis=1))) > _MILLIMETRE_HINT_M
    units = ' Coordinates in millimetres? x, y, z must be metres.' if far else ''
    return (f'no point inside the workspace box x [{lo[0]}, {hi[0]}], y [{lo[1]}, {hi[1]}], '
            f'z [{lo[2]}, {hi[2]}] m within {config.max_range} m of base_link: {where}.{units} '
            'A cloud in a camera frame (z forward)? pass --camera-pose x y z qx qy qz qw '
            '(camera in base_link) or --level-on-table; or widen the workspace_* parameters')


def _span(values: np.ndarray) -> str:
    return f'[{float(values.min()):.3f}, {float(values.max()):.3f}]'


def stage_counts(timings: Mapping[str, float]) -> dict[str, int]:
    """The detector's counts in stage order (only those it reached)."""
    return {key: int(timings[key]) for key, _, _ in STAGE_COUNTS if key in timings}


def camera_pose_argument(values: Sequence[float]) -> np.ndarray:
    """T_base_camera (4, 4) of the CLI's seven numbers x y z qx qy qz qw."""
    if len(values) != 7:
        raise InvalidInputError(f'--camera-pose needs 7 numbers x y z qx qy qz qw, got '
                                f'{len(values)}')
    return transform_from_pose(values[:3], values[3:])
