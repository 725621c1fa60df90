"""Our control_msgs is upstream's: the type hashes Kilted matches endpoints by are the ones
rosidl computes from ros-controls/control_msgs's own FollowJointTrajectory.action and the two
tolerance messages it uses.

test/fixtures/upstream/control_msgs/ holds verbatim copies of ros-controls/control_msgs@13dacdd8
(tag 6.8.0, branch master, from which Kilted is released) control_msgs/action/
FollowJointTrajectory.action, msg/JointTolerance.msg and msg/JointComponentTolerance.msg. The
test computes their RIHS01 hashes with the generators rosidl_generate_interfaces runs (rosidl_
adapter .msg/.action -> .idl, rosidl_generator_type_description) against the installed
trajectory_msgs, geometry_msgs, std_msgs and action descriptions, and compares the feedback
message's hash with the one our built type support advertises on the ROS graph (the action
server's feedback publisher), so that both the copies under interfaces/ and the build are
checked. Goal and Result are also checked against hashes published in a public repository's
generated C header of control_msgs (an observation independent of our generators); that
header predates 6.3.0, whose feedback gained the ``index`` fields, so its Feedback hash is not
Kilted's and is checked to differ.
"""

import json
import time
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_share_directory
from rosidl_adapter.action import convert_action_to_idl
from rosidl_adapter.msg import convert_msg_to_idl
from rosidl_generator_type_description import generate_type_hash

FIXTURE_PACKAGE = Path(__file__).parent / 'fixtures' / 'upstream' / 'control_msgs'
OUR_COPY = Path(__file__).parent.parent / 'interfaces' / 'upstream' / 'control_msgs'
FILES = ('action/FollowJointTrajectory.action', 'msg/JointTolerance.msg',
         'msg/JointComponentTolerance.msg')
ACTION = 'control_msgs/action/FollowJointTrajectory'
# Hashes in a generated header of control_msgs 5.x/6.2 (before the feedback's index fields).
PUBLISHED_BEFORE_INDEX = {
    f'{ACTION}_Goal': 'RIHS01_8a9060704b269608f5a340934cc26e66869dd14bdac29e2e7fd9ec8b9882d205',
    f'{ACTION}_Result':
        'RIHS01_8002e99ed2c14c6faa522f2a93c26d744c5982f254f9e98ff9c6f19789bdb220',
    f'{ACTION}_Feedback':
        'RIHS01_3fd0aaecf71725121ae1ff7f01098a5e0da581e672be18a6b2c286cb43d96b49',
}
DEPENDENCIES = ('trajectory_msgs', 'geometry_msgs', 'std_msgs', 'builtin_interfaces',
                'action_msgs', 'unique_identifier_msgs', 'service_msgs')
# Where a publisher's endpoint shows up in its own graph cache: well within this [s].
GRAPH_WAIT = 5.0


def upstream_type_hashes(tmp_path: Path) -> dict[str, str]:
    """RIHS01 hashes of upstream's control_msgs types (by type name), computed as
    rosidl_generate_interfaces does."""
    idl_dir = tmp_path / 'idl'
    tuples = []
    for relative in FILES:
        folder = idl_dir / Path(relative).parent
        folder.mkdir(parents=True, exist_ok=True)
        convert = convert_action_to_idl if relative.endswith('.action') else convert_msg_to_idl
        convert(FIXTURE_PACKAGE, 'control_msgs', Path(relative), folder)
        tuples.append(f'{idl_dir}:{Path(relative).with_suffix(".idl")}')
    arguments = tmp_path / 'arguments.json'
    arguments.write_text(json.dumps({
        'package_name': 'control_msgs',
        'output_dir': str(tmp_path / 'out'),
        'idl_tuples': tuples,
        'include_paths': [f'{name}:{get_package_share_directory(name)}'
                          for name in DEPENDENCIES],
    }))
    hashes = {}
    for generated in generate_type_hash(str(arguments)):
        for entry in json.loads(Path(generated).read_text())['type_hashes']:
            hashes[entry['type_name']] = entry['hash_string']
    return hashes


@pytest.mark.parametrize('relative', FILES)
def test_our_copies_of_the_definitions_are_upstreams(relative):
    assert (OUR_COPY / relative).read_bytes() == (FIXTURE_PACKAGE / relative).read_bytes()


def test_the_built_types_have_upstreams_fields():
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointTolerance

    assert JointTolerance.get_fields_and_field_types() == {
        'name': 'string', 'position': 'double', 'velocity': 'double', 'acceleration': 'double'}
    assert FollowJointTrajectory.Result.get_fields_and_field_types() == {
        'error_code': 'int32', 'error_string': 'string'}
    assert FollowJointTrajectory.Feedback.get_fields_and_field_types()['index'] == 'int32'
    assert (FollowJointTrajectory.Result.SUCCESSFUL, FollowJointTrajectory.Result.INVALID_GOAL,
            FollowJointTrajectory.Result.INVALID_JOINTS,
            FollowJointTrajectory.Result.OLD_HEADER_TIMESTAMP,
            FollowJointTrajectory.Result.PATH_TOLERANCE_VIOLATED,
            FollowJointTrajectory.Result.GOAL_TOLERANCE_VIOLATED) == (0, -1, -2, -3, -4, -5)


def test_goal_and_result_hashes_are_the_published_ones(tmp_path):
    hashes = upstream_type_hashes(tmp_path)
    for name in (f'{ACTION}_Goal', f'{ACTION}_Result'):
        assert hashes[name] == PUBLISHED_BEFORE_INDEX[name], name
    # 6.3.0 added the feedback's index fields: Kilted's feedback is another type.
    assert hashes[f'{ACTION}_Feedback'] != PUBLISHED_BEFORE_INDEX[f'{ACTION}_Feedback']


def test_the_hash_advertised_on_the_graph_is_upstreams(tmp_path, ros_context):
    import rclpy
    from control_msgs.action import FollowJointTrajectory
    from rclpy.action import ActionServer

    expected = upstream_type_hashes(tmp_path)[f'{ACTION}_FeedbackMessage']
    node = rclpy.create_node('control_msgs_hash_probe', context=ros_context)
    try:
        server = ActionServer(node, FollowJointTrajectory, 'probe/follow_joint_trajectory',
                              execute_callback=lambda handle: FollowJointTrajectory.Result())
        topic = 'probe/follow_joint_trajectory/_action/feedback'
        deadline = time.monotonic() + GRAPH_WAIT
        infos = []
        while not infos and time.monotonic() < deadline:
            infos = node.get_publishers_info_by_topic(topic)
            time.sleep(0.05)
        assert infos, 'the feedback publisher never showed up in the graph'
        assert infos[0].topic_type == f'{ACTION}_FeedbackMessage'
        assert str(infos[0].topic_type_hash) == expected
        server.destroy()
    finally:
        node.destroy_node()
