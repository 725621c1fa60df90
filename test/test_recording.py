"""MCAP recording (ros.recording, experiments.trial_recording, ``--record``): the schemas are
the installed message definitions with their dependencies as rosbag2 concatenates them (the
CDR that mcap_ros2 encodes against them is byte for byte what rclpy's typesupport sends); a
bad path fails before any grasp; ``trial --record`` and ``demo --record`` each write a file
that mcap's reader and mcap_ros2's decoder read back with the topics, types and counts a
Foxglove playback needs."""

from pathlib import Path

import numpy as np
import pytest

from ar601m_grasp.cli import main
from ar601m_grasp.ros.recording import (
    DEFINITION_DELIMITER,
    GRASP_STAGE_TOPIC,
    PLANNED_TRAJECTORY_TOPIC,
    GraspRecording,
    RecordingError,
    message_definition,
    ros_type_name,
)

# Topic -> schema (type) name, as both the trial's and the demo's file have them.
EXPECTED_TYPES = {
    '/camera/depth/points': 'sensor_msgs/msg/PointCloud2',
    '/handles': 'ar601m_grasp_interfaces/msg/HandleArray',
    '/handle_markers': 'visualization_msgs/msg/MarkerArray',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/tf': 'tf2_msgs/msg/TFMessage',
    '/tf_static': 'tf2_msgs/msg/TFMessage',
    '/robot_description': 'std_msgs/msg/String',
    PLANNED_TRAJECTORY_TOPIC: 'trajectory_msgs/msg/JointTrajectory',
    GRASP_STAGE_TOPIC: 'std_msgs/msg/String',
}
TRIAL_RATE_TOLERANCE = 0.95  # joint_states per second of motion, as a fraction of the rate


def _read(path: Path):
    """(summary, {topic: [(log time [ns], schema name, decoded message, CDR bytes)]})."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        metadata = {record.name: record.metadata for record in reader.iter_metadata()}
        topics: dict[str, list] = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert channel.message_encoding == 'cdr'
            assert schema.encoding == 'ros2msg'
            topics.setdefault(channel.topic, []).append(
                (message.log_time, schema.name, decoded, message.data))
    return summary, metadata, topics


# --- schemas ---------------------------------------------------------------------------------

def test_a_definition_is_the_installed_msg_with_each_dependency_once_as_rosbag2_has_it():
    from ament_index_python.packages import get_package_share_directory

    text = message_definition('sensor_msgs/msg/PointCloud2')
    own = (Path(get_package_share_directory('sensor_msgs')) / 'msg'
           / 'PointCloud2.msg').read_text()
    assert text.startswith(own)
    headers = [line for line in text.splitlines() if line.startswith('MSG: ')]
    # Depth first, sorted: PointCloud2 -> PointField, std_msgs/Header -> builtin Time.
    assert headers == ['MSG: sensor_msgs/PointField', 'MSG: std_msgs/Header',
                       'MSG: builtin_interfaces/Time'], headers
    assert text.count(DEFINITION_DELIMITER + '\n') == len(headers)
    # TFMessage nests four packages; each type appears once however often it is used.
    tf = message_definition('tf2_msgs/TFMessage')
    names = [line[5:] for line in tf.splitlines() if line.startswith('MSG: ')]
    assert len(names) == len(set(names))
    assert {'geometry_msgs/TransformStamped', 'geometry_msgs/Transform',
            'geometry_msgs/Vector3', 'geometry_msgs/Quaternion', 'std_msgs/Header',
            'builtin_interfaces/Time'} == set(names)


def test_unknown_types_are_refused_with_the_reason():
    with pytest.raises(RecordingError, match='no package'):
        message_definition('no_such_msgs/msg/Thing')
    with pytest.raises(RecordingError, match='no .msg definition'):
        message_definition('std_msgs/msg/NoSuchType')
    with pytest.raises(RecordingError, match='not <package>/msg/<Name>'):
        message_definition('PointCloud2')
    with pytest.raises(RecordingError, match='no generated ROS 2 message'):
        ros_type_name(dict)


def _sample_messages():
    """One of each recorded type, with every kind of field filled."""
    from ar601m_grasp_interfaces.msg import HandleArray
    from std_msgs.msg import Header, String

    from ar601m_grasp.perception import Handle
    from ar601m_grasp.robot.link_transforms import JointTransforms
    from ar601m_grasp.robot.model import RobotModel
    from ar601m_grasp.robot.trajectory import Trajectory
    from ar601m_grasp.ros.conversions import (
        arrays_to_joint_state,
        cloud_to_msg,
        seconds_to_time,
        trajectory_to_msg,
    )
    from ar601m_grasp.ros.handle_msgs import handles_to_markers, handles_to_msg
    from ar601m_grasp.ros.state_publisher_node import transforms_to_msg

    model = RobotModel()
    rng = np.random.default_rng(3)
    header = Header(frame_id='base_link', stamp=seconds_to_time(12.25))
    handle = Handle(kind='cylinder', center=np.array([0.4, -0.2, 0.1]),
                    axis=np.array([0.0, 0.0, 1.0]), radius=0.02, extent=0.1, score=0.9,
                    shells=None, cluster_id=0, num_points=300)
    names = list(model.arm_joint_names)
    q = rng.uniform(-0.5, 0.5, len(names))
    transforms = JointTransforms(model)
    trajectory = Trajectory(joint_names=tuple(names), times=np.array([0.0, 0.5, 1.0]),
                            positions=np.stack([q, q + 0.1, q + 0.2]))
    return {
        'cloud': cloud_to_msg(rng.normal(size=(4, 5, 3)), frame_id='camera', stamp=1.5),
        'joints': arrays_to_joint_state(names, q, velocities=q * 2, efforts=q * 3, stamp=2.0),
        'tf': transforms_to_msg(transforms.moving_transforms(dict(zip(names, q))),
                                stamp=seconds_to_time(2.0)),
        'handles': handles_to_msg([handle], header),
        'markers': handles_to_markers([handle], header),
        'empty': HandleArray(header=header),
        'text': String(data='<robot name="x"/>'),
        'trajectory': trajectory_to_msg(trajectory, frame_id='base_link'),
    }


def test_the_cdr_written_against_our_schemas_is_what_rclpy_reads(tmp_path):
    """mcap_ros2 encodes from the schema text alone: a field missing or of another type in
    it would change the layout, so rclpy's typesupport reading back the very message proves
    the schemas right. (The bytes themselves differ from rclpy's in the alignment padding,
    which Fast CDR leaves unset, and rclpy's JointTrajectory carries 44 bytes more at its
    end, past the last field.)"""
    from rclpy.serialization import deserialize_message, serialize_message

    messages = _sample_messages()
    path = tmp_path / 'sample.mcap'
    with GraspRecording(path, metadata={'what': 'samples'}) as recording:
        for index, (topic, message) in enumerate(messages.items()):
            recording.write(f'/{topic}', message, time_ns=1_000 * index)
    summary, metadata, topics = _read(path)
    assert metadata == {'ar601m_grasp': {'what': 'samples'}}
    assert sorted(topics) == sorted(f'/{topic}' for topic in messages)
    for topic, message in messages.items():
        (_, schema, decoded, data), = topics[f'/{topic}']
        assert schema == ros_type_name(type(message))
        theirs = serialize_message(message)
        # Through rclpy's own round trip: float32 fields hold float64 values until sent.
        assert deserialize_message(data, type(message)) == deserialize_message(
            theirs, type(message)), topic
    assert list(topics['/joints'][0][2].name) == list(messages['joints'].name)
    assert topics['/handles'][0][2].handles[0].radius == pytest.approx(0.02)
    assert summary.statistics.message_count == len(messages)
    with pytest.raises(RecordingError, match='closed'):
        recording.write('/late', messages['text'], time_ns=0)


# --- bad paths -------------------------------------------------------------------------------

def test_a_recording_path_that_cannot_be_written_is_refused_with_the_reason(tmp_path):
    with pytest.raises(RecordingError, match='does not exist'):
        GraspRecording(tmp_path / 'missing' / 'grasp.mcap')
    with pytest.raises(RecordingError, match='is a directory'):
        GraspRecording(tmp_path)
    # /proc takes no new files, not even from root (tests run as root in CI).
    with pytest.raises(RecordingError, match='cannot record to /proc/grasp.mcap'):
        GraspRecording('/proc/grasp.mcap')


def test_a_recording_that_cannot_be_written_out_says_why(tmp_path):
    """/dev/full takes the file but no byte of it: the error comes (from a write or from
    close) as a RecordingError with the system's reason, and the file counts as closed."""
    from std_msgs.msg import String

    recording = GraspRecording('/dev/full')
    with pytest.raises(RecordingError, match='No space left on device'):
        for index in range(3):
            recording.write('/text', String(data='x' * 100_000), time_ns=index)
        recording.close()
    if not recording.closed:  # a write failed first: finishing fails the same way
        with pytest.raises(RecordingError, match='No space left on device'):
            recording.close()
    recording.close()  # a second close does nothing, and raises nothing
    assert recording.closed


@pytest.mark.parametrize('command', ['trial', 'demo'])
def test_a_bad_record_path_fails_before_the_grasp(tmp_path, capsys, command):
    import time

    target = tmp_path / 'missing' / 'grasp.mcap'
    arguments = ([command, '--object', 'bottle', '--record', str(target)]
                 + (['--out', str(tmp_path)] if command == 'demo' else []))
    started = time.monotonic()
    status = main(arguments)
    output = capsys.readouterr()
    assert status == 2, output
    assert 'does not exist' in output.out + output.err
    # Nothing ran: no node came up, no trial was scored, and it took no simulation time.
    assert 'nodes up' not in output.out and 'SUCCESS' not in output.out
    assert time.monotonic() - started < 5.0
    assert not target.parent.exists()


# --- a recorded trial and a recorded demo ----------------------------------------------------

def _check_common(topics: dict, *, min_joint_states: int) -> None:
    """What both files hold: the topics and types, the counts, the fields Foxglove reads."""
    from ar601m_grasp.robot.model import RobotModel

    model = RobotModel()
    for topic, expected in EXPECTED_TYPES.items():
        assert topic in topics, (topic, sorted(topics))
        assert {schema for _, schema, _, _ in topics[topic]} == {expected}, topic
    counts = {topic: len(rows) for topic, rows in topics.items()}
    assert counts['/robot_description'] == 1, counts
    assert counts['/tf_static'] >= 1 and counts[PLANNED_TRAJECTORY_TOPIC] == 1, counts
    assert counts['/camera/depth/points'] >= 1, counts
    assert counts['/joint_states'] >= min_joint_states, counts
    description = topics['/robot_description'][0][2].data
    assert '<robot' in description and model.palm_frame in description
    state = topics['/joint_states'][-1][2]
    assert set(model.arm_joint_names) <= set(state.name)
    assert len(state.position) == len(state.name) == len(state.velocity)
    static = topics['/tf_static'][0][2]
    assert static.transforms and all(t.header.frame_id and t.child_frame_id
                                     for t in static.transforms)
    cloud = topics['/camera/depth/points'][0][2]
    assert [field.name for field in cloud.fields] == ['x', 'y', 'z']
    assert len(cloud.data) == cloud.height * cloud.width * cloud.point_step > 0
    trajectory = topics[PLANNED_TRAJECTORY_TOPIC][0][2]
    assert list(trajectory.joint_names) == list(model.arm_joint_names)
    assert len(trajectory.points) > 1 and len(trajectory.points[-1].positions) == model.n_arm
    handles = topics['/handles'][-1][2].handles
    assert handles and all(h.radius > 0.0 for h in handles)
    assert topics['/handle_markers'][-1][2].markers
    stages = [decoded.data.split(':')[0] for _, _, decoded, _ in topics[GRASP_STAGE_TOPIC]]
    assert stages[:2] == ['perceive', 'select'] and 'hold' in stages, stages
    # Log times follow the motion: joint states in order, the trajectory as 'plan' ended
    # (in a trial no simulated time passes while it plans).
    log_times = [time for time, _, _, _ in topics['/joint_states']]
    assert log_times == sorted(log_times) and log_times[-1] > log_times[0]
    plan_began = next(time for time, _, decoded, _ in topics[GRASP_STAGE_TOPIC]
                      if decoded.data.startswith('plan'))
    assert topics[PLANNED_TRAJECTORY_TOPIC][0][0] >= plan_began


def _stamp_ns(stamp) -> int:
    return stamp.sec * 10**9 + stamp.nanosec


def _tf_matches_fk(topics: dict) -> None:
    """The recorded tf of a joint state (the one of its stamp) puts the palm where the
    model's FK puts it at that joint state's positions."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from tf2_msgs.msg import TFMessage

    from ar601m_grasp.robot.model import RobotModel
    from ar601m_grasp.ros.conversions import pick_joint_positions
    from ar601m_grasp.ros.tf_buffer import TransformBuffer

    model = RobotModel()
    tf = deserialize_message(topics['/tf'][len(topics['/tf']) // 2][3], TFMessage)
    stamp = _stamp_ns(tf.transforms[0].header.stamp)
    states = [deserialize_message(data, JointState) for _, _, _, data in topics['/joint_states']]
    state = next(s for s in states if _stamp_ns(s.header.stamp) == stamp)
    buffer = TransformBuffer()
    buffer.add_message(deserialize_message(topics['/tf_static'][0][3], TFMessage), static=True)
    buffer.add_message(tf, static=False)
    expected = model.forward_kinematics(pick_joint_positions(state, model.arm_joint_names))
    np.testing.assert_allclose(buffer.lookup('base_link', model.palm_frame), expected,
                               atol=1e-9)


@pytest.mark.slow
def test_trial_record_writes_the_grasp_as_the_graph_would(tmp_path, capsys):
    from ar601m_grasp.experiments.trial_recording import TRIAL_RECORDING_RATE_HZ

    path = tmp_path / 'trial.mcap'
    status = main(['trial', '--object', 'bottle', '--record', str(path)])
    output = capsys.readouterr().out
    assert status == 0, output
    assert f'to {path}' in output and '/joint_states' in output
    _, metadata, topics = _read(path)
    assert metadata['ar601m_grasp']['command'] == 'trial'
    assert set(topics) == set(EXPECTED_TYPES)
    log_times = [time for time, _, _, _ in topics['/joint_states']]
    seconds = (log_times[-1] - log_times[0]) * 1e-9
    _check_common(topics, min_joint_states=int(TRIAL_RECORDING_RATE_HZ * seconds
                                               * TRIAL_RATE_TOLERANCE))
    # One tf per joint state, at its simulated time; the header stamps are that time too.
    assert len(topics['/tf']) == len(topics['/joint_states'])
    state_time, _, state, _ = topics['/joint_states'][-1]
    assert _stamp_ns(state.header.stamp) == state_time
    _tf_matches_fk(topics)


@pytest.mark.slow
def test_demo_record_writes_the_graphs_topics(tmp_path, capsys):
    path = tmp_path / 'demo.mcap'
    status = main(['demo', '--out', str(tmp_path), '--record', str(path)])
    output = capsys.readouterr().out
    assert status == 0, output
    assert f'to {path}' in output
    _, metadata, topics = _read(path)
    assert metadata['ar601m_grasp']['command'] == 'demo'
    # The sim publishes joint_states at 50 Hz of wall time: a grasp of seconds gives many.
    _check_common(topics, min_joint_states=50)
    _tf_matches_fk(topics)
