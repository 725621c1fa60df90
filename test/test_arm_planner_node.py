"""The ``arm_planner`` node in-process: PlanArm answered with a timed JointTrajectory, bad input
answered with failures while the node keeps running, parameters from config/arm_planner.yaml."""

from pathlib import Path

import numpy as np
import pytest
import rclpy
from ar601m_grasp_interfaces.msg import Handle, HandleArray
from ar601m_grasp_interfaces.srv import PlanArm
from conftest import spin_until
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from test_planning import TABLE_TOP, top_grasp

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.ros.arm_planner_node import ArmPlannerNode, ArmPlannerNodeConfig
from ar601m_grasp.ros.conversions import (
    array_to_point,
    array_to_vector3,
    arrays_to_joint_state,
    matrix_to_pose_stamped,
    msg_to_trajectory,
    pick_joint_positions,
)
from ar601m_grasp.ros.parameter_schema import load_yaml_config

CONFIG = Path(__file__).resolve().parent.parent / 'config' / 'arm_planner.yaml'
TIMEOUT = 20.0  # [s] for the graph to answer
HANDLE = np.array([0.25, -0.06, TABLE_TOP + 0.08])
PSI = np.radians(-30.0)


@pytest.fixture
def graph(ros_context, ros_executor):
    node = ArmPlannerNode(context=ros_context)
    client_node = rclpy.create_node('arm_planner_test_client', context=ros_context)
    ros_executor.add_node(node)
    ros_executor.add_node(client_node)
    client = client_node.create_client(PlanArm, 'plan_arm')
    assert spin_until(ros_executor, client.service_is_ready, TIMEOUT)
    return ros_executor, node, client_node, client


def call(executor, client, request):
    future = client.call_async(request)
    assert spin_until(executor, future.done, TIMEOUT), 'plan_arm did not answer'
    return future.result()


def request_for(node, *, frame='base_link', start=None, timeout=0.0, lift=0.1):
    T = top_grasp(node.planner, HANDLE, PSI)
    request = PlanArm.Request(timeout=timeout, lift_height=lift)
    request.target = matrix_to_pose_stamped(T, frame_id=frame, stamp=0.0)
    names = node.model.arm_joint_names
    if start is not None:
        request.start_state = arrays_to_joint_state(names, np.asarray(start, float), stamp=0.0)
    return request, T


def test_plans_a_timed_trajectory(graph):
    executor, node, _, client = graph
    request, T = request_for(node, start=np.zeros(7))
    response = call(executor, client, request)
    assert response.success, response.message
    trajectory = msg_to_trajectory(response.trajectory)
    assert trajectory.joint_names == node.model.arm_joint_names
    assert len(trajectory.times) > 10
    np.testing.assert_allclose(trajectory.positions[0], np.zeros(7), atol=1e-12)
    assert trajectory.velocities is not None and trajectory.accelerations is not None
    assert response.trajectory.header.frame_id == 'base_link'
    q_goal = pick_joint_positions(response.goal_state, node.model.arm_joint_names)
    T_goal = node.model.forward_kinematics(q_goal)
    assert np.linalg.norm(T_goal[:3, 3] - T[:3, 3]) < 1e-4
    # The grasp is a point of the trajectory, where it is at rest.
    k = int(np.argmin(np.abs(trajectory.positions - q_goal).max(axis=1)))
    assert np.abs(trajectory.positions[k] - q_goal).max() < 1e-9
    assert not trajectory.velocities[k].any()
    assert 0.0 < response.planning_time < node.config.planner.timeout + 0.5


@pytest.mark.parametrize('change, words', [
    (dict(frame='camera_depth_optical_frame'), "expected 'base_link'"),
    (dict(start=np.full(7, 3.0)), 'outside the joint limits'),
    (dict(start=[0.0, 0.0, 0.0, 0.8, 0.0, 0.0, 0.0]), 'start state in collision'),
    (dict(timeout=-1.0), 'timeout'),
    (dict(lift=float('nan')), 'lift_height'),
])
def test_bad_requests_fail_and_the_node_keeps_running(graph, change, words):
    executor, node, _, client = graph
    request, _ = request_for(node, **({'start': np.zeros(7)} | change))
    response = call(executor, client, request)
    assert not response.success and words in response.message
    good, _ = request_for(node, start=np.zeros(7))
    assert call(executor, client, good).success


def test_nan_pose_and_missing_start_fail(graph):
    executor, node, _, client = graph
    request, _ = request_for(node, start=np.zeros(7))
    request.target.pose.position.x = float('nan')
    response = call(executor, client, request)
    assert not response.success and 'finite' in response.message
    request, _ = request_for(node)  # no start state, no joint_states yet
    response = call(executor, client, request)
    assert not response.success and 'start_state lacks joints' in response.message


def test_start_from_joint_states_and_object_from_handles(graph):
    executor, node, client_node, client = graph
    names = node.model.arm_joint_names
    states = client_node.create_publisher(JointState, 'joint_states', 10)
    handles = client_node.create_publisher(HandleArray, 'handles', 10)
    start = np.zeros(7)
    states.publish(arrays_to_joint_state(names, start, stamp=0.0))
    assert spin_until(executor, lambda: node._joint_state is not None, TIMEOUT)
    request, _ = request_for(node)  # the start comes from joint_states
    assert call(executor, client, request).success
    # A detected box handle around the target: it enters the scene and blocks the approach.
    block = Handle(kind=Handle.KIND_BOX, center=array_to_point(HANDLE), radius=0.1,
                   extent=0.2, box_size=array_to_vector3([0.3, 0.3, 0.25]))
    block.box_orientation.w = 1.0
    msg = HandleArray(handles=[block])
    msg.header.frame_id = 'base_link'
    handles.publish(msg)
    assert spin_until(executor, lambda: len(node._objects) == 1, TIMEOUT)
    response = call(executor, client, request)
    assert not response.success and 'object' in response.message


def test_parameter_file_matches_the_defaults():
    assert load_yaml_config(CONFIG, 'arm_planner', ArmPlannerNodeConfig) == \
        ArmPlannerNodeConfig()


def test_invalid_parameters_are_rejected(ros_context):
    with pytest.raises(InvalidInputError, match='planner.timeout'):
        ArmPlannerNode(context=ros_context,
                       parameter_overrides=[Parameter('planner.timeout', value=-1.0)])


def test_parameter_updates_apply_to_the_next_request(graph):
    executor, node, _, client = graph
    node.set_parameters([Parameter('planner.velocity_scale', value=0.5)])
    request, _ = request_for(node, start=np.zeros(7))
    response = call(executor, client, request)
    assert response.success
    trajectory = msg_to_trajectory(response.trajectory)
    limit = 0.5 * node.model.arm_velocity_limit
    assert np.all(np.abs(trajectory.velocities) <= limit + 1e-9)
    assert node.config.planner.velocity_scale == 0.5
