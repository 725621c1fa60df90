"""Forward kinematics, Jacobian, mimic expansion, and bad input of the robot model."""

import numpy as np
import pybullet as pb
import pytest

from ar601m_grasp.errors import InvalidInputError, UrdfError
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.sim.mimic import MimicController, joint_indices


def test_mimic_expansion_follows_the_urdf(robot_model):
    active = np.array([0.3, 0.5, 0.7, 0.9, 1.1])
    positions = dict(zip(robot_model.finger_joint_names, robot_model.expand_fingers(active)))
    masters = dict(zip(robot_model.finger_active_names, active))
    for joint, value in positions.items():
        rule = robot_model.mimic.get(joint)
        expected = masters[joint] if rule is None else (
            rule.multiplier * masters[rule.master] + rule.offset)
        assert value == pytest.approx(expected, abs=1e-12)
    assert len(robot_model.mimic) == 8


def test_mimic_joints_move_the_fingertips_in_fk(robot_model):
    q = np.zeros(7)
    open_tip = robot_model.forward_kinematics(q, 'r_index_tip')[:3, 3]
    closed = robot_model.open_hand()
    closed[1] = 1.0
    closed_tip = robot_model.forward_kinematics(q, 'r_index_tip', closed)[:3, 3]
    # A straight finger of three phalanges would put the tip at one radius from the joint;
    # the curled one (mimic joints flexed too) is far closer to the proximal joint.
    base = robot_model.forward_kinematics(q, 'r_index_proximal')[:3, 3]
    assert np.linalg.norm(closed_tip - base) < 0.8 * np.linalg.norm(open_tip - base)


def test_jacobian_matches_finite_differences(robot_model):
    rng = np.random.default_rng(3)
    step = 1e-6
    for _ in range(10):
        q = robot_model.random_arm_configuration(rng)
        J = robot_model.jacobian(q, 'r_palm')
        T0 = robot_model.forward_kinematics(q, 'r_palm')
        numeric = np.zeros_like(J)
        for k in range(7):
            dq = np.zeros(7)
            dq[k] = step
            T1 = robot_model.forward_kinematics(q + dq, 'r_palm')
            numeric[:3, k] = (T1[:3, 3] - T0[:3, 3]) / step
            dR = T1[:3, :3] @ T0[:3, :3].T  # world-aligned angular velocity
            numeric[3:, k] = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0],
                                       dR[1, 0] - dR[0, 1]]) / (2 * step)
        assert np.allclose(J, numeric, atol=1e-5)


def test_mimic_joints_follow_their_masters_in_pybullet(robot_model):
    client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -9.81, physicsClientId=client)
        body = pb.loadURDF(str(robot_model.path), useFixedBase=True,
                           flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        mimic = MimicController(client, body, robot_model.mimic)
        index = joint_indices(client, body)
        for joint in robot_model.arm_joint_names:
            pb.setJointMotorControl2(body, index[joint], pb.POSITION_CONTROL, targetPosition=0.0,
                                     force=50.0, physicsClientId=client)
        targets = dict(zip(robot_model.finger_active_names, [0.6, 0.8, 1.0, 1.2, 1.4]))
        for joint, target in targets.items():
            pb.setJointMotorControl2(body, index[joint], pb.POSITION_CONTROL,
                                     targetPosition=target, force=1.2, physicsClientId=client)
        for _ in range(480):  # 2 s
            mimic.update()
            pb.stepSimulation(physicsClientId=client)
        assert np.max(np.abs(mimic.errors())) < 0.005
        for joint, target in targets.items():
            assert pb.getJointState(body, index[joint], physicsClientId=client)[0] == \
                pytest.approx(target, abs=0.01)
    finally:
        pb.disconnect(client)


def test_wrong_lengths_and_nan_are_rejected(robot_model):
    with pytest.raises(InvalidInputError, match='7 values'):
        robot_model.forward_kinematics(np.zeros(6))
    with pytest.raises(InvalidInputError, match='5 values'):
        robot_model.expand_fingers(np.zeros(13))
    with pytest.raises(InvalidInputError, match='NaN'):
        robot_model.jacobian(np.full(7, np.nan))
    with pytest.raises(InvalidInputError, match='unknown frame'):
        robot_model.forward_kinematics(np.zeros(7), 'r_sixth_finger_tip')


def test_missing_urdf_is_named(tmp_path):
    with pytest.raises(UrdfError, match='not found'):
        RobotModel(tmp_path / 'nowhere.urdf')


def test_malformed_urdf_is_named(tmp_path):
    broken = tmp_path / 'broken.urdf'
    broken.write_text('<robot name="x"><link name="a"></robot>')
    with pytest.raises(UrdfError, match='broken.urdf'):
        RobotModel(broken)


def test_urdf_without_the_tip_frames_is_named(tmp_path, robot_model):
    text = robot_model.path.read_text().replace('r_pinky_tip', 'r_pinky_end')
    other = tmp_path / 'renamed.urdf'
    other.write_text(text)
    with pytest.raises(UrdfError, match='r_pinky_tip'):
        RobotModel(other)
