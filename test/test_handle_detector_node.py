"""The handle_detector node in-process: clouds in the camera frame in, handles out; bad input."""

import numpy as np
import pytest
from ar601m_grasp_interfaces.msg import HandleArray
from ar601m_grasp_interfaces.srv import DetectHandles
from conftest import spin_until
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

from ar601m_grasp.experiments.synthetic import TabletopScene, render_scene, upright_cylinder
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.ros.conversions import cloud_to_msg
from ar601m_grasp.ros.handle_detector_node import HandleDetectorNode

BOTTLE_XY = (0.35, -0.25)
BOTTLE_RADIUS = 0.0325


@pytest.fixture
def camera_cloud(robot_model: RobotModel) -> PointCloud2:
    """A bottle-like cylinder seen by the URDF's head camera, as the sim would publish it."""
    T_base_optical = robot_model.forward_kinematics(np.zeros(7), 'camera_depth_optical_frame')
    scene = TabletopScene(objects=(upright_cylinder(BOTTLE_XY, BOTTLE_RADIUS, 0.15),))
    points_base = render_scene(scene, T_base_optical=T_base_optical, seed=3).points
    flat = points_base.reshape(-1, 3)
    T_optical_base = np.linalg.inv(T_base_optical)
    points_optical = (flat @ T_optical_base[:3, :3].T + T_optical_base[:3, 3]).reshape(
        points_base.shape)
    return cloud_to_msg(points_optical.astype(np.float32),
                        frame_id='camera_depth_optical_frame', stamp=1.0)


@pytest.fixture
def detector(ros_executor):
    node = HandleDetectorNode(context=ros_executor.context)
    ros_executor.add_node(node)
    client_node = rclpy_node(ros_executor, 'detector_test_client')
    return node, client_node


def rclpy_node(executor, name):
    from rclpy.node import Node

    node = Node(name, context=executor.context)
    executor.add_node(node)
    return node


def call(executor, client, request, timeout=30.0):
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(request)
    assert spin_until(executor, future.done, timeout)
    return future.result()


def test_published_cloud_gives_the_bottle_handle(ros_executor, detector, camera_cloud):
    node, client_node = detector
    received: list[HandleArray] = []
    markers: list[MarkerArray] = []
    client_node.create_subscription(HandleArray, 'handles', received.append, 10)
    client_node.create_subscription(MarkerArray, 'handle_markers', markers.append, 10)
    publisher = client_node.create_publisher(PointCloud2, 'camera/depth/points', 10)
    assert spin_until(ros_executor, lambda: publisher.get_subscription_count() > 0, 5.0)
    publisher.publish(camera_cloud)
    assert spin_until(ros_executor, lambda: bool(received) and bool(markers), 30.0)
    best = received[0].handles[0]
    assert received[0].header.frame_id == 'base_link'
    assert best.radius == pytest.approx(BOTTLE_RADIUS, abs=0.002)
    assert np.hypot(best.center.x - BOTTLE_XY[0], best.center.y - BOTTLE_XY[1]) < 0.005
    assert abs(best.axis.z) > 0.99
    assert len(markers[0].markers) >= 3

    # The same cloud again through the service, as the latest one received.
    client = client_node.create_client(DetectHandles, 'detect_handles')
    answer = call(ros_executor, client, DetectHandles.Request(use_latest=True))
    assert answer.success, answer.message
    assert answer.handles.handles[0].radius == pytest.approx(best.radius, abs=1e-9)
    assert answer.detection_time > 0.0


def test_bad_clouds_are_failed_answers_and_the_node_keeps_running(ros_executor, detector,
                                                                  camera_cloud):
    node, client_node = detector
    client = client_node.create_client(DetectHandles, 'detect_handles')
    answer = call(ros_executor, client, DetectHandles.Request(use_latest=True))
    assert not answer.success and 'no cloud received yet' in answer.message

    unknown = cloud_to_msg(np.zeros((10, 3), np.float32), frame_id='kitchen_camera', stamp=0.0)
    answer = call(ros_executor, client, DetectHandles.Request(use_latest=False, cloud=unknown))
    assert not answer.success and "'kitchen_camera' is unknown" in answer.message

    moving = cloud_to_msg(np.zeros((10, 3), np.float32), frame_id='r_palm', stamp=0.0)
    answer = call(ros_executor, client, DetectHandles.Request(use_latest=False, cloud=moving))
    assert not answer.success and 'moves with the arm' in answer.message

    nan_cloud = cloud_to_msg(np.full((48, 64, 3), np.nan, np.float32),
                             frame_id='camera_depth_optical_frame', stamp=0.0)
    answer = call(ros_executor, client, DetectHandles.Request(use_latest=False, cloud=nan_cloud))
    assert not answer.success and 'PerceptionError' in answer.message

    wrong_fields = PointCloud2(header=camera_cloud.header, height=1, width=2, point_step=4,
                               row_step=8, data=bytes(8))
    answer = call(ros_executor, client, DetectHandles.Request(use_latest=False,
                                                              cloud=wrong_fields))
    assert not answer.success and 'PerceptionError' in answer.message

    answer = call(ros_executor, client, DetectHandles.Request(use_latest=False,
                                                              cloud=camera_cloud))
    assert answer.success and len(answer.handles.handles) >= 1  # still working


def test_a_cloud_in_a_frame_only_tf_knows_gives_the_same_handles(ros_executor, detector,
                                                                   robot_model):
    """A static transform of our own (base_link -> test_camera) on tf_static: the cloud in
    test_camera is accepted and gives the handles of the same points in base_link."""
    from geometry_msgs.msg import TransformStamped
    from scipy.spatial.transform import Rotation
    from tf2_msgs.msg import TFMessage

    from ar601m_grasp.ros.conversions import matrix_to_transform
    from ar601m_grasp.ros.tf_buffer import LATCHED_QOS

    node, client_node = detector
    # Looking down at the table from the front-left, 1 m up: no frame of the URDF.
    T_base_camera = np.eye(4)
    T_base_camera[:3, :3] = Rotation.from_euler('xyz', [np.pi - 0.6, 0.0, -2.2]).as_matrix()
    T_base_camera[:3, 3] = (1.0, 0.6, 0.7)
    scene = TabletopScene(objects=(upright_cylinder(BOTTLE_XY, BOTTLE_RADIUS, 0.15),))
    points_base = render_scene(scene, T_base_optical=robot_model.forward_kinematics(
        np.zeros(7), 'camera_depth_optical_frame'), seed=3).points.astype(np.float32)
    flat = points_base.reshape(-1, 3).astype(np.float64)
    T_camera_base = np.linalg.inv(T_base_camera)
    points_camera = (flat @ T_camera_base[:3, :3].T + T_camera_base[:3, 3]).reshape(
        points_base.shape).astype(np.float32)
    client = client_node.create_client(DetectHandles, 'detect_handles')
    in_camera = cloud_to_msg(points_camera, frame_id='test_camera', stamp=1.0)

    # Before any TF: the frame is unknown, and the error says what TF and the URDF know.
    answer = call(ros_executor, client, DetectHandles.Request(use_latest=False, cloud=in_camera))
    assert not answer.success and "'test_camera' is unknown" in answer.message
    assert 'TF knows []' in answer.message

    static = TransformStamped(child_frame_id='test_camera',
                              transform=matrix_to_transform(T_base_camera))
    static.header.frame_id = 'base_link'
    publisher = client_node.create_publisher(TFMessage, 'tf_static', LATCHED_QOS)
    publisher.publish(TFMessage(transforms=[static]))
    assert spin_until(ros_executor, lambda: node.frames.tf.can_transform(
        'base_link', 'test_camera'), 10.0)

    from_camera = call(ros_executor, client, DetectHandles.Request(use_latest=False,
                                                                   cloud=in_camera))
    assert from_camera.success, from_camera.message
    in_base = cloud_to_msg(points_base, frame_id='base_link', stamp=1.0)
    from_base = call(ros_executor, client, DetectHandles.Request(use_latest=False,
                                                                 cloud=in_base))
    assert from_base.success, from_base.message
    assert len(from_camera.handles.handles) == len(from_base.handles.handles) >= 1
    for a, b in zip(from_camera.handles.handles, from_base.handles.handles):
        assert a.radius == pytest.approx(b.radius, abs=1e-4)
        assert np.allclose([a.center.x, a.center.y, a.center.z],
                           [b.center.x, b.center.y, b.center.z], atol=1e-4)
    best = from_camera.handles.handles[0]
    assert best.radius == pytest.approx(BOTTLE_RADIUS, abs=0.002)
    assert np.hypot(best.center.x - BOTTLE_XY[0], best.center.y - BOTTLE_XY[1]) < 0.005
    # The URDF's camera frame still works when TF does not know it (the fallback).
    assert not node.frames.tf.can_transform('base_link', 'camera_depth_optical_frame')

