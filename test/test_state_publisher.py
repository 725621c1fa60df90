"""TF from joint_states: the per-joint transforms compose to RobotModel's FK (mimic joints
included); the state_publisher node publishes them on tf / tf_static with the URDF on
robot_description, in one process and as its own process under a namespace, where a
listener with only tf and tf_static finds camera_depth_optical_frame -> base_link."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('tf2_msgs')

import rclpy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from ar601m_grasp.errors import InvalidInputError, UrdfError  # noqa: E402
from ar601m_grasp.robot.link_transforms import JointTransforms  # noqa: E402
from ar601m_grasp.robot.model import AR601M_CAMERA_FRAME, RobotModel  # noqa: E402
from ar601m_grasp.ros.conversions import arrays_to_joint_state  # noqa: E402
from ar601m_grasp.ros.graph import process_command, select, spinning, start_in_process  # noqa: E402,E501
from ar601m_grasp.ros.parameters import load_yaml_config  # noqa: E402
from ar601m_grasp.ros.spin import MultiThreadedExecutor  # noqa: E402
from ar601m_grasp.ros.state_publisher_node import StatePublisherNodeConfig  # noqa: E402
from ar601m_grasp.ros.tf_buffer import (  # noqa: E402
    LATCHED_QOS,
    TransformBuffer,
    UnknownFrameError,
    listen,
)

BASE = 'base_link'
FK_TOLERANCE = 1e-9  # [m] and rotation-matrix entries: the same FK, two ways
MSG_TOLERANCE = 1e-6  # through a message: quaternion normalisation
STARTUP = 60.0  # a node process up and publishing [s]
WAIT = 20.0  # transforms arrive [s]
SEED = 14


def random_state(model: RobotModel, rng: np.random.Generator):
    """(q_arm, finger_active, {joint: position}) within the limits [rad]."""
    q_arm = model.random_arm_configuration(rng)
    active = rng.uniform(model.finger_lower, model.finger_upper)
    positions = dict(zip(model.arm_joint_names, q_arm)) | dict(
        zip(model.finger_active_names, active))
    return q_arm, active, positions


def checked_frames(model: RobotModel) -> list[str]:
    """The palm, every fingertip (their chains hold mimic joints) and the camera."""
    return [model.palm_frame, *(f.tip_frame for f in model.fingers), AR601M_CAMERA_FRAME]


# --- the core: per-joint transforms ------------------------------------------------------------

def test_joint_transforms_compose_to_the_models_fk(robot_model):
    transforms = JointTransforms(robot_model)
    rng = np.random.default_rng(SEED)
    for _ in range(5):
        q_arm, active, positions = random_state(robot_model, rng)
        buffer = TransformBuffer()
        for link in transforms.fixed_transforms():
            buffer.set_transform(link.parent, link.child, link.matrix, static=True)
        moving = transforms.moving_transforms(positions)
        # Every moving joint, mimic ones too: all their masters are known.
        assert {t.joint for t in moving} == set(transforms.moving_joint_names)
        assert set(robot_model.mimic) <= {t.joint for t in moving}
        for link in moving:
            buffer.set_transform(link.parent, link.child, link.matrix, static=False)
        for frame in checked_frames(robot_model):
            np.testing.assert_allclose(
                buffer.lookup(BASE, frame),
                robot_model.forward_kinematics(q_arm, frame, active), atol=FK_TOLERANCE)


def test_joints_without_a_known_position_are_left_out(robot_model):
    transforms = JointTransforms(robot_model)
    arm_only = {name: 0.1 for name in robot_model.arm_joint_names}
    joints = {t.joint for t in transforms.moving_transforms(arm_only)}
    assert joints == set(robot_model.arm_joint_names)
    assert transforms.moving_transforms({}) == ()
    with pytest.raises(InvalidInputError, match="not independent moving joints.*'r_elbow"):
        transforms.moving_transforms({'gripper_joint': 0.0})
    mimic = next(iter(robot_model.mimic))
    with pytest.raises(InvalidInputError, match=mimic):
        transforms.moving_transforms({mimic: 0.0})
    with pytest.raises(InvalidInputError, match='not finite'):
        transforms.moving_transforms({robot_model.arm_joint_names[0]: float('nan')})


def test_a_joint_type_without_one_position_is_refused(tmp_path):
    text = Path(RobotModel().path).read_text().replace(
        '<joint name="camera_mount" type="fixed"', '<joint name="camera_mount" type="floating"')
    assert 'type="floating"' in text
    path = tmp_path / 'floating.urdf'
    path.write_text(text)
    with pytest.raises(UrdfError, match='camera_mount.*supported: fixed'):
        JointTransforms(RobotModel(path))


def test_batched_transform_conversion_is_the_one_by_one_one():
    from ar601m_grasp.ros.conversions import matrices_to_transforms, matrix_to_transform

    rng = np.random.default_rng(SEED + 3)
    model = RobotModel()
    Ts = np.array([model.forward_kinematics(model.random_arm_configuration(rng), frame)
                   for frame in checked_frames(model)])
    for batched, T in zip(matrices_to_transforms(Ts), Ts):
        assert batched == matrix_to_transform(T)
    assert matrices_to_transforms(np.zeros((0, 4, 4))) == []
    sheared = Ts.copy()
    sheared[1, 0, 1] += 0.1
    with pytest.raises(InvalidInputError, match='not all rigid'):
        matrices_to_transforms(sheared)
    with pytest.raises(InvalidInputError, match=r'shape \(n, 4, 4\)'):
        matrices_to_transforms(np.eye(4))


# --- the buffer ----------------------------------------------------------------------------------

def test_the_buffer_inverts_chains_and_names_unknown_and_unconnected_frames():
    buffer = TransformBuffer()
    T_a_b = np.eye(4)
    T_a_b[:3, 3] = (1.0, 2.0, 3.0)
    T_b_c = np.eye(4)
    T_b_c[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    buffer.set_transform('a', 'b', T_a_b, static=True)
    buffer.set_transform('/b', 'c', T_b_c, static=False)
    np.testing.assert_allclose(buffer.lookup('a', 'c'), T_a_b @ T_b_c)
    np.testing.assert_allclose(buffer.lookup('c', 'a'), np.linalg.inv(T_a_b @ T_b_c))
    np.testing.assert_allclose(buffer.lookup('c', 'c'), np.eye(4))
    assert buffer.frames() == ['a', 'b', 'c']
    assert buffer.has_dynamic()
    with pytest.raises(UnknownFrameError, match=r"'kinect' is unknown.*\['a', 'b', 'c'\]"):
        buffer.lookup('a', 'kinect')
    buffer.set_transform('x', 'y', np.eye(4), static=True)
    with pytest.raises(UnknownFrameError, match='not connected'):
        buffer.lookup('a', 'y')
    assert not buffer.can_transform('a', 'y')
    buffer.set_transform('c', 'a', np.eye(4), static=True)
    with pytest.raises(UnknownFrameError, match='loop'):
        buffer.lookup('x', 'b')
    with pytest.raises(InvalidInputError, match='4x4'):
        buffer.set_transform('a', 'b', np.eye(3), static=True)
    with pytest.raises(InvalidInputError, match='two different non-empty frames'):
        buffer.set_transform('a', '', np.eye(4), static=True)


# --- the node --------------------------------------------------------------------------------

class Listener:
    """A node with only tf / tf_static (and robot_description) in ``namespace``."""

    def __init__(self, context, namespace: str = '') -> None:
        self.node = rclpy.create_node('tf_listener_probe', namespace=namespace, context=context)
        self.buffer = TransformBuffer()
        listen(self.node, self.buffer)
        self.descriptions: list[str] = []
        self.node.create_subscription(String, 'robot_description',
                                      lambda msg: self.descriptions.append(msg.data), LATCHED_QOS)
        self.joint_states = self.node.create_publisher(JointState, 'joint_states', 10)

    def publish_until_found(self, model: RobotModel, q_arm, active, frames) -> dict:
        """Publish the joint state until every frame's transform to base_link matches its FK
        (the latest transforms: a match means these positions went through); the lookups."""
        state = arrays_to_joint_state(
            [*model.arm_joint_names, *model.finger_active_names],
            np.concatenate([q_arm, active]), stamp=self.node.get_clock().now().to_msg())
        expected = {f: model.forward_kinematics(q_arm, f, active) for f in frames}
        deadline = time.monotonic() + WAIT
        found: dict = {}
        while time.monotonic() < deadline:
            self.joint_states.publish(state)
            time.sleep(0.1)
            found = {f: self.buffer.lookup(BASE, f) for f in frames
                     if self.buffer.can_transform(BASE, f)}
            if len(found) == len(frames) and all(
                    np.allclose(found[f], expected[f], atol=MSG_TOLERANCE) for f in frames):
                break
        assert set(found) == set(frames), f'frames known to TF: {self.buffer.frames()}'
        for frame in frames:
            np.testing.assert_allclose(found[frame], expected[frame], atol=MSG_TOLERANCE,
                                       err_msg=frame)
        return found


def test_the_parameter_file_holds_the_defaults():
    from ar601m_grasp.paths import config_path

    (spec,) = select(['state_publisher'])
    assert load_yaml_config(config_path(spec.params_file), spec.name,
                            StatePublisherNodeConfig) == StatePublisherNodeConfig()


def test_in_one_process_tf_gives_the_cameras_and_the_hands_fk(robot_model):
    rng = np.random.default_rng(SEED + 1)
    q_arm, active, _ = random_state(robot_model, rng)
    with start_in_process(['state_publisher']) as graph:
        listener = Listener(graph.context)
        graph.add_node(listener.node)
        listener.publish_until_found(robot_model, q_arm, active, checked_frames(robot_model))
        assert listener.buffer.can_transform(BASE, AR601M_CAMERA_FRAME)
        assert listener.descriptions == [robot_model.path.read_text()]


def test_as_its_own_process_under_a_namespace_tf_alone_gives_the_camera(robot_model, tmp_path):
    from ament_index_python.packages import get_package_prefix

    if not os.environ.get('AMENT_PREFIX_PATH'):
        pytest.fail('AMENT_PREFIX_PATH is not set: run the tests with `make test`')
    (spec,) = select(['state_publisher'])
    launchers = Path(get_package_prefix('ar601m_grasp')) / 'lib' / 'ar601m_grasp'
    env = dict(os.environ, PYTHONUNBUFFERED='1',
               PATH=f'{Path(sys.executable).parent}:{os.environ.get("PATH", "")}')
    log = tmp_path / 'state_publisher.log'
    with open(log, 'w') as out:
        process = subprocess.Popen([*process_command(spec, launchers), '-r', '__ns:=/robot1'],
                                   stdout=out, stderr=subprocess.STDOUT, env=env)
    context = rclpy.context.Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    try:
        listener = Listener(context, namespace='/robot1')
        executor.add_node(listener.node)
        rng = np.random.default_rng(SEED + 2)
        q_arm, active, _ = random_state(robot_model, rng)
        with spinning(executor):
            deadline = time.monotonic() + STARTUP
            while not listener.descriptions and time.monotonic() < deadline:
                assert process.poll() is None, log.read_text()
                time.sleep(0.1)
            assert listener.descriptions == [robot_model.path.read_text()], log.read_text()
            frames = [AR601M_CAMERA_FRAME, robot_model.palm_frame]
            listener.publish_until_found(robot_model, q_arm, active, frames)
        names = listener.node.get_publisher_names_and_types_by_node('state_publisher',
                                                                    '/robot1')
        assert {'/robot1/tf', '/robot1/tf_static', '/robot1/robot_description'} <= {
            name for name, _ in names}
    finally:
        executor.shutdown(timeout_sec=2.0)
        rclpy.try_shutdown(context=context)
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
