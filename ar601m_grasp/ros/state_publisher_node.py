"""The state_publisher node: the robot_state_publisher role, with Pinocchio FK.

Subscribes ``joint_states`` (sensor_msgs/JointState) and publishes, relative to the node's
namespace (so ``/robot1/tf`` under ``/robot1``, as tf2_ros nodes see it after the usual
remap):
  - ``tf`` (tf2_msgs/TFMessage): every moving joint's parent -> child transform, mimic joints
    included, stamped with the JointState's stamp, once per JointState;
  - ``tf_static`` (transient local): the fixed joints' transforms, once at start;
  - ``robot_description`` (std_msgs/String, transient local): the URDF text.
Joints of a JointState that the URDF does not have are ignored (a JointState may carry
another robot part's joints, as with robot_state_publisher), and so are mimic joints (they
are computed from their masters); positions are kept, so partial JointStates add up.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from ar601m_grasp.robot.link_transforms import JointTransforms, LinkTransform
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.ros.conversions import joint_state_to_arrays, matrices_to_transforms
from ar601m_grasp.ros.parameters import declare_from_dataclass
from ar601m_grasp.ros.safe_callbacks import subscription_callback
from ar601m_grasp.ros.spin import run_node
from ar601m_grasp.ros.tf_buffer import LATCHED_QOS, TF_QOS, TF_STATIC_TOPIC, TF_TOPIC

NODE_NAME = 'state_publisher'
# JointStates queued while a callback runs (each one replaces the positions it names).
JOINT_STATE_DEPTH = 10


@dataclass(frozen=True)
class StatePublisherNodeConfig:
    """The state_publisher's parameters."""

    urdf_path: str = field(default='', metadata={
        'description': 'robot URDF published and used for FK (empty: the shipped AR-601M)',
        'read_only': True})
    joint_states_topic: str = field(default='joint_states', metadata={
        'description': 'JointState topic the transforms are computed from', 'read_only': True})
    robot_description_topic: str = field(default='robot_description', metadata={
        'description': 'topic of the URDF text (std_msgs/String, transient local)',
        'read_only': True})


def transforms_to_msg(transforms: tuple[LinkTransform, ...], *, stamp) -> TFMessage:
    """A TFMessage of parent -> child transforms, all stamped ``stamp``."""
    message = TFMessage()
    converted = matrices_to_transforms(np.array([link.matrix for link in transforms])
                                       .reshape(-1, 4, 4))
    for link, transform in zip(transforms, converted):
        entry = TransformStamped(child_frame_id=link.child, transform=transform)
        entry.header.frame_id = link.parent
        entry.header.stamp = stamp
        message.transforms.append(entry)
    return message


class StatePublisherNode(Node):
    """Adapter: JointState -> JointTransforms -> /tf; fixed joints -> /tf_static."""

    # The config dataclass its parameter file (graph.NodeSpec.params_file) mirrors.
    PARAMETERS: type = StatePublisherNodeConfig

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.node_config = declare_from_dataclass(self, StatePublisherNodeConfig)
        model = RobotModel(self.node_config.urdf_path or None)
        self.transforms = JointTransforms(model)
        self._wanted = set(self.transforms.independent_joint_names)
        self._positions: dict[str, float] = {}
        self._lock = threading.Lock()  # JointStates may arrive on several threads
        self.tf_pub = self.create_publisher(TFMessage, TF_TOPIC, TF_QOS)
        self.tf_static_pub = self.create_publisher(TFMessage, TF_STATIC_TOPIC, LATCHED_QOS)
        self.description_pub = self.create_publisher(
            String, self.node_config.robot_description_topic, LATCHED_QOS)
        self.description_pub.publish(String(data=model.path.read_text()))
        self.tf_static_pub.publish(transforms_to_msg(
            self.transforms.fixed_transforms(), stamp=self.get_clock().now().to_msg()))
        self.create_subscription(JointState, self.node_config.joint_states_topic,
                                 self._on_joint_state, JOINT_STATE_DEPTH)
        self.get_logger().info(f'ready: {self.node_config.joint_states_topic} -> '
                               f'{self.tf_pub.topic_name}, {self.tf_static_pub.topic_name} and '
                               f'{self.description_pub.topic_name} for {model.path.name}')

    @subscription_callback
    def _on_joint_state(self, msg: JointState) -> None:
        names, positions = joint_state_to_arrays(msg)
        with self._lock:
            self._positions.update({name: float(value) for name, value
                                    in zip(names, positions) if name in self._wanted})
            moving = self.transforms.moving_transforms(self._positions)
        if moving:
            self.tf_pub.publish(transforms_to_msg(moving, stamp=msg.header.stamp))


def main(args: list[str] | None = None) -> int:
    """``ros2 run ar601m_grasp state_publisher``: spin the node until Ctrl-C."""
    return run_node(StatePublisherNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
