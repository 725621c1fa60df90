"""The handle_detector node: point clouds in, handles out (HandleArray + MarkerArray).

Subscribes to a PointCloud2 in any frame that TF (``tf`` / ``tf_static`` in the node's
namespace, see ros/tf_buffer.py) connects to the base frame, or, when TF does not know it,
that the robot's URDF fixes relative to the base (e.g. the head camera's
``camera_depth_optical_frame``); transforms it into the base frame, runs
``ar601m_grasp.perception.detect_handles`` and publishes the handles and their markers.
Service ``detect_handles`` (ar601m_grasp_interfaces/srv/DetectHandles) runs the detector on
the latest received cloud or on one given in the request, and publishes its answer on the
handles topic too, so that a listener (the arm_planner, which takes the object to grasp from
that topic) sees the handles a grasp was planned for even when ``detect_on_receive`` is off.
Only the newest cloud is kept (a queue of one): a detection slower than the cloud rate skips
clouds instead of working through stale ones; the subscription is best effort, so that it
matches camera drivers (sensor-data QoS) and reliable publishers alike (ros/qos.py), unless
``cloud_reliable`` asks for reliable publishers only. Parameters: every field of
HandleDetectorConfig (config/handle_detector.yaml) plus the node's topics and frames.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np
from ar601m_grasp_interfaces.msg import HandleArray
from ar601m_grasp_interfaces.srv import DetectHandles
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from ar601m_grasp.errors import GraspError, InvalidInputError
from ar601m_grasp.perception import HandleDetectorConfig, detect_handles
from ar601m_grasp.perception.allocator import retain_freed_memory
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.ros.conversions import msg_to_cloud
from ar601m_grasp.ros.handle_msgs import handles_to_markers, handles_to_msg
from ar601m_grasp.ros.parameters import declare_from_dataclass, read_config
from ar601m_grasp.ros.qos import cloud_subscription_qos
from ar601m_grasp.ros.safe_callbacks import service_callback, subscription_callback
from ar601m_grasp.ros.spin import run_node
from ar601m_grasp.ros.tf_buffer import TransformBuffer, listen

NODE_NAME = 'handle_detector'


@dataclass(frozen=True)
class HandleDetectorNodeConfig:
    """The node's own parameters (the detector's are HandleDetectorConfig's)."""

    cloud_topic: str = field(default='camera/depth/points', metadata={
        'description': 'PointCloud2 topic to detect handles in', 'read_only': True})
    handles_topic: str = field(default='handles', metadata={
        'description': 'HandleArray topic the handles are published on', 'read_only': True})
    markers_topic: str = field(default='handle_markers', metadata={
        'description': 'MarkerArray topic for RViz/Foxglove', 'read_only': True})
    service: str = field(default='detect_handles', metadata={
        'description': 'DetectHandles service name', 'read_only': True})
    base_frame: str = field(default='base_link', metadata={
        'description': 'frame the handles are given in (the robot model root)',
        'read_only': True})
    urdf_path: str = field(default='', metadata={
        'description': 'robot URDF with the camera frames (empty: the shipped AR-601M)',
        'read_only': True})
    cloud_reliable: bool = field(default=False, metadata={
        'description': 'subscribe reliably: matches reliable cloud publishers only (lost '
                       'fragments are resent, e.g. over a lossy link); false (default): best '
                       'effort, matches best-effort (sensor-data QoS) and reliable publishers',
        'read_only': True})
    detect_on_receive: bool = field(default=True, metadata={
        'description': 'run the detector on every received cloud (else only on request)'})


class CloudFrames:
    """Transforms of cloud frames into the base frame: from TF (``tf`` / ``tf_static``),
    else, for a frame the URDF fixes to the base, from the URDF."""

    def __init__(self, model: RobotModel, base_frame: str,
                 tf: TransformBuffer | None = None) -> None:
        self._model = model
        self._base = base_frame
        self.tf = tf if tf is not None else TransformBuffer()
        self._cache: dict[str, np.ndarray] = {base_frame: np.eye(4)}
        self._rest = np.clip(np.zeros(model.n_arm), model.arm_lower, model.arm_upper)

    def transform_to_base(self, frame: str) -> np.ndarray:
        """T_base_frame (4x4): TF's latest when TF connects the frame to the base, else the
        URDF's for a frame fixed to the base; InvalidInputError naming the known frames."""
        frame = frame.lstrip('/')
        if frame != self._base and self.tf.can_transform(self._base, frame):
            return self.tf.lookup(self._base, frame)
        if frame not in self._cache:
            if not frame or not self._model.pin_model.existFrame(frame):
                raise InvalidInputError(
                    f"cloud frame '{frame}' is unknown; valid: '{self._base}', a frame TF "
                    f'connects to it (TF knows {self.tf.frames()}), or a frame of '
                    f'{self._model.path.name} fixed to it, such as camera_depth_optical_frame')
            moved = self._model.forward_kinematics(self._rest + 0.1, frame)
            here = self._model.forward_kinematics(self._rest, frame)
            if not np.allclose(moved, here, atol=1e-9):
                raise InvalidInputError(f"cloud frame '{frame}' moves with the arm and TF does "
                                        f"not connect it to '{self._base}'; without TF, clouds "
                                        'must come from a sensor fixed to the robot base')
            self._cache[frame] = here
        return self._cache[frame]


class HandleDetectorNode(Node):
    """Adapter: PointCloud2 -> detect_handles -> HandleArray + MarkerArray."""

    # The config dataclass its parameter file (graph.NodeSpec.params_file) mirrors.
    PARAMETERS: type = HandleDetectorConfig

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.node_config = declare_from_dataclass(self, HandleDetectorNodeConfig)
        declare_from_dataclass(self, HandleDetectorConfig)
        model = RobotModel(self.node_config.urdf_path or None)
        self.frames = CloudFrames(model, self.node_config.base_frame)
        listen(self, self.frames.tf, callback_group=MutuallyExclusiveCallbackGroup())
        self._latest: PointCloud2 | None = None
        self._lock = threading.Lock()  # one detection at a time; the latest cloud is shared
        group = MutuallyExclusiveCallbackGroup()
        self.handles_pub = self.create_publisher(HandleArray, self.node_config.handles_topic, 10)
        self.markers_pub = self.create_publisher(MarkerArray, self.node_config.markers_topic, 10)
        self.create_subscription(
            PointCloud2, self.node_config.cloud_topic, self._on_cloud,
            cloud_subscription_qos(reliable=self.node_config.cloud_reliable),
            callback_group=group)
        self.create_service(DetectHandles, self.node_config.service, self._on_request,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(f'ready: {self.node_config.cloud_topic} -> '
                               f'{self.node_config.handles_topic}, service '
                               f'{self.node_config.service}')

    def detect(self, cloud: PointCloud2) -> tuple[HandleArray, float]:
        """Handles of one cloud (raises GraspError subclasses on bad input) and the time [s]."""
        started = time.perf_counter()
        points = msg_to_cloud(cloud)
        T_base_cloud = self.frames.transform_to_base(cloud.header.frame_id)
        flat = points.reshape(-1, 3).astype(np.float64)
        points_base = flat @ T_base_cloud[:3, :3].T + T_base_cloud[:3, 3]
        config = read_config(self, HandleDetectorConfig)
        with self._lock:
            handles = detect_handles(points_base, config)
        header = Header(stamp=cloud.header.stamp, frame_id=self.node_config.base_frame)
        result = handles_to_msg(handles, header)
        self.markers_pub.publish(handles_to_markers(handles, header))
        return result, time.perf_counter() - started

    @subscription_callback
    def _on_cloud(self, cloud: PointCloud2) -> None:
        self._latest = cloud
        if not read_config(self, HandleDetectorNodeConfig).detect_on_receive:
            return
        try:
            handles, seconds = self.detect(cloud)
        except GraspError as exc:
            self.get_logger().warning(f'cloud rejected: {type(exc).__name__}: {exc}')
            return
        self.handles_pub.publish(handles)
        self.get_logger().debug(f'{len(handles.handles)} handle(s) in {seconds * 1e3:.0f} ms')

    @service_callback  # any failure is answered: success = false and the reason
    def _on_request(self, request: DetectHandles.Request,
                    response: DetectHandles.Response) -> DetectHandles.Response:
        cloud = self._latest if request.use_latest else request.cloud
        if cloud is None:
            response.success = False
            response.message = (f'no cloud received yet on {self.node_config.cloud_topic}; '
                                'send one in the request (use_latest = false)')
            return response
        response.handles, response.detection_time = self.detect(cloud)
        self.handles_pub.publish(response.handles)
        count = len(response.handles.handles)
        response.success = True
        response.message = (f'{count} handle(s) found' if count else
                            'no graspable handle in the cloud')
        return response


def main(args: list[str] | None = None) -> int:
    """``ros2 run ar601m_grasp handle_detector``: spin the node until Ctrl-C."""
    retain_freed_memory()  # a frame's temporaries are reused, not faulted in again
    return run_node(HandleDetectorNode, args)
