"""Round trips and rejections of the message <-> numpy conversions, on hand-built messages."""

import array
import struct

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion, Transform, Vector3
from sensor_msgs.msg import JointState, PointCloud2, PointField
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ar601m_grasp.errors import InvalidInputError, PerceptionError
from ar601m_grasp.robot.trajectory import Trajectory
from ar601m_grasp.ros import conversions as conv

ARM_JOINTS = [f'r_arm_joint_{i}' for i in range(1, 8)]


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix (3, 3), from a normalised Gaussian quaternion."""
    q = rng.normal(size=4)
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def random_transform(rng: np.random.Generator) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = random_rotation(rng)
    T[:3, 3] = rng.uniform(-2.0, 2.0, size=3)
    return T


def hand_built_cloud(xyz: np.ndarray, *, offsets=(0, 4, 8), point_step=12, extra=(),
                     bigendian=False, datatype=PointField.FLOAT32, row_padding=0,
                     fill=0xAB) -> PointCloud2:
    """A PointCloud2 written point by point with struct, independently of the code under test.

    Bytes not covered by x, y, z (padding, extra fields, row ends) are ``fill``, so that a
    read from a wrong offset shows.
    """
    height, width = xyz.shape[:2]
    code = ('>' if bigendian else '<') + ('f' if datatype == PointField.FLOAT32 else 'd')
    row_step = width * point_step + row_padding
    data = bytearray([fill]) * (height * row_step)
    for r in range(height):
        for c in range(width):
            for index, offset in enumerate(offsets):
                struct.pack_into(code, data, r * row_step + c * point_step + offset,
                                 float(xyz[r, c, index]))
    msg = PointCloud2(height=height, width=width, is_bigendian=bigendian,
                      point_step=point_step, row_step=row_step, is_dense=False)
    msg.fields = [PointField(name=name, offset=offset, datatype=datatype, count=1)
                  for name, offset in zip('xyz', offsets, strict=True)] + list(extra)
    msg.data = array.array('B', bytes(data))
    return msg


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20190601)


# --- point clouds ----------------------------------------------------------------------------

def test_organised_cloud_with_nans_round_trips_exactly(rng):
    points = rng.uniform(-1.0, 1.0, size=(4, 3, 3)).astype(np.float32)
    points[0, 1] = np.nan
    points[3, 2, 2] = np.nan
    msg = conv.cloud_to_msg(points, frame_id='camera_depth_optical_frame', stamp=12.25)
    assert (msg.height, msg.width, msg.point_step, msg.row_step) == (4, 3, 12, 36)
    assert len(msg.data) == 4 * 3 * 12
    assert msg.is_dense is False
    assert msg.header.frame_id == 'camera_depth_optical_frame'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 250_000_000)
    back = conv.msg_to_cloud(msg)
    assert back.shape == (4, 3, 3) and back.dtype == np.float32
    assert np.array_equal(back, points, equal_nan=True)
    assert np.array_equal(np.isnan(back), np.isnan(points))


def test_unorganised_cloud_round_trips_and_is_dense(rng):
    points = rng.normal(size=(57, 3))
    msg = conv.cloud_to_msg(points, frame_id='base_link', stamp=Time(sec=3, nanosec=7))
    assert (msg.height, msg.width) == (1, 57)
    assert msg.is_dense is True
    assert msg.header.stamp.nanosec == 7
    back = conv.msg_to_cloud(msg)
    assert back.shape == (57, 3)
    assert np.array_equal(back, points.astype(np.float32))


def test_float32_values_survive_bit_for_bit(rng):
    special = np.array([0.0, -0.0, 1e-45, -1e-45, 3.4028235e38, -3.4028235e38, 1.0 / 3.0,
                        np.inf, -np.inf, 1e-38, 123456.789], dtype=np.float32)
    points = np.concatenate([special, rng.normal(size=13).astype(np.float32)]).reshape(-1, 3)
    back = conv.msg_to_cloud(conv.cloud_to_msg(points, frame_id='f', stamp=0.0))
    assert np.array_equal(back.view(np.uint32), points.view(np.uint32))


def test_empty_clouds_keep_their_shape():
    assert conv.msg_to_cloud(conv.cloud_to_msg(np.zeros((0, 3)), frame_id='f', stamp=0)).shape \
        == (0, 3)
    assert conv.msg_to_cloud(conv.cloud_to_msg(np.zeros((2, 0, 3)), frame_id='f',
                                               stamp=0)).shape == (2, 0, 3)


def test_driver_layout_with_rgb_and_padding_is_read(rng):
    xyz = rng.uniform(-3.0, 3.0, size=(2, 5, 3)).astype(np.float32)
    xyz[1, 4] = np.nan
    rgb = PointField(name='rgb', offset=16, datatype=PointField.FLOAT32, count=1)
    msg = hand_built_cloud(xyz, offsets=(0, 4, 8), point_step=32, extra=[rgb])
    back = conv.msg_to_cloud(msg)
    assert back.shape == (2, 5, 3)
    assert np.array_equal(back, xyz, equal_nan=True)


def test_permuted_offsets_big_endian_float64_and_row_padding_are_read(rng):
    xyz = rng.uniform(-3.0, 3.0, size=(3, 4, 3))
    msg = hand_built_cloud(xyz, offsets=(16, 0, 8), point_step=28, bigendian=True,
                           datatype=PointField.FLOAT64, row_padding=6)
    back = conv.msg_to_cloud(msg)
    assert back.dtype == np.float64
    assert np.array_equal(back, xyz)
    little = conv.msg_to_cloud(hand_built_cloud(xyz.astype(np.float32), offsets=(8, 4, 0)))
    assert np.array_equal(little, xyz.astype(np.float32))


def test_single_row_cloud_comes_back_unorganised(rng):
    xyz = rng.normal(size=(1, 6, 3)).astype(np.float32)
    assert np.array_equal(conv.msg_to_cloud(hand_built_cloud(xyz)), xyz[0])


def _with_fields(msg: PointCloud2, fields: list[PointField]) -> PointCloud2:
    msg.fields = fields
    return msg


@pytest.mark.parametrize(('mutate', 'words'), [
    (lambda m: _with_fields(m, [f for f in m.fields if f.name != 'z']), ["['z']", 'accepted']),
    (lambda m: _with_fields(m, [*m.fields, PointField(name='x', offset=12,
                                                      datatype=PointField.FLOAT32, count=1)]),
     ['more than once']),
    (lambda m: _with_fields(m, [PointField(name='x', offset=0, datatype=PointField.UINT16,
                                           count=1), *m.fields[1:]]), ['UINT16', 'FLOAT32']),
    (lambda m: _with_fields(m, [PointField(name='x', offset=0, datatype=PointField.FLOAT32,
                                           count=3), *m.fields[1:]]), ['count 3']),
    (lambda m: _with_fields(m, [*m.fields[:2], PointField(name='z', offset=10,
                                                          datatype=PointField.FLOAT32,
                                                          count=1)]), ['past point_step']),
    (lambda m: _with_fields(m, [m.fields[0], PointField(name='y', offset=2,
                                                        datatype=PointField.FLOAT32, count=1),
                                m.fields[2]]), ['overlap']),
])
def test_bad_field_layouts_are_rejected_with_reason(rng, mutate, words):
    msg = mutate(conv.cloud_to_msg(rng.normal(size=(4, 3)), frame_id='f', stamp=0))
    with pytest.raises(PerceptionError) as error:
        conv.msg_to_cloud(msg)
    for word in words:
        assert word in str(error.value)


def test_truncated_or_oversized_data_is_rejected(rng):
    msg = conv.cloud_to_msg(rng.normal(size=(4, 3, 3)), frame_id='f', stamp=0)
    msg.data = msg.data[:-1]
    with pytest.raises(PerceptionError, match=r'data has 143 bytes but height \* row_step'):
        conv.msg_to_cloud(msg)
    msg.data = array.array('B', bytes(145))
    with pytest.raises(PerceptionError, match='145 bytes'):
        conv.msg_to_cloud(msg)
    msg.data = array.array('B', bytes(144))
    msg.row_step = 30
    with pytest.raises(PerceptionError, match='row_step 30 is less than'):
        conv.msg_to_cloud(msg)


@pytest.mark.parametrize('bad', [np.zeros((4, 2)), np.zeros(3), np.zeros((2, 2, 2, 3)),
                                 np.array([['a', 'b', 'c']]), np.zeros((2, 3), complex)])
def test_cloud_to_msg_rejects_bad_arrays(bad):
    with pytest.raises(InvalidInputError):
        conv.cloud_to_msg(bad, frame_id='f', stamp=0.0)


# --- time ------------------------------------------------------------------------------------

def test_time_round_trips_to_the_nanosecond(rng):
    for seconds in rng.uniform(0.0, 2.0e9, size=200):
        stamp = conv.seconds_to_time(seconds)
        assert 0 <= stamp.nanosec < conv.NANOSECONDS_PER_SECOND
        # float64 at 2e9 s resolves 2.4e-7 s; rounding adds at most 0.5 ns
        assert abs(conv.time_to_seconds(stamp) - seconds) <= 5e-7
    stamp = conv.seconds_to_time(1.9999999999)
    assert (stamp.sec, stamp.nanosec) == (2, 0)
    assert conv.time_to_seconds(Time(sec=7, nanosec=250_000_000)) == 7.25


@pytest.mark.parametrize('bad', [-0.5, float('nan'), float('inf'), 2.0**31])
def test_time_rejects_negative_or_nonfinite(bad):
    with pytest.raises(InvalidInputError):
        conv.seconds_to_time(bad)


def test_duration_handles_negative_values():
    duration = conv.seconds_to_duration(-1.5)
    assert (duration.sec, duration.nanosec) == (-2, 500_000_000)
    assert conv.duration_to_seconds(duration) == -1.5
    assert conv.duration_to_seconds(Duration(sec=3, nanosec=1)) == 3.000000001


# --- joint states ----------------------------------------------------------------------------

def test_joint_state_round_trip_and_pick_in_requested_order(rng):
    positions = rng.uniform(-2.0, 2.0, size=7)
    msg = conv.arrays_to_joint_state(ARM_JOINTS, positions, stamp=5.0,
                                     velocities=np.zeros(7))
    names, back = conv.joint_state_to_arrays(msg)
    assert names == ARM_JOINTS
    assert np.array_equal(back, positions)
    order = [ARM_JOINTS[i] for i in (6, 0, 3)]
    assert np.array_equal(conv.pick_joint_positions(msg, order), positions[[6, 0, 3]])


def test_pick_lists_every_missing_joint_and_what_is_there():
    msg = JointState(name=['a', 'b'], position=[0.1, 0.2])
    with pytest.raises(InvalidInputError) as error:
        conv.pick_joint_positions(msg, ['b', 'c', 'a', 'd'])
    text = str(error.value)
    assert "['c', 'd']" in text and "['a', 'b']" in text


@pytest.mark.parametrize('msg', [
    JointState(name=['a', 'b'], position=[0.1]),
    JointState(name=['a', 'a'], position=[0.1, 0.2]),
    JointState(name=['a', 'b'], position=[0.1, float('nan')]),
])
def test_pick_rejects_malformed_joint_states(msg):
    with pytest.raises(InvalidInputError):
        conv.pick_joint_positions(msg, ['a', 'b'])


def test_joint_state_builder_checks_lengths():
    with pytest.raises(InvalidInputError, match='shape'):
        conv.arrays_to_joint_state(['a', 'b'], [0.0], stamp=0.0)


# --- joint trajectories ----------------------------------------------------------------------

def test_trajectory_round_trips(rng):
    times = np.cumsum(rng.uniform(0.01, 0.5, size=6))
    positions = rng.uniform(-1.0, 1.0, size=(6, 7))
    velocities = rng.uniform(-1.0, 1.0, size=(6, 7))
    trajectory = Trajectory(tuple(ARM_JOINTS), times, positions, velocities)
    msg = conv.trajectory_to_msg(trajectory, frame_id='base_link')
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 0)
    assert len(msg.points) == 6 and all(len(p.accelerations) == 0 for p in msg.points)
    back = conv.msg_to_trajectory(msg)
    assert back.joint_names == tuple(ARM_JOINTS)
    assert np.allclose(back.times, times, rtol=0.0, atol=1e-9)
    assert np.array_equal(back.positions, positions)
    assert np.array_equal(back.velocities, velocities)
    assert back.accelerations is None
    with pytest.raises(ValueError):
        back.positions[0, 0] = 1.0  # read-only


@pytest.mark.parametrize(('times', 'positions', 'velocities', 'words'), [
    ([0.0, 0.5, 0.5], np.zeros((3, 2)), None, 'increase strictly'),
    ([0.2, 0.1], np.zeros((2, 2)), None, 'increase strictly'),
    ([-0.1, 0.1], np.zeros((2, 2)), None, '>= 0'),
    ([0.0, 1.0], np.zeros((3, 2)), None, 'shape'),
    ([0.0, 1.0], np.zeros((2, 3)), None, 'shape'),
    ([0.0, 1.0], np.array([[0.0, np.nan], [0.0, 0.0]]), None, 'NaN'),
    ([0.0, 1.0], np.zeros((2, 2)), np.zeros((2, 1)), 'shape'),
    ([], np.zeros((0, 2)), None, 'at least one'),
])
def test_trajectory_validation(times, positions, velocities, words):
    with pytest.raises(InvalidInputError, match=words):
        Trajectory(('a', 'b'), np.array(times), positions, velocities)


def test_trajectory_message_with_ragged_points_is_rejected():
    msg = JointTrajectory(joint_names=['a', 'b'], points=[
        JointTrajectoryPoint(positions=[0.0, 0.0], velocities=[0.0, 0.0],
                             time_from_start=Duration(sec=0)),
        JointTrajectoryPoint(positions=[0.0, 0.0], time_from_start=Duration(sec=1)),
    ])
    with pytest.raises(InvalidInputError, match='velocities'):
        conv.msg_to_trajectory(msg)
    msg.points[1].velocities = [0.0, 0.0]
    msg.points[1].positions = [0.0]
    with pytest.raises(InvalidInputError, match='positions'):
        conv.msg_to_trajectory(msg)


def test_times_closer_than_a_nanosecond_are_rejected():
    trajectory = Trajectory(('a',), np.array([1.0, 1.0 + 1e-10]), np.zeros((2, 1)))
    with pytest.raises(InvalidInputError, match='1 ns'):
        conv.trajectory_to_msg(trajectory)


# --- poses -----------------------------------------------------------------------------------

def test_pose_and_transform_round_trip_random_rotations(rng):
    for _ in range(100):
        T = random_transform(rng)
        pose = conv.matrix_to_pose(T)
        q = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z,
                      pose.orientation.w])
        assert abs(np.linalg.norm(q) - 1.0) < 1e-12 and q[3] >= 0.0
        back = conv.pose_to_matrix(pose)
        R = back[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert abs(np.linalg.det(R) - 1.0) < 1e-12
        assert np.allclose(back, T, atol=1e-12)
        assert np.array_equal(back[3], [0.0, 0.0, 0.0, 1.0])
        assert np.allclose(conv.transform_to_matrix(conv.matrix_to_transform(T)), T, atol=1e-12)


def test_quaternion_order_is_xyzw():
    half = np.sqrt(0.5)
    pose = Pose(position=Point(x=1.0, y=2.0, z=3.0),
                orientation=Quaternion(x=0.0, y=0.0, z=half, w=half))  # +90 deg about z
    T = conv.pose_to_matrix(pose)
    assert np.allclose(T[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    assert np.array_equal(T[:3, 3], [1.0, 2.0, 3.0])


def test_unnormalised_quaternion_is_normalised(rng):
    T = random_transform(rng)
    pose = conv.matrix_to_pose(T)
    for attr in 'xyzw':
        setattr(pose.orientation, attr, 3.7 * getattr(pose.orientation, attr))
    assert np.allclose(conv.pose_to_matrix(pose), T, atol=1e-12)


@pytest.mark.parametrize('q', [(0.0, 0.0, 0.0, 0.0), (1e-9, 0.0, 0.0, 0.0),
                               (float('nan'), 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, float('inf'))])
def test_degenerate_quaternions_are_rejected(q):
    x, y, z, w = q
    with pytest.raises(InvalidInputError, match='quaternion'):
        conv.pose_to_matrix(Pose(orientation=Quaternion(x=x, y=y, z=z, w=w)))


@pytest.mark.parametrize('T', [np.diag([1.0, 1.0, -1.0, 1.0]), np.diag([2.0, 2.0, 2.0, 1.0]),
                               np.diag([1.0, 1.0, 1.0, 2.0]), np.eye(3),
                               np.full((4, 4), np.nan)])
def test_non_rigid_matrices_are_rejected(T):
    with pytest.raises(InvalidInputError):
        conv.matrix_to_pose(T)


def test_pose_stamped_checks_frame(rng):
    T = random_transform(rng)
    msg = conv.matrix_to_pose_stamped(T, frame_id='base_link', stamp=1.0)
    assert isinstance(msg, PoseStamped) and msg.header.frame_id == 'base_link'
    assert np.allclose(conv.pose_stamped_to_matrix(msg, expected_frame='base_link'), T,
                       atol=1e-12)
    with pytest.raises(InvalidInputError, match="expected 'world'"):
        conv.pose_stamped_to_matrix(msg, expected_frame='world')


def test_points_and_vectors_round_trip(rng):
    p = rng.normal(size=3)
    assert np.array_equal(conv.point_to_array(conv.array_to_point(p)), p)
    assert np.array_equal(conv.vector3_to_array(conv.array_to_vector3(p)), p)
    assert isinstance(conv.array_to_vector3(p), Vector3)
    with pytest.raises(InvalidInputError):
        conv.array_to_point([1.0, 2.0])
    with pytest.raises(InvalidInputError):
        conv.point_to_array(Point(x=float('nan')))
    assert isinstance(conv.matrix_to_transform(np.eye(4)), Transform)
