"""MCAP recording of a grasp: ROS 2 messages with their real message definitions, for Foxglove.

A ``GraspRecording`` is an MCAP file written with the mcap ROS 2 writer (``mcap_ros2``):
each topic's messages are CDR-encoded against a ``ros2msg`` schema whose text is the
installed ``.msg`` file of its type with every dependency appended, as rosbag2 writes it
(``message_definition``), so any MCAP reader (Foxglove, ``mcap_ros2``'s decoder, rosbag2)
decodes them without our packages. Topic names are absolute, as rosbag2 records them.

Two sources fill one: ``record_graph`` subscribes a node to the graph's topics (the demo,
where the nodes run), and ``experiments.trial_recording`` writes what an in-process trial
computes (no ROS graph there). Both use the topic names below, so both files look alike.
"""

from __future__ import annotations

import re
import threading
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.ros.conversions import NANOSECONDS_PER_SECOND

# rosbag2's ros2msg layout (rosbag2/docs/message_definition_encoding.md): the root type's
# text first, then each dependency after a line of 80 '=' and a 'MSG: <package>/<Name>' line.
DEFINITION_DELIMITER = '=' * 80
SCHEMA_ENCODING = 'ros2msg'
# A .msg field line's type (rosbag2's local_message_definition_source: 'pkg/Name' in
# 'pkg/Name[] name'); primitive types are no dependency.
MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
PRIMITIVE_TYPES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8',
                             'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64',
                             'string'})
# Nested message types deeper than this are a loop in the definitions, not a message.
MAX_DEFINITION_DEPTH = 50

# The recorded topics (absolute, at the root namespace; ``record_graph`` records the names
# its subscriptions resolve to). The graph's own defaults, so that a trial's file and the
# demo's have the same topics.
PLANNED_TRAJECTORY_TOPIC = '/planned_trajectory'
GRASP_STAGE_TOPIC = '/grasp_stage'
# Messages queued per recorded topic of the graph while the writer is busy (a cloud takes
# tens of ms): a busy process must not drop the 50 Hz joint_states it records.
RECORD_QUEUE_DEPTH = 100


class RecordingError(InvalidInputError):
    """A recording could not be opened or written (a bad path, a type without a .msg)."""


def ros_type_name(message_type: type) -> str:
    """The ROS type name of a generated message class: 'sensor_msgs/msg/PointCloud2'."""
    parts = message_type.__module__.split('.')
    if len(parts) < 2 or parts[1] not in ('msg', 'srv', 'action'):
        raise RecordingError(f'{message_type!r} is no generated ROS 2 message class (its '
                             f'module {message_type.__module__!r} is not <package>.msg.*)')
    return f'{parts[0]}/{parts[1]}/{message_type.__name__}'


def _split_type(type_name: str) -> tuple[str, str, str]:
    """(package, 'msg', Name) of 'pkg/Name' or 'pkg/msg/Name'."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts.insert(1, 'msg')
    if len(parts) != 3 or not all(parts):
        raise RecordingError(f'type name {type_name!r} is not <package>/msg/<Name> or '
                             '<package>/<Name>')
    return parts[0], parts[1], parts[2]


def _msg_text(type_name: str) -> str:
    """The installed .msg file's text of ``type_name`` (share/<package>/msg/<Name>.msg)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    package, kind, name = _split_type(type_name)
    try:
        share = Path(get_package_share_directory(package))
    except PackageNotFoundError as exc:
        raise RecordingError(f'no package {package!r} in the ament index (AMENT_PREFIX_PATH), '
                             f'so no definition of {type_name}') from exc
    path = share / kind / f'{name}.msg'
    if not path.is_file():
        raise RecordingError(f'{type_name} has no .msg definition at {path}')
    return path.read_text()


def _dependencies(text: str, package: str) -> list[str]:
    """The message types a .msg text names, as 'pkg/Name', sorted (rosbag2's order)."""
    found = set()
    for match in MSG_FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


def message_definition(type_name: str) -> str:
    """The complete ros2msg definition of ``type_name`` ('pkg/msg/Name' or 'pkg/Name'): its
    .msg text, then each type it depends on (depth first, each once), after a delimiter."""
    seen: set[str] = set()

    def with_dependencies(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecordingError(f'the definition of {type_name} nests more than '
                                 f'{MAX_DEFINITION_DEPTH} message types deep')
        text = _msg_text(name)
        for dependency in _dependencies(text, _split_type(name)[0]):
            if dependency not in seen:
                seen.add(dependency)
                text += (f'\n{DEFINITION_DELIMITER}\nMSG: {dependency}\n'
                         + with_dependencies(dependency, depth - 1))
        return text

    return with_dependencies(type_name, MAX_DEFINITION_DEPTH)


def seconds_to_ns(seconds: float) -> int:
    """A time [s] as MCAP's log time [ns]; negative times are an error (MCAP's are uint64)."""
    if not seconds >= 0.0:
        raise RecordingError(f'a recorded time must be >= 0 s, got {seconds}')
    return int(round(seconds * NANOSECONDS_PER_SECOND))


def checked_recording_path(path: str | Path) -> Path:
    """``path`` if a recording can be created there; RecordingError saying why not."""
    path = Path(path).expanduser()
    hint = 'give a file in an existing, writable directory, e.g. out/grasp.mcap'
    if path.is_dir():
        raise RecordingError(f'cannot record to {path}: it is a directory; {hint}')
    if not path.parent.is_dir():
        raise RecordingError(f'cannot record to {path}: the directory {path.parent} does not '
                             f'exist; {hint}')
    return path


class GraspRecording:
    """An MCAP file being written: topics, their ros2msg schemas and CDR messages.

    The file is created when this is constructed (so a bad path fails before any work), and
    finished by ``close`` (or the ``with`` block): an MCAP file without its summary still
    reads, but slowly and without counts. ``write`` may be called from several threads.

    Args:
        path: the file to create (an existing file is replaced).
        metadata: name/value strings stored in the file's 'ar601m_grasp' metadata record.
    """

    def __init__(self, path: str | Path, *, metadata: Mapping[str, str] | None = None) -> None:
        from mcap_ros2.writer import Writer

        self.path = checked_recording_path(path)
        try:
            self._stream = open(self.path, 'wb')  # noqa: SIM115 (closed by close())
        except OSError as exc:
            raise RecordingError(f'cannot record to {self.path}: {exc.strerror}; give a file '
                                 'in an existing, writable directory') from exc
        self._writer = Writer(self._stream)
        self._schemas: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._closed = False
        self.counts: Counter[str] = Counter()  # messages written per topic
        if metadata:
            self._writer.add_metadata('ar601m_grasp', dict(metadata))

    @property
    def closed(self) -> bool:
        """Whether ``close`` has been called."""
        return self._closed

    def write(self, topic: str, message: Any, *, time_ns: int) -> None:
        """Write ``message`` (a generated ROS 2 message) on ``topic`` at log time ``time_ns``
        [ns] (the ROS or simulated time it was published or received at)."""
        type_name = ros_type_name(type(message))
        with self._lock:
            if self._closed:
                raise RecordingError(f'{self.path} is closed: nothing more can be written')
            schema = self._schemas.get(type_name)
            if schema is None:
                schema = self._writer.register_msgdef(type_name, message_definition(type_name))
                self._schemas[type_name] = schema
            try:
                self._writer.write_message(topic, schema, message, log_time=time_ns,
                                           publish_time=time_ns, sequence=self.counts[topic])
            except OSError as exc:  # a full disk, a file system gone away
                raise RecordingError(f'writing {topic} to {self.path} failed: '
                                     f'{exc.strerror or exc}') from exc
            self.counts[topic] += 1

    def close(self) -> None:
        """Finish the file (its summary and index) and close it; a second call does nothing."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            error: OSError | None = None
            try:
                self._writer.finish()
            except OSError as exc:
                error = exc
            try:  # closed also when finishing failed; a second error says the same
                self._stream.close()
            except OSError as exc:
                error = error or exc
            if error is not None:
                raise RecordingError(f'finishing {self.path} failed: '
                                     f'{error.strerror or error}') from error

    def summary(self) -> str:
        """One line: how many messages on which topics went where."""
        topics = ', '.join(f'{topic} {count}' for topic, count in sorted(self.counts.items()))
        return f'recorded {sum(self.counts.values())} messages to {self.path} ({topics})'

    def __enter__(self) -> GraspRecording:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def record_graph(node, recording: GraspRecording) -> list:
    """Subscribe ``node`` to the graph's topics (the sim's cloud and joint_states, the
    detector's handles and markers, the state_publisher's tf, tf_static and
    robot_description; their default names, relative to the node's namespace) and write
    every message into ``recording`` at the node clock's time of receipt (rosbag2's log
    time). Returns the subscriptions."""
    from ar601m_grasp_interfaces.msg import HandleArray
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray

    from ar601m_grasp.ros.handle_detector_node import HandleDetectorNodeConfig
    from ar601m_grasp.ros.state_publisher_node import StatePublisherNodeConfig
    from ar601m_grasp.ros.tf_buffer import LATCHED_QOS, TF_QOS, TF_STATIC_TOPIC, TF_TOPIC
    from ar601m_grasp.sim.config import SimNodeConfig

    sim, detector = SimNodeConfig(), HandleDetectorNodeConfig()
    publisher = StatePublisherNodeConfig()
    queued = RECORD_QUEUE_DEPTH
    # The cloud best effort: that matches a reliable publisher and a sensor-data one alike.
    wanted = ((sim.cloud_topic, PointCloud2, qos_profile_sensor_data),
              (sim.joint_states_topic, JointState, queued),
              (detector.handles_topic, HandleArray, queued),
              (detector.markers_topic, MarkerArray, queued),
              (TF_TOPIC, TFMessage, TF_QOS),
              (TF_STATIC_TOPIC, TFMessage, LATCHED_QOS),
              (publisher.robot_description_topic, String, LATCHED_QOS))
    clock = node.get_clock()
    subscriptions: list = []
    # A group of their own: a cloud being written must not hold up the node's other
    # callbacks (the demo's action client).
    group = MutuallyExclusiveCallbackGroup()

    failed: list[str] = []  # the first write error: logged once, then nothing is recorded

    def writer(index: int):
        def write(message) -> None:
            if recording.closed or failed:  # a message in flight as the demo ends
                return
            try:
                recording.write(subscriptions[index].topic_name, message,
                                time_ns=clock.now().nanoseconds)
            except RecordingError as exc:  # the grasp goes on without its recording
                failed.append(str(exc))
                node.get_logger().error(f'recording stopped: {exc}')
        return write

    for index, (topic, message_type, qos) in enumerate(wanted):
        subscriptions.append(node.create_subscription(message_type, topic, writer(index), qos,
                                                      callback_group=group))
    return subscriptions

