"""Our tf2_msgs is upstream's: the type hash Kilted matches endpoints by is the one rosidl
computes from ros2/geometry2's own TFMessage.msg.

test/fixtures/upstream/tf2_msgs/msg/TFMessage.msg is a verbatim copy of
ros2/geometry2@1b005c65 (0.39.1) tf2_msgs/msg/TFMessage.msg (identical on jazzy). The test
computes its RIHS01 hash with the same generators rosidl_generate_interfaces runs
(rosidl_adapter .msg -> .idl, rosidl_generator_type_description), against the installed
geometry_msgs descriptions, and compares it with the hash our built type support
advertises on the ROS graph (a publisher's TopicEndpointInfo), so that both the copy under
interfaces/ and the build are checked. The computed hash is also checked against the one
seen on real ROS 2 graphs (PUBLISHED_HASH).
"""

import json
import time
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from rosidl_adapter.msg import convert_msg_to_idl
from rosidl_generator_type_description import generate_type_hash

FIXTURE_PACKAGE = Path(__file__).parent / 'fixtures' / 'upstream' / 'tf2_msgs'
OUR_COPY = Path(__file__).parent.parent / 'interfaces' / 'upstream' / 'tf2_msgs'
TYPE_NAME = 'tf2_msgs/msg/TFMessage'
# The hash real ROS 2 nodes advertise for TFMessage: the same string is in several public
# repositories' records of live endpoints (e.g. rmw_zenoh liveliness tokens of a Jazzy
# static_transform_publisher on tf_static), an observation independent of our generators.
PUBLISHED_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
# Where a publisher's endpoint shows up in its own graph cache: well within this [s].
GRAPH_WAIT = 5.0


def upstream_type_hash(tmp_path: Path) -> str:
    """RIHS01 hash of upstream's TFMessage, computed as rosidl_generate_interfaces does."""
    idl_dir = tmp_path / 'idl'
    (idl_dir / 'msg').mkdir(parents=True)
    convert_msg_to_idl(FIXTURE_PACKAGE, 'tf2_msgs', Path('msg/TFMessage.msg'), idl_dir / 'msg')
    arguments = tmp_path / 'arguments.json'
    arguments.write_text(json.dumps({
        'package_name': 'tf2_msgs',
        'output_dir': str(tmp_path / 'out'),
        'idl_tuples': [f'{idl_dir}:msg/TFMessage.idl'],
        'include_paths': [f'{name}:{get_package_share_directory(name)}'
                          for name in ('geometry_msgs', 'std_msgs', 'builtin_interfaces')],
    }))
    (generated,) = generate_type_hash(str(arguments))
    hashes = json.loads(Path(generated).read_text())['type_hashes']
    return next(h['hash_string'] for h in hashes if h['type_name'] == TYPE_NAME)


def test_our_copy_of_the_definition_is_upstreams():
    assert (OUR_COPY / 'msg' / 'TFMessage.msg').read_bytes() == \
        (FIXTURE_PACKAGE / 'msg' / 'TFMessage.msg').read_bytes()


def test_the_built_type_has_upstreams_fields():
    from tf2_msgs.msg import TFMessage

    assert TFMessage.get_fields_and_field_types() == {
        'transforms': 'sequence<geometry_msgs/TransformStamped>'}


def test_the_hash_advertised_on_the_graph_is_upstreams(tmp_path, ros_context):
    import rclpy
    from tf2_msgs.msg import TFMessage

    expected = upstream_type_hash(tmp_path)
    assert expected == PUBLISHED_HASH
    node = rclpy.create_node('tf2_msgs_hash_probe', context=ros_context)
    try:
        node.create_publisher(TFMessage, 'tf2_msgs_hash_probe', 1)
        deadline = time.monotonic() + GRAPH_WAIT
        infos = []
        while not infos and time.monotonic() < deadline:
            infos = node.get_publishers_info_by_topic('tf2_msgs_hash_probe')
            time.sleep(0.05)
        assert infos, 'the publisher never showed up in the graph'
        assert str(infos[0].topic_type_hash) == expected
        assert infos[0].topic_type == TYPE_NAME
    finally:
        node.destroy_node()
