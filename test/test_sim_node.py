"""The ``sim`` node in-process: cloud, CameraInfo, joint states, /clock, reset (and the cloud
it renders at once), ground truth, the trajectory action, and bad input answered with failures
while the node keeps running; the GUI parameter reaching SimWorld, which without a display
fails with the reason (in the node, and as a process that exits instead of hanging)."""

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import spin_until

pytest.importorskip('ar601m_grasp_interfaces')

import rclpy  # noqa: E402
from ar601m_grasp_interfaces.srv import GetGroundTruth, ResetScene  # noqa: E402
from control_msgs.action import FollowJointTrajectory  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from ar601m_grasp.errors import SimulationError  # noqa: E402
from ar601m_grasp.robot.model import RobotModel  # noqa: E402
from ar601m_grasp.ros.conversions import (  # noqa: E402
    msg_to_cloud,
    pick_joint_positions,
    pose_stamped_to_matrix,
    seconds_to_duration,
    time_to_seconds,
)
from ar601m_grasp.ros.graph import params_arguments, select  # noqa: E402
from ar601m_grasp.ros.sim_node import SimNode  # noqa: E402
from ar601m_grasp.scene import TABLE_TOP_Z_M  # noqa: E402
from ar601m_grasp.sim.world import SimWorld  # noqa: E402

pytestmark = pytest.mark.slow

WIDTH, HEIGHT = 160, 120  # a small render keeps the test quick; the layout is the same
TIMEOUT = 20.0  # [s]


@pytest.fixture
def graph(ros_context, ros_executor):
    """(executor, sim node, client node) on the test's own context."""
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('kinect.width', value=WIDTH), Parameter('kinect.height', value=HEIGHT),
        Parameter('cloud_rate', value=5.0), Parameter('joint_state_rate', value=50.0)])
    client = rclpy.create_node('sim_test_client', context=ros_context)
    ros_executor.add_node(sim)
    ros_executor.add_node(client)
    return ros_executor, sim, client


def _call(executor, client_node, service_type, name, request):
    client = client_node.create_client(service_type, name)
    assert spin_until(executor, client.service_is_ready, TIMEOUT), f'{name} not available'
    future = client.call_async(request)
    assert spin_until(executor, future.done, TIMEOUT), f'{name} did not answer'
    return future.result()


def _execute(executor, client_node, trajectory: JointTrajectory):
    action = ActionClient(client_node, FollowJointTrajectory,
                          'arm_controller/follow_joint_trajectory')
    assert spin_until(executor, action.server_is_ready, TIMEOUT)
    sent = action.send_goal_async(FollowJointTrajectory.Goal(trajectory=trajectory))
    assert spin_until(executor, sent.done, TIMEOUT)
    goal_handle = sent.result()
    assert goal_handle.accepted
    result = goal_handle.get_result_async()
    assert spin_until(executor, result.done, TIMEOUT)
    return result.result().result


def _trajectory(names, times, positions) -> JointTrajectory:
    msg = JointTrajectory(joint_names=list(names))
    for t, q in zip(times, positions):
        msg.points.append(JointTrajectoryPoint(positions=[float(v) for v in q],
                                               time_from_start=seconds_to_duration(t)))
    return msg


def test_publishes_an_organised_cloud_camera_info_and_joint_states(graph):
    executor, sim, client = graph
    received = {}
    client.create_subscription(PointCloud2, 'camera/depth/points',
                               lambda m: received.setdefault('cloud', m), qos_profile_sensor_data)
    client.create_subscription(CameraInfo, 'camera/depth/camera_info',
                               lambda m: received.setdefault('info', m), qos_profile_sensor_data)
    client.create_subscription(JointState, 'joint_states',
                               lambda m: received.setdefault('joints', m), 10)
    clocks: list[float] = []
    client.create_subscription(Clock, '/clock', lambda m: clocks.append(
        time_to_seconds(m.clock)), 10)
    assert spin_until(executor, lambda: len(received) == 3 and len(clocks) > 5, TIMEOUT), \
        sorted(received)
    cloud = received['cloud']
    assert (cloud.height, cloud.width) == (HEIGHT, WIDTH)
    assert cloud.header.frame_id == 'camera_depth_optical_frame'
    points = msg_to_cloud(cloud)
    finite = np.isfinite(points).all(axis=2)
    assert finite.mean() > 0.5  # the table and the floor fill most of the view
    assert np.all(points[finite][:, 2] >= sim.config.kinect.min_range_m - 0.01)
    info = received['info']
    assert (info.height, info.width) == (HEIGHT, WIDTH)
    np.testing.assert_allclose(np.reshape(info.k, (3, 3)), sim._kinect.intrinsics.matrix)
    joints = received['joints']
    model = RobotModel()
    assert set(joints.name) == {*model.arm_joint_names, *model.finger_joint_names}
    # /clock: the simulated time, which never goes back and has begun (0 means 'not set').
    assert clocks[0] > 0.0 and clocks == sorted(clocks) and clocks[-1] > clocks[0]


def test_reset_scene_and_ground_truth(graph):
    executor, _, client = graph
    response = _call(executor, client, ResetScene, 'reset_scene', ResetScene.Request(
        object='juice_box', use_pose=True, x=0.35, y=-0.25, yaw=0.4))
    assert response.success, response.message
    T_base_object = pose_stamped_to_matrix(response.object_pose, expected_frame='base_link')
    np.testing.assert_allclose(T_base_object[:3, 3], [0.35, -0.25, TABLE_TOP_Z_M], atol=0.01)
    yaw = np.arctan2(T_base_object[1, 0], T_base_object[0, 0])
    assert yaw == pytest.approx(0.4, abs=0.02)
    truth = _call(executor, client, GetGroundTruth, 'get_ground_truth',
                  GetGroundTruth.Request())
    assert truth.success, truth.message
    assert truth.object == 'juice_box'
    assert abs(truth.lift_height) < 0.005 and not truth.lifted
    assert np.isnan(truth.slip)
    # A random pose from a seed: the same seed gives the same pose.
    poses = []
    for _ in range(2):
        response = _call(executor, client, ResetScene, 'reset_scene', ResetScene.Request(
            object='bottle', random_pose=True, seed=7))
        assert response.success, response.message
        poses.append(pose_stamped_to_matrix(response.object_pose)[:3, 3])
    np.testing.assert_allclose(poses[0], poses[1], atol=1e-3)


def test_arm_trajectory_through_the_action_moves_the_joint_states(graph):
    executor, _, client = graph
    model = RobotModel()
    states = []
    client.create_subscription(JointState, 'joint_states', states.append, 10)
    assert spin_until(executor, lambda: bool(states), TIMEOUT)
    start = pick_joint_positions(states[-1], model.arm_joint_names)
    goal = start.copy()
    goal[0], goal[1] = start[0] - 0.4, start[1] + 0.3  # back and out: clear of the table
    middle = (start + goal) / 2
    result = _execute(executor, client, _trajectory(model.arm_joint_names, [0.5, 1.0],
                                                    [middle, goal]))
    assert result.error_code == FollowJointTrajectory.Result.SUCCESSFUL, result.error_string
    assert spin_until(executor, lambda: np.allclose(
        pick_joint_positions(states[-1], model.arm_joint_names), goal, atol=0.02), TIMEOUT)
    # The states passed through the middle on the way.
    pitch = [pick_joint_positions(s, model.arm_joint_names[:1])[0] for s in states]
    assert min(abs(p - middle[0]) for p in pitch) < 0.05


def test_bad_input_fails_with_a_message_and_the_node_keeps_running(graph, tmp_path):
    executor, _, client = graph
    two = tmp_path / 'two.urdf'
    two.write_text('<robot name="two"><link name="a"/><link name="b"/>'
                   '<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>'
                   '</robot>')
    broken = tmp_path / 'broken.urdf'
    broken.write_text('<robot name="broken"><link name=')
    requests = {
        'unknown object': ResetScene.Request(object='teapot'),
        'not well-formed': ResetScene.Request(object=str(broken), use_pose=True, x=0.3, y=-0.2),
        'single rigid body': ResetScene.Request(object=str(two), use_pose=True, x=0.3, y=-0.2),
        'off the table': ResetScene.Request(object='bottle', use_pose=True, x=1.2, y=-0.2),
    }
    for reason, request in requests.items():
        response = _call(executor, client, ResetScene, 'reset_scene', request)
        assert not response.success
        assert reason in response.message, response.message
    model = RobotModel()
    arm = list(model.arm_joint_names)
    codes = FollowJointTrajectory.Result
    bad = {
        "not arm_controller's": (_trajectory(['elbow', *arm[1:]], [1.0], [np.zeros(7)]),
                                 codes.INVALID_JOINTS),
        'increase strictly': (_trajectory(arm, [1.0, 0.5], [np.zeros(7), np.zeros(7)]),
                              codes.INVALID_GOAL),
    }
    for reason, (trajectory, code) in bad.items():
        result = _execute(executor, client, trajectory)
        assert result.error_code == code, result.error_string
        assert reason in result.error_string, result.error_string
    # Still alive, and the scene is the start-up bottle.
    truth = _call(executor, client, GetGroundTruth, 'get_ground_truth', GetGroundTruth.Request())
    assert truth.success and truth.object == 'bottle'


def test_a_reset_renders_a_cloud_of_the_new_scene_at_once(ros_context, ros_executor):
    # A cloud period far longer than the test: only the reset can have rendered the cloud.
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('kinect.width', value=WIDTH), Parameter('kinect.height', value=HEIGHT),
        Parameter('cloud_rate', value=0.01)])
    client = rclpy.create_node('sim_reset_client', context=ros_context)
    ros_executor.add_node(sim)
    ros_executor.add_node(client)
    clouds: list = []
    client.create_subscription(PointCloud2, 'camera/depth/points', clouds.append,
                               qos_profile_sensor_data)
    response = _call(ros_executor, client, ResetScene, 'reset_scene',
                     ResetScene.Request(object='cup'))
    assert response.success, response.message
    placed = time_to_seconds(response.object_pose.header.stamp)
    assert spin_until(ros_executor, lambda: bool(clouds), TIMEOUT), 'no cloud after the reset'
    assert time_to_seconds(clouds[0].header.stamp) >= placed
    assert (clouds[0].height, clouds[0].width) == (HEIGHT, WIDTH)


# --- the GUI ------------------------------------------------------------------------------------

def test_the_gui_parameter_reaches_simworld_which_needs_a_display(ros_context, monkeypatch):
    monkeypatch.delenv('DISPLAY', raising=False)
    with pytest.raises(SimulationError, match='GUI needs a display, but DISPLAY is not set'):
        SimWorld(gui=True)
    with pytest.raises(SimulationError, match='DISPLAY is not set'):
        SimNode(context=ros_context, parameter_overrides=[Parameter('gui', value=True)])
    world = SimWorld(gui=False)  # the default: headless, whatever DISPLAY says
    try:
        assert not world.gui and world.client >= 0
    finally:
        world.close()


def test_gui_is_read_only(graph):
    _, sim, _ = graph
    result = sim.set_parameters([Parameter('gui', value=True)])[0]
    assert not result.successful and 'read-only' in result.reason.lower().replace('_', '-')
    assert sim.get_parameter('gui').value is False


def test_a_sim_process_asked_for_the_gui_without_a_display_exits_with_the_reason(tmp_path):
    # The node as `ros2 run ar601m_grasp sim` runs it (the module's main, source tree).
    env = {k: v for k, v in os.environ.items() if k != 'DISPLAY'}
    command = [sys.executable, '-m', 'ar601m_grasp.ros.sim_node',
               *params_arguments(select(['sim'])), '-p', 'sim:gui:=true']
    started = time.monotonic()
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=60,
                          cwd=Path(__file__).resolve().parent.parent)
    output = done.stdout + done.stderr
    assert done.returncode == 1, output
    assert 'cannot start: SimulationError' in output and 'DISPLAY is not set' in output
    assert 'Traceback' not in output
    assert time.monotonic() - started < 60
