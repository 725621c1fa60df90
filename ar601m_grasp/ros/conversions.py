"""Message <-> numpy conversions at the ROS boundary: clouds, joints, trajectories, poses, time.

Every function here is pure (a message in, arrays out, or the reverse): nothing publishes,
subscribes or spins. Quaternions are in geometry_msgs order (x, y, z, w), which is also
scipy's ``Rotation.from_quat`` / ``as_quat`` default order.

Errors: a malformed point cloud raises PerceptionError; any other bad message or argument
raises InvalidInputError. Each message says what was wrong and what would be accepted.

This is the validation boundary of every request and message the nodes take (issue 18):
what comes out of a ``*_to_array`` / ``msg_to_*`` / ``pick_*`` function is finite, within
MAX_ABS_VALUE, of a bounded size, and its directions and quaternions were normalised without
overflow; a node checks only what is its own (a frame, a parameter's range).
"""

from __future__ import annotations

import array
from collections import Counter
from collections.abc import Sequence
from itertools import pairwise

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion, Transform, Vector3
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState, PointCloud2, PointField
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ar601m_grasp.errors import InvalidInputError, PerceptionError, check_finite
from ar601m_grasp.robot.trajectory import Trajectory

NANOSECONDS_PER_SECOND = 1_000_000_000
# builtin_interfaces/Time and Duration keep whole seconds in an int32.
INT32_MIN = -(2**31)
INT32_MAX = 2**31 - 1

XYZ_FIELDS = ('x', 'y', 'z')
# PointField datatype constants (sensor_msgs/PointField.msg) and their sizes [bytes].
POINT_FIELD_NAMES = {
    PointField.INT8: 'INT8', PointField.UINT8: 'UINT8', PointField.INT16: 'INT16',
    PointField.UINT16: 'UINT16', PointField.INT32: 'INT32', PointField.UINT32: 'UINT32',
    PointField.FLOAT32: 'FLOAT32', PointField.FLOAT64: 'FLOAT64',
}
XYZ_DATATYPES = {PointField.FLOAT32: 'f4', PointField.FLOAT64: 'f8'}
XYZ_SIZES = {PointField.FLOAT32: 4, PointField.FLOAT64: 8}
# What cloud_to_msg writes: x, y, z as little-endian float32, packed, no padding [bytes].
CLOUD_POINT_STEP = 12
ACCEPTED_CLOUD_LAYOUT = (
    'accepted: fields x, y, z each once, datatype FLOAT32 or FLOAT64, count 1, at any '
    'non-overlapping offsets inside point_step (other fields are ignored), either endianness, '
    'len(data) == height * row_step with row_step >= width * point_step')

# A quaternion shorter than this has no usable direction: rounding dominates it. Any quaternion
# a publisher meant as a rotation has a norm near 1.
QUATERNION_MIN_NORM = 1e-6
# The same for a direction (an axis) given as a vector [-].
DIRECTION_MIN_NORM = 1e-6
# The largest magnitude of a length [m], a joint position [rad or m], a velocity or an
# acceleration a message may carry: a kilometre (or a thousand radians) is far beyond anything
# a humanoid's arm or its head camera deals with, and small enough that squares and sums of
# such values stay far from float overflow (1e200 squared is inf, and was: issue 18).
MAX_ABS_VALUE = 1e3
# The most joints a JointState or JointTrajectory may name: the whole AR-601M has 41 joints
# with its hands' mimic joints; a robot with 256 is not one this package knows.
MAX_JOINTS = 256
# The most points of a JointTrajectory: 100 s at 1 kHz (our plans have a few hundred).
MAX_TRAJECTORY_POINTS = 100_000
# The longest trajectory [s]: an hour (a grasp's motions last seconds).
MAX_TRAJECTORY_DURATION_S = 3600.0
# Admits rotation matrices rounded through float32 (eps 1.2e-7, a few eps after products);
# rejects matrices that are not rotations at all.
ROTATION_TOLERANCE = 1e-6


# --- time ------------------------------------------------------------------------------------

def _split_seconds(name: str, seconds: float) -> tuple[int, int]:
    """Whole seconds and nanoseconds [0, 1e9) of ``seconds``, rounded to the nanosecond."""
    value = float(check_finite(name, seconds, shape=()))
    whole = int(np.floor(value))
    # value - floor(value) is exact in binary floating point, so large stamps keep their
    # sub-second digits (multiplying the whole stamp by 1e9 would lose them).
    nanosec = round((value - whole) * NANOSECONDS_PER_SECOND)
    if nanosec == NANOSECONDS_PER_SECOND:
        whole, nanosec = whole + 1, 0
    if not INT32_MIN <= whole <= INT32_MAX:
        raise InvalidInputError(
            f'{name} = {value} s does not fit builtin_interfaces (int32 seconds, '
            f'[{INT32_MIN}, {INT32_MAX}] s)')
    return whole, nanosec


def seconds_to_time(seconds: float) -> Time:
    """A builtin_interfaces/Time from ``seconds`` [s] >= 0, rounded to the nanosecond."""
    sec, nanosec = _split_seconds('stamp', seconds)
    if sec < 0:
        raise InvalidInputError(f'stamp must be >= 0 s (ROS time is not negative), got {seconds}')
    return Time(sec=sec, nanosec=nanosec)


def time_to_seconds(stamp: Time) -> float:
    """Seconds [s] of a builtin_interfaces/Time (float64: about 0.2 us resolution at 2e9 s)."""
    return stamp.sec + stamp.nanosec / NANOSECONDS_PER_SECOND


def seconds_to_duration(seconds: float) -> Duration:
    """A builtin_interfaces/Duration from ``seconds`` [s] (may be negative), to the nanosecond."""
    sec, nanosec = _split_seconds('duration', seconds)
    return Duration(sec=sec, nanosec=nanosec)


def duration_to_seconds(duration: Duration) -> float:
    """Seconds [s] of a builtin_interfaces/Duration."""
    return duration.sec + duration.nanosec / NANOSECONDS_PER_SECOND


def _header(frame_id: str, stamp: Time | float) -> Header:
    if not isinstance(frame_id, str):
        raise InvalidInputError(f'frame_id must be a str, got {frame_id!r}')
    if not isinstance(stamp, Time):
        stamp = seconds_to_time(stamp)
    return Header(frame_id=frame_id, stamp=stamp)


# --- point clouds ----------------------------------------------------------------------------

def cloud_to_msg(points_xyz: np.ndarray, *, frame_id: str, stamp: Time | float) -> PointCloud2:
    """A PointCloud2 of x, y, z float32 (little-endian, point_step 12) from an array.

    Args:
        points_xyz: (H, W, 3) organised (the message gets height H, width W) or (N, 3)
            unorganised (height 1, width N) [m]; NaN marks a missing point and is kept.
        frame_id: the frame the points are expressed in.
        stamp: a builtin_interfaces/Time or seconds [s].
    Returns:
        the message; ``is_dense`` is False when any coordinate is NaN or infinite.
    """
    points = np.asarray(points_xyz)
    if points.dtype.kind not in 'fiu':
        raise InvalidInputError(
            f'points_xyz must be a real numeric array, got dtype {points.dtype}')
    if points.ndim not in (2, 3) or points.shape[-1] != len(XYZ_FIELDS):
        raise InvalidInputError(
            f'points_xyz must have shape (N, 3) or (H, W, 3), got {points.shape}')
    height, width = points.shape[:2] if points.ndim == 3 else (1, points.shape[0])
    # '<f4' always: is_bigendian=False below must be true on any host.
    packed = np.ascontiguousarray(points, dtype='<f4')
    msg = PointCloud2(
        header=_header(frame_id, stamp),
        height=height,
        width=width,
        fields=[PointField(name=name, offset=4 * index, datatype=PointField.FLOAT32, count=1)
                for index, name in enumerate(XYZ_FIELDS)],
        is_bigendian=False,
        point_step=CLOUD_POINT_STEP,
        row_step=CLOUD_POINT_STEP * width,
        is_dense=bool(np.isfinite(packed).all()),
    )
    # frombytes is one memcpy. The setter keeps an array.array('B') as it is when fields are
    # checked (ROS_PYTHON_CHECK_FIELDS=1) and copies it once more otherwise; the constructor
    # would always copy, and a list or bytes argument would cost more.
    data = array.array('B')
    data.frombytes(packed.reshape(-1).view(np.uint8).data)
    msg.data = data
    return msg


def _xyz_fields(msg: PointCloud2) -> list[PointField]:
    """The x, y, z PointFields of ``msg`` after checking them, in x, y, z order."""
    names = [field.name for field in msg.fields]
    missing = [name for name in XYZ_FIELDS if name not in names]
    if missing:
        raise PerceptionError(
            f'PointCloud2 lacks field(s) {missing}; it has {names}; {ACCEPTED_CLOUD_LAYOUT}')
    repeated = [name for name in XYZ_FIELDS if names.count(name) > 1]
    if repeated:
        raise PerceptionError(f'PointCloud2 has field(s) {repeated} more than once; '
                              f'{ACCEPTED_CLOUD_LAYOUT}')
    fields = [msg.fields[names.index(name)] for name in XYZ_FIELDS]
    for field in fields:
        if field.datatype not in XYZ_DATATYPES:
            kind = POINT_FIELD_NAMES.get(field.datatype, f'unknown ({field.datatype})')
            raise PerceptionError(
                f"PointCloud2 field '{field.name}' has datatype {kind}; {ACCEPTED_CLOUD_LAYOUT}")
        if field.count != 1:
            raise PerceptionError(
                f"PointCloud2 field '{field.name}' has count {field.count}; "
                f'{ACCEPTED_CLOUD_LAYOUT}')
        if field.offset + XYZ_SIZES[field.datatype] > msg.point_step:
            raise PerceptionError(
                f"PointCloud2 field '{field.name}' (offset {field.offset}, "
                f'{XYZ_SIZES[field.datatype]} bytes) ends past point_step {msg.point_step}; '
                f'{ACCEPTED_CLOUD_LAYOUT}')
    spans = sorted((f.offset, f.offset + XYZ_SIZES[f.datatype], f.name) for f in fields)
    for (_, end, first), (start, _, second) in pairwise(spans):
        if start < end:
            raise PerceptionError(f"PointCloud2 fields '{first}' and '{second}' overlap; "
                                  f'{ACCEPTED_CLOUD_LAYOUT}')
    return fields


def msg_to_cloud(msg: PointCloud2) -> np.ndarray:
    """The points of a PointCloud2 as an array, NaNs kept; one copy, no per-point loop.

    FLOAT64 x, y, z are accepted as well as FLOAT32 (a few drivers and tools publish them).

    Returns:
        (H, W, 3) when organised (height > 1), else (N, 3) with N = width [m]; float32 when
        x, y, z are all FLOAT32, else float64.
    Raises:
        PerceptionError: fields, sizes or data length do not describe a valid xyz cloud.
    """
    fields = _xyz_fields(msg)
    height, width = msg.height, msg.width
    point_step, row_step = msg.point_step, msg.row_step
    if row_step < width * point_step:
        raise PerceptionError(
            f'PointCloud2 row_step {row_step} is less than width * point_step = '
            f'{width} * {point_step}; {ACCEPTED_CLOUD_LAYOUT}')
    if len(msg.data) != height * row_step:
        raise PerceptionError(
            f'PointCloud2 data has {len(msg.data)} bytes but height * row_step = '
            f'{height} * {row_step} = {height * row_step} (width {width}, point_step '
            f'{point_step}); {ACCEPTED_CLOUD_LAYOUT}')
    byte_order = '>' if msg.is_bigendian else '<'
    layout = np.dtype({
        'names': list(XYZ_FIELDS),
        'formats': [byte_order + XYZ_DATATYPES[f.datatype] for f in fields],
        'offsets': [f.offset for f in fields],
        'itemsize': point_step,
    })
    raw = np.frombuffer(msg.data, dtype=np.uint8)
    # Strides carry any padding at the end of a row (row_step > width * point_step).
    records = np.ndarray(shape=(height, width), dtype=layout, buffer=raw,
                         strides=(row_step, point_step))
    all_float32 = all(f.datatype == PointField.FLOAT32 for f in fields)
    xyz = np.empty((height, width, 3), dtype=np.float32 if all_float32 else np.float64)
    for index, name in enumerate(XYZ_FIELDS):
        xyz[..., index] = records[name]
    return xyz if height > 1 else xyz.reshape(-1, 3)


# --- joint states ----------------------------------------------------------------------------

def _check_names(what: str, names: Sequence[str]) -> tuple[str, ...]:
    if len(names) > MAX_JOINTS:
        raise InvalidInputError(f'{what} has {len(names)} names; at most {MAX_JOINTS} accepted')
    names = tuple(names)
    if not all(isinstance(name, str) and name for name in names):
        raise InvalidInputError(f'{what} must be non-empty strings, got {list(names)}')
    repeated = sorted(name for name, count in Counter(names).items() if count > 1)
    if repeated:
        raise InvalidInputError(f'{what} must be unique; repeated: {repeated}')
    return names


def joint_state_to_arrays(msg: JointState) -> tuple[list[str], np.ndarray]:
    """Joint names and positions (n,) [rad or m] of a JointState, in the message's order;
    every position finite and within MAX_ABS_VALUE."""
    names = list(_check_names('JointState names', msg.name))
    if len(msg.position) != len(names):
        raise InvalidInputError(
            f'JointState has {len(names)} names but {len(msg.position)} positions; '
            'they must be equal in number')
    positions = check_finite('JointState positions', msg.position, shape=(len(names),),
                             max_abs=MAX_ABS_VALUE)
    return names, positions


def arrays_to_joint_state(names: Sequence[str], positions: np.ndarray, *,
                          stamp: Time | float, velocities: np.ndarray | None = None,
                          efforts: np.ndarray | None = None, frame_id: str = '') -> JointState:
    """A JointState of n names, positions (n,) [rad or m], optional velocities and efforts (n,)."""
    checked = _check_names('joint names', names)
    n = len(checked)
    msg = JointState(header=_header(frame_id, stamp), name=list(checked))
    msg.position = array.array('d', check_finite('positions', positions, shape=(n,)).tobytes())
    if velocities is not None:
        msg.velocity = array.array('d', check_finite('velocities', velocities,
                                                     shape=(n,)).tobytes())
    if efforts is not None:
        msg.effort = array.array('d', check_finite('efforts', efforts, shape=(n,)).tobytes())
    return msg


def pick_joint_positions(msg: JointState, joint_names: Sequence[str]) -> np.ndarray:
    """Positions (len(joint_names),) [rad or m] of the named joints, in ``joint_names`` order.

    Raises:
        InvalidInputError: a named joint is missing (all missing ones are listed, with the
            names the message has), or a picked position is NaN/infinite.
    """
    wanted = _check_names('joint_names', joint_names)
    names, positions = joint_state_to_arrays(msg)
    index = {name: i for i, name in enumerate(names)}
    missing = [name for name in wanted if name not in index]
    if missing:
        raise InvalidInputError(f'JointState lacks joint(s) {missing}; it has {names}')
    return positions[[index[name] for name in wanted]]


# --- joint trajectories ----------------------------------------------------------------------

def _frozen(name: str, value: np.ndarray, shape: tuple[int, ...], *,
            max_abs: float = MAX_ABS_VALUE) -> np.ndarray:
    result = check_finite(name, value, shape=shape, max_abs=max_abs).copy()
    result.flags.writeable = False
    return result


def _durations(times: np.ndarray) -> list[Duration]:
    """Durations of strictly increasing ``times`` [s], checked to stay so at 1 ns."""
    durations = [seconds_to_duration(t) for t in times]
    ns = [d.sec * NANOSECONDS_PER_SECOND + d.nanosec for d in durations]
    if any(later <= earlier for earlier, later in pairwise(ns)):
        raise InvalidInputError(
            f'times {times.tolist()} are not strictly increasing at 1 ns resolution')
    return durations


def trajectory_to_msg(trajectory: Trajectory, *, stamp: Time | float = 0.0,
                      frame_id: str = '') -> JointTrajectory:
    """A JointTrajectory of a Trajectory; stamp 0 means 'start on receipt' to ROS
    controllers."""
    points = []
    for k, duration in enumerate(_durations(trajectory.times)):
        point = JointTrajectoryPoint(time_from_start=duration)
        point.positions = array.array('d', trajectory.positions[k].tobytes())
        if trajectory.velocities is not None:
            point.velocities = array.array('d', trajectory.velocities[k].tobytes())
        if trajectory.accelerations is not None:
            point.accelerations = array.array('d', trajectory.accelerations[k].tobytes())
        points.append(point)
    return JointTrajectory(header=_header(frame_id, stamp),
                           joint_names=list(trajectory.joint_names), points=points)


def _point_rows(msg: JointTrajectory, attribute: str, n: int, *,
                optional: bool) -> np.ndarray | None:
    """(K, n) of one per-point attribute; None if ``optional`` and every point leaves it empty."""
    rows = [getattr(point, attribute) for point in msg.points]
    lengths = {len(row) for row in rows}
    if optional and lengths == {0}:
        return None
    if lengths != {n}:
        raise InvalidInputError(
            f'JointTrajectory {attribute} have lengths {sorted(lengths)} across points; each '
            f'point must have {n} (one per joint)' + (', or every point none' if optional else ''))
    return np.array(rows, dtype=np.float64).reshape(len(rows), n)


def msg_to_trajectory(msg: JointTrajectory) -> Trajectory:
    """The Trajectory of a JointTrajectory (efforts are ignored): sizes bounded (MAX_JOINTS,
    MAX_TRAJECTORY_POINTS), times within MAX_TRAJECTORY_DURATION_S, values within
    MAX_ABS_VALUE, then validated as a Trajectory (times >= 0 and strictly increasing)."""
    n = len(msg.joint_names)
    if n > MAX_JOINTS:
        raise InvalidInputError(f'JointTrajectory names {n} joints; at most {MAX_JOINTS} accepted')
    if not msg.points:
        raise InvalidInputError('JointTrajectory has no points; at least one is needed')
    if len(msg.points) > MAX_TRAJECTORY_POINTS:
        raise InvalidInputError(f'JointTrajectory has {len(msg.points)} points; at most '
                                f'{MAX_TRAJECTORY_POINTS} accepted')
    names = _check_names('joint_names', msg.joint_names)
    positions = _point_rows(msg, 'positions', n, optional=False)
    assert positions is not None  # optional=False never gives None
    times = np.array([duration_to_seconds(p.time_from_start) for p in msg.points])
    shape = (len(times), n)
    rates = {name: _point_rows(msg, name, n, optional=True)
             for name in ('velocities', 'accelerations')}
    return Trajectory(
        names, _frozen('times', times, (-1,), max_abs=MAX_TRAJECTORY_DURATION_S),
        _frozen('positions', positions, shape),
        *(None if value is None else _frozen(name, value, shape)
          for name, value in rates.items()))


# --- poses, points, vectors ------------------------------------------------------------------

def safe_norm(vector: np.ndarray) -> float:
    """The Euclidean norm of a finite vector without overflow or underflow: scaled by its
    largest magnitude first (np.linalg.norm of (1e200, 0, 0, 1) is inf)."""
    largest = float(np.abs(vector).max()) if vector.size else 0.0
    if largest == 0.0:
        return 0.0
    return largest * float(np.linalg.norm(vector / largest))


def normalized(name: str, vector: np.ndarray, *, min_norm: float) -> np.ndarray:
    """``vector`` (finite) scaled to unit length, without overflow; InvalidInputError when its
    norm is below ``min_norm`` (no usable direction)."""
    norm = safe_norm(vector)  # may be inf for components near the float maximum: still fine
    if not norm >= min_norm:
        raise InvalidInputError(
            f'{name} = {vector.tolist()} has norm {norm:.3g}; it needs a norm >= {min_norm} '
            '(it is normalised to 1)')
    largest = float(np.abs(vector).max())
    scaled = vector / largest  # largest component 1: its norm is in [1, 2], no overflow
    return scaled / float(np.linalg.norm(scaled))


def quaternion_to_matrix(quaternion: Quaternion) -> np.ndarray:
    """Rotation matrix (3, 3) of a geometry_msgs Quaternion (x, y, z, w), normalised first
    (any finite quaternion of norm >= QUATERNION_MIN_NORM, however large)."""
    xyzw = np.array([quaternion.x, quaternion.y, quaternion.z, quaternion.w], dtype=np.float64)
    if not np.all(np.isfinite(xyzw)):
        raise InvalidInputError(f'quaternion (x, y, z, w) must be finite, got {xyzw.tolist()}')
    unit = normalized('quaternion (x, y, z, w)', xyzw, min_norm=QUATERNION_MIN_NORM)
    return Rotation.from_quat(unit).as_matrix()


def matrix_to_quaternion(R: np.ndarray) -> Quaternion:
    """A geometry_msgs Quaternion (x, y, z, w), w >= 0, of a rotation matrix (3, 3)."""
    R = check_finite('R', R, shape=(3, 3))
    error = max(float(np.abs(R.T @ R - np.eye(3)).max()), abs(float(np.linalg.det(R)) - 1.0))
    if error > ROTATION_TOLERANCE:
        raise InvalidInputError(
            f'R is not a rotation (|R^T R - I| or |det R - 1| = {error:.3g} > '
            f'{ROTATION_TOLERANCE}): {R.tolist()}')
    x, y, z, w = Rotation.from_matrix(R).as_quat(canonical=True)
    return Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))


def _homogeneous(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _split_homogeneous(name: str, T: np.ndarray) -> tuple[Quaternion, np.ndarray]:
    T = check_finite(name, T, shape=(4, 4))
    if np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max() > ROTATION_TOLERANCE:
        raise InvalidInputError(f'{name} last row must be [0, 0, 0, 1], got {T[3].tolist()}')
    return matrix_to_quaternion(T[:3, :3]), T[:3, 3]


def array_to_point(p: np.ndarray) -> Point:
    """A geometry_msgs Point from (3,) [m]."""
    x, y, z = check_finite('point', p, shape=(3,))
    return Point(x=float(x), y=float(y), z=float(z))


def point_to_array(point: Point, *, name: str = 'Point') -> np.ndarray:
    """(3,) [m] of a geometry_msgs Point; NaN/inf and magnitudes over MAX_ABS_VALUE rejected."""
    return check_finite(name, [point.x, point.y, point.z], max_abs=MAX_ABS_VALUE)


def array_to_vector3(v: np.ndarray) -> Vector3:
    """A geometry_msgs Vector3 from (3,)."""
    x, y, z = check_finite('vector', v, shape=(3,))
    return Vector3(x=float(x), y=float(y), z=float(z))


def vector3_to_array(vector: Vector3, *, name: str = 'Vector3') -> np.ndarray:
    """(3,) of a geometry_msgs Vector3; NaN/inf and magnitudes over MAX_ABS_VALUE rejected."""
    return check_finite(name, [vector.x, vector.y, vector.z], max_abs=MAX_ABS_VALUE)


def direction_to_array(vector: Vector3, *, name: str = 'direction') -> np.ndarray:
    """Unit (3,) of a geometry_msgs Vector3 meant as a direction (an axis), normalised; a
    vector shorter than DIRECTION_MIN_NORM is rejected."""
    xyz = check_finite(name, [vector.x, vector.y, vector.z])
    return normalized(name, xyz, min_norm=DIRECTION_MIN_NORM)


def pose_to_matrix(pose: Pose) -> np.ndarray:
    """Homogeneous transform (4, 4) [m] of a Pose (its quaternion normalised)."""
    return _homogeneous(quaternion_to_matrix(pose.orientation), point_to_array(pose.position))


def matrix_to_pose(T: np.ndarray) -> Pose:
    """A Pose of a homogeneous transform (4, 4) [m] whose rotation block is orthonormal."""
    quaternion, p = _split_homogeneous('T', T)
    return Pose(position=array_to_point(p), orientation=quaternion)


def pose_stamped_to_matrix(msg: PoseStamped, *, expected_frame: str | None = None) -> np.ndarray:
    """Transform (4, 4) [m] of a PoseStamped, checking its frame when ``expected_frame`` is given.

    The result maps coordinates in the pose's frame to ``msg.header.frame_id``'s frame
    (T_frame_pose).
    """
    if expected_frame is not None and msg.header.frame_id != expected_frame:
        raise InvalidInputError(
            f"PoseStamped is in frame '{msg.header.frame_id}'; expected '{expected_frame}'")
    return pose_to_matrix(msg.pose)


def matrix_to_pose_stamped(T: np.ndarray, *, frame_id: str, stamp: Time | float) -> PoseStamped:
    """A PoseStamped in ``frame_id`` of a homogeneous transform (4, 4) [m]."""
    return PoseStamped(header=_header(frame_id, stamp), pose=matrix_to_pose(T))


def transform_to_matrix(msg: Transform) -> np.ndarray:
    """Homogeneous transform (4, 4) [m] of a geometry_msgs Transform (rotation normalised)."""
    return _homogeneous(quaternion_to_matrix(msg.rotation), vector3_to_array(msg.translation))


def matrix_to_transform(T: np.ndarray) -> Transform:
    """A geometry_msgs Transform of a homogeneous transform (4, 4) [m]."""
    quaternion, p = _split_homogeneous('T', T)
    return Transform(translation=array_to_vector3(p), rotation=quaternion)


def matrices_to_transforms(Ts: np.ndarray) -> list[Transform]:
    """geometry_msgs Transforms of n homogeneous transforms (n, 4, 4) [m], checked and
    converted at once (matrix_to_transform's result for each; a TF message of 20 joints took
    1.7 ms one by one, most of it per-call overhead)."""
    Ts = check_finite('Ts', Ts)
    if Ts.ndim != 3 or Ts.shape[1:] != (4, 4):
        raise InvalidInputError(f'Ts must have shape (n, 4, 4), got {Ts.shape}')
    if not len(Ts):
        return []
    R = Ts[:, :3, :3]
    error = max(float(np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max()),
                float(np.abs(np.linalg.det(R) - 1.0).max()),
                float(np.abs(Ts[:, 3] - [0.0, 0.0, 0.0, 1.0]).max()))
    if error > ROTATION_TOLERANCE:
        raise InvalidInputError(f'Ts are not all rigid transforms (rotation or last-row error '
                                f'{error:.3g} > {ROTATION_TOLERANCE})')
    quaternions = Rotation.from_matrix(R).as_quat(canonical=True)
    return [Transform(translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                      rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                          w=float(q[3])))
            for p, q in zip(Ts[:, :3, 3], quaternions)]
