"""The AR-601M URDF: generated as committed, and read alike by yourdfpy, Pinocchio and PyBullet."""

import subprocess
import sys

import numpy as np
import pybullet as pb
import pytest
import yourdfpy

from ar601m_grasp.paths import share_dir
from ar601m_grasp.sim.mimic import joint_indices

URDF = share_dir() / 'urdf' / 'ar601m_right_arm.urdf'


@pytest.fixture(scope='module')
def bullet():
    client = pb.connect(pb.DIRECT)
    body = pb.loadURDF(str(URDF), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE,
                       physicsClientId=client)
    yield client, body
    pb.disconnect(client)


def test_committed_urdf_is_the_generators_output():
    result = subprocess.run([sys.executable, str(URDF.parent / 'generate_ar601m.py'), '--check'])
    assert result.returncode == 0, 'run python urdf/generate_ar601m.py and commit the result'


def test_joint_counts_match_robot_md(robot_model):
    description = yourdfpy.URDF.load(str(URDF), build_scene_graph=False, load_meshes=False)
    revolute = [j for j in description.joint_map.values() if j.type == 'revolute']
    mimic = [j for j in revolute if j.mimic is not None]
    assert len(robot_model.arm_joint_names) == 7
    assert len(robot_model.finger_joint_names) == 13
    assert len(revolute) == 20 and len(mimic) == 8
    per_finger = {f.name: len(f.joints) for f in robot_model.fingers}
    assert per_finger == {'thumb': 2, 'index': 3, 'middle': 3, 'ring': 3, 'pinky': 2}


def test_limits_are_not_placeholders(robot_model):
    assert not np.allclose(robot_model.arm_lower, -1.57)
    assert np.all(robot_model.arm_upper > robot_model.arm_lower)
    assert np.allclose(robot_model.finger_lower, 0.0)
    assert np.allclose(robot_model.finger_upper, 1.5)


def test_named_frames_exist(robot_model):
    for frame in ('base_link', 'r_palm', 'camera_depth_optical_frame', *(
            f'r_{f}_tip' for f in ('thumb', 'index', 'middle', 'ring', 'pinky'))):
        robot_model.frame_id(frame)


def test_optical_frame_looks_forward_and_down(robot_model):
    T = robot_model.forward_kinematics(np.zeros(7) + robot_model.arm_lower.clip(0),
                                       frame='camera_depth_optical_frame')
    z_axis = T[:3, 2]
    assert z_axis[0] > 0.3 and z_axis[2] < -0.5  # REP-103 optical: z is the viewing direction


def test_open_thumb_index_distance_is_robot_mds(robot_model):
    poses = robot_model.frame_poses(np.zeros(7), ['r_thumb_tip', 'r_index_tip'])
    distance = np.linalg.norm(poses['r_thumb_tip'][:3, 3] - poses['r_index_tip'][:3, 3])
    assert distance == pytest.approx(0.118, abs=0.002)


def test_pybullet_and_yourdfpy_agree_on_joints(bullet):
    client, body = bullet
    description = yourdfpy.URDF.load(str(URDF), build_scene_graph=False, load_meshes=False)
    for name, index in joint_indices(client, body).items():
        info = pb.getJointInfo(body, index, physicsClientId=client)
        joint = description.joint_map[name]
        expected_type = pb.JOINT_REVOLUTE if joint.type == 'revolute' else pb.JOINT_FIXED
        assert info[2] == expected_type, name
        if joint.type == 'revolute':
            assert info[8] == pytest.approx(joint.limit.lower)
            assert info[9] == pytest.approx(joint.limit.upper)
            assert info[10] == pytest.approx(joint.limit.effort)
            assert info[11] == pytest.approx(joint.limit.velocity)
            # PyBullet states the axis in the child link's inertial frame.
            inertial = pb.getDynamicsInfo(body, index, physicsClientId=client)[4]
            rotation = np.array(pb.getMatrixFromQuaternion(inertial)).reshape(3, 3)
            assert np.allclose(rotation @ np.array(info[13]), joint.axis, atol=1e-5), name


def test_forward_kinematics_matches_pybullet_link_poses(robot_model, bullet):
    client, body = bullet
    index = joint_indices(client, body)
    link_names = {pb.getJointInfo(body, i, physicsClientId=client)[12].decode(): i
                  for i in index.values()}
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(20):
        q_arm = robot_model.random_arm_configuration(rng)
        active = rng.uniform(robot_model.finger_lower, robot_model.finger_upper)
        fingers = robot_model.expand_fingers(active)
        for name, value in (*zip(robot_model.arm_joint_names, q_arm),
                            *zip(robot_model.finger_joint_names, fingers)):
            pb.resetJointState(body, index[name], value, physicsClientId=client)
        frames = [n for n in link_names if robot_model.pin_model.existFrame(n)]
        poses = robot_model.frame_poses(q_arm, frames, active)
        for name in frames:
            state = pb.getLinkState(body, link_names[name], computeForwardKinematics=True,
                                    physicsClientId=client)
            position = np.array(state[4])  # the link frame (URDF origin), not its COM
            rotation = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            assert np.linalg.norm(poses[name][:3, 3] - position) < 1e-6, name
            assert np.allclose(poses[name][:3, :3], rotation, atol=1e-6), name
            checked += 1
    assert checked > 20 * 25


def test_palm_frame_follows_its_convention(robot_model):
    """r_palm: x along the fingers, y towards the pinky, z out of the palm (README, ROBOT.md)."""
    q = np.zeros(7)
    poses = robot_model.frame_poses(q, ['r_palm', 'r_index_tip', 'r_pinky_tip', 'r_thumb_tip'])
    T_base_palm = poses['r_palm']
    in_palm = {name: (np.linalg.inv(T_base_palm) @ T)[:3, 3] for name, T in poses.items()}
    assert in_palm['r_index_tip'][0] > 0.1 and in_palm['r_pinky_tip'][0] > 0.1  # fingers: +x
    assert in_palm['r_pinky_tip'][1] - in_palm['r_index_tip'][1] > 0.05  # pinky side: +y
    assert in_palm['r_thumb_tip'][2] > 0.05  # the thumb stands out in front of the palm: +z
