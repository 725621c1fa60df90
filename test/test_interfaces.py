"""Tests of the interface package ar601m_grasp_interfaces, built into the venv prefix.

The package must import with no environment variables set, serialise and deserialise its
messages (nested ones included), be found by ament_index_python, and carry a real service
call between two rclpy nodes.
"""

import os
import subprocess
import sys
from typing import Any

import pytest
from ament_index_python import get_resource
from ament_index_python.packages import get_package_share_directory
from ar601m_grasp_interfaces import action, msg, srv
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, Quaternion, Vector3
from rclpy.client import Client
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectoryPoint

PACKAGE = 'ar601m_grasp_interfaces'

MSG_NAMES = ('Cylinder', 'Handle', 'HandleArray', 'HandTarget', 'FingerSolution', 'StageTiming')
SRV_NAMES = (
    'DetectHandles',
    'ComputeHandTarget',
    'SolveFingers',
    'PlanArm',
    'ResetScene',
    'GetGroundTruth',
)
ACTION_NAMES = ('Grasp',)

SERVICE_TIMEOUT_S = 5.0  # discovery and one call on localhost take well under a second
SUBPROCESS_TIMEOUT_S = 60.0

# The contract other modules code against: field name -> rosidl type, as the brief defines it.
EXPECTED_FIELDS: dict[str, dict[str, str]] = {
    'Cylinder': {
        'center': 'geometry_msgs/Point',
        'axis': 'geometry_msgs/Vector3',
        'radius': 'double',
        'extent': 'double',
    },
    'Handle': {
        'header': 'std_msgs/Header',
        'kind': 'uint8',
        'center': 'geometry_msgs/Point',
        'axis': 'geometry_msgs/Vector3',
        'radius': 'double',
        'extent': 'double',
        'score': 'double',
        'box_size': 'geometry_msgs/Vector3',
        'box_orientation': 'geometry_msgs/Quaternion',
        'cylinders': f'sequence<{PACKAGE}/Cylinder>',
        'cluster_id': 'int32',
        'num_points': 'uint32',
        'object_span_min': 'double',
        'object_span_max': 'double',
        'object_parts': f'sequence<{PACKAGE}/ObjectPart>',
    },
    'ObjectPart': {'pose': 'geometry_msgs/Pose', 'size': 'geometry_msgs/Vector3'},
    'HandleArray': {'header': 'std_msgs/Header', 'handles': f'sequence<{PACKAGE}/Handle>'},
    'HandTarget': {
        'palm_target': 'geometry_msgs/PoseStamped',
        'palm_pregrasp': 'geometry_msgs/PoseStamped',
        'displacement': 'geometry_msgs/Vector3',
        'score': 'double',
        'reachable': 'boolean',
        'ik_solution': 'sensor_msgs/JointState',
    },
    'FingerSolution': {
        'finger_joints': 'sensor_msgs/JointState',
        'active_angles': 'sequence<double>',
        'thumb_index_distance': 'double',
        'distance_error': 'double',
        'force_closure': 'boolean',
        'epsilon': 'double',
        'contact_links': 'sequence<string>',
        'contact_points': 'sequence<geometry_msgs/Point>',
    },
    'StageTiming': {
        'stage': 'string',
        'seconds': 'double',
        'success': 'boolean',
        'message': 'string',
    },
}


# Field names, in order, of every service and action part (types: see the .srv/.action files).
EXPECTED_PARTS: dict[str, tuple[str, ...]] = {
    'DetectHandles.Request': ('use_latest', 'cloud'),
    'DetectHandles.Response': ('success', 'message', 'handles', 'detection_time'),
    'ComputeHandTarget.Request': ('handle', 'joint_state'),
    'ComputeHandTarget.Response': ('success', 'message', 'candidates', 'best', 'preshape'),
    'SolveFingers.Request': ('handle', 'friction', 'palm_pose'),
    'SolveFingers.Response': ('success', 'message', 'solution'),
    'PlanArm.Request': ('target', 'pregrasp', 'start_state', 'timeout', 'lift_height',
                        'use_handle', 'handle', 'ik_seed'),
    'PlanArm.Response': ('success', 'message', 'trajectory', 'goal_state', 'planning_time'),
    'ResetScene.Request': ('object', 'random_pose', 'seed', 'use_pose', 'x', 'y', 'yaw'),
    'ResetScene.Response': ('success', 'message', 'object_pose'),
    'GetGroundTruth.Request': (),
    'GetGroundTruth.Response': (
        'success',
        'message',
        'object',
        'object_pose',
        'palm_pose',
        'lift_height',
        'slip',
        'lifted',
    ),
    'Grasp.Goal': (
        'mode',
        'handle_index',
        'region_center',
        'region_radius',
        'lift',
        'timeout',
    ),
    'Grasp.Result': (
        'success',
        'message',
        'failed_stage',
        'handle',
        'target',
        'arm_trajectory',
        'fingers',
        'lift_height',
        'slip',
        'timings',
    ),
    'Grasp.Feedback': ('stage', 'progress', 'detail'),
}


def _results() -> list[tuple[str, Any]]:
    """Every service response and action result type, with a name for the test id."""
    out = [(f'{name}.Response', getattr(srv, name).Response) for name in SRV_NAMES]
    out += [(f'{name}.Result', getattr(action, name).Result) for name in ACTION_NAMES]
    return out


def test_every_interface_imports() -> None:
    for name in MSG_NAMES:
        assert hasattr(getattr(msg, name), 'get_fields_and_field_types'), name
    for name in SRV_NAMES:
        service = getattr(srv, name)
        assert hasattr(service, 'Request') and hasattr(service, 'Response'), name
    for name in ACTION_NAMES:
        act = getattr(action, name)
        assert all(hasattr(act, part) for part in ('Goal', 'Result', 'Feedback')), name


def test_imports_with_no_environment() -> None:
    """The venv's python finds the package, its libraries and rclpy with an empty env."""
    code = (
        'from ar601m_grasp_interfaces.msg import Handle\n'
        'from ar601m_grasp_interfaces.srv import PlanArm\n'
        'from ar601m_grasp_interfaces.action import Grasp\n'
        'from rclpy.serialization import serialize_message, deserialize_message\n'
        'h = Handle(num_points=7)\n'
        'assert deserialize_message(serialize_message(h), Handle) == h\n'
        'print(PlanArm.Request().timeout, Grasp.Goal.MODE_REGION)\n'
    )
    done = subprocess.run(
        [sys.executable, '-c', code],
        env={},
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_TIMEOUT_S,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ['0.0', '2']


def test_constants() -> None:
    assert (msg.Handle.KIND_CYLINDER, msg.Handle.KIND_BOX) == (0, 1)
    goal = action.Grasp.Goal
    assert (goal.MODE_BEST, goal.MODE_INDEX, goal.MODE_REGION) == (0, 1, 2)
    assert goal().mode == goal.MODE_BEST


@pytest.mark.parametrize('name', sorted(EXPECTED_FIELDS))
def test_message_fields(name: str) -> None:
    assert getattr(msg, name).get_fields_and_field_types() == EXPECTED_FIELDS[name]


@pytest.mark.parametrize('part', sorted(EXPECTED_PARTS))
def test_service_and_action_fields(part: str) -> None:
    interface, section = part.split('.')
    module = srv if hasattr(srv, interface) else action
    fields = getattr(getattr(module, interface), section).get_fields_and_field_types()
    assert tuple(fields) == EXPECTED_PARTS[part]


@pytest.mark.parametrize(('name', 'result_type'), _results(), ids=[n for n, _ in _results()])
def test_every_result_has_success_and_message(name: str, result_type: Any) -> None:
    fields = result_type.get_fields_and_field_types()
    assert fields.get('success') == 'boolean', name
    assert fields.get('message') == 'string', name


def _handle(*, seed: int) -> msg.Handle:
    """A box handle with two shells and every field off its default, varied by seed."""
    handle = msg.Handle(kind=msg.Handle.KIND_BOX, cluster_id=-seed, num_points=1000 + seed)
    handle.header.frame_id = 'camera_depth_optical_frame'
    handle.header.stamp.sec = 12 + seed
    handle.header.stamp.nanosec = 345
    handle.center = Point(x=0.4, y=-0.2 - 0.01 * seed, z=0.8)
    handle.axis = Vector3(x=0.0, y=0.6, z=0.8)
    handle.radius = 0.015
    handle.extent = 0.12
    handle.score = 0.75
    handle.box_size = Vector3(x=0.03, y=0.05, z=0.2)
    handle.box_orientation = Quaternion(x=0.0, y=0.0, z=0.38268343, w=0.92387953)
    handle.cylinders = [
        msg.Cylinder(
            center=Point(x=0.4, y=-0.2, z=0.75 + 0.01 * i),
            axis=handle.axis,
            radius=0.014 + 0.001 * i,
            extent=0.03,
        )
        for i in range(2)
    ]
    return handle


def test_handle_round_trip() -> None:
    handle = _handle(seed=1)
    data = serialize_message(handle)
    back = deserialize_message(data, msg.Handle)
    assert back == handle
    assert [c.radius for c in back.cylinders] == pytest.approx([0.014, 0.015])
    assert back.header.frame_id == 'camera_depth_optical_frame'
    assert back.cluster_id == -1
    assert back != _handle(seed=2)
    assert serialize_message(_handle(seed=2)) != data


def test_grasp_result_round_trip() -> None:
    result = action.Grasp.Result(success=False, message='no IK solution', failed_stage='plan')
    result.handle = _handle(seed=3)
    result.target.palm_target.header.frame_id = 'base_link'
    result.target.palm_target.pose.position = Point(x=0.35, y=-0.25, z=0.1)
    result.target.displacement = Vector3(x=0.01, y=-0.02, z=0.03)
    result.target.reachable = False
    result.arm_trajectory.joint_names = [f'r_arm_joint_{i}' for i in range(1, 8)]
    result.arm_trajectory.points = [
        JointTrajectoryPoint(positions=[0.1 * i] * 7, time_from_start=Duration(sec=i))
        for i in range(3)
    ]
    result.fingers.active_angles = [0.2, 0.4, 0.6, 0.8, 1.0]
    result.fingers.finger_joints.name = ['r_thumb_proximal', 'r_thumb_distal']
    result.fingers.finger_joints.position = [0.2, 0.3]
    result.fingers.contact_links = ['r_thumb_distal', 'r_index_distal']
    result.fingers.contact_points = [Point(x=0.1), Point(y=0.2)]
    result.fingers.force_closure = True
    result.fingers.epsilon = 0.05
    result.lift_height = 0.07
    result.slip = 0.004
    result.timings = [
        msg.StageTiming(stage='detect', seconds=0.8, success=True, message='2 handles'),
        msg.StageTiming(stage='plan', seconds=2.5, success=False, message='no IK solution'),
    ]
    back = deserialize_message(serialize_message(result), action.Grasp.Result)
    assert back == result
    assert [t.stage for t in back.timings] == ['detect', 'plan']
    assert back.arm_trajectory.points[2].time_from_start.sec == 2
    assert list(back.fingers.active_angles) == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0])
    assert back.handle.cylinders[1].radius == pytest.approx(0.015)


def test_ament_index_finds_package() -> None:
    share = get_package_share_directory(PACKAGE)
    assert os.path.isfile(os.path.join(share, 'package.xml'))
    content, _ = get_resource('rosidl_interfaces', PACKAGE)
    listed = set(content.split())
    expected = {f'msg/{n}.msg' for n in MSG_NAMES}
    expected |= {f'srv/{n}.srv' for n in SRV_NAMES}
    expected |= {f'action/{n}.action' for n in ACTION_NAMES}
    assert expected <= listed


def _solve(
    request: srv.SolveFingers.Request, response: srv.SolveFingers.Response
) -> srv.SolveFingers.Response:
    """A stand-in finger solver whose answer depends on every part of the request."""
    response.success = request.friction > 0.0
    response.message = f'closed on {request.handle.header.frame_id}'
    diameter = 2.0 * request.handle.radius
    response.solution.thumb_index_distance = diameter
    response.solution.contact_links = [f'shell_{i}' for i in range(len(request.handle.cylinders))]
    response.solution.contact_points = [c.center for c in request.handle.cylinders]
    return response


def test_service_call_between_nodes(
    ros_context: Context, ros_executor: MultiThreadedExecutor
) -> None:
    """A request crosses the middleware to a server node and its answer comes back in time.

    The context and executor (conftest.py) run on this run's own domain id, localhost only.
    """
    server = Node('test_interfaces_server', context=ros_context)
    caller = Node('test_interfaces_client', context=ros_context)
    ros_executor.add_node(server)
    ros_executor.add_node(caller)
    # The pid in the name keeps runs that share a domain id apart.
    name = f'solve_fingers_{os.getpid()}'
    server.create_service(srv.SolveFingers, name, _solve)
    client: Client[Any, Any] = caller.create_client(srv.SolveFingers, name)
    assert client.wait_for_service(timeout_sec=SERVICE_TIMEOUT_S)

    request = srv.SolveFingers.Request(handle=_handle(seed=4), friction=0.6)
    future = client.call_async(request)
    ros_executor.spin_until_future_complete(future, timeout_sec=SERVICE_TIMEOUT_S)
    assert future.done(), f'no answer within {SERVICE_TIMEOUT_S} s'
    response = future.result()
    assert response is not None
    assert response.success
    assert response.message == 'closed on camera_depth_optical_frame'
    assert response.solution.thumb_index_distance == pytest.approx(0.03)
    assert list(response.solution.contact_links) == ['shell_0', 'shell_1']
    assert response.solution.contact_points[1] == request.handle.cylinders[1].center
