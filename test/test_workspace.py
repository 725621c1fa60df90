"""The reachable workspace: batched FK against Pinocchio, summary, files, CLI."""

import numpy as np

from ar601m_grasp.cli import main
from ar601m_grasp.robot.workspace import BatchedForwardKinematics, sample_workspace, summarise
from ar601m_grasp.scene import TABLE_TOP_Z_M


def test_batched_fk_matches_pinocchio(robot_model):
    rng = np.random.default_rng(11)
    q = rng.uniform(robot_model.arm_lower, robot_model.arm_upper, size=(200, 7))
    for frame in ('r_palm', 'r_wrist_yaw'):
        positions, rotations = BatchedForwardKinematics(robot_model, frame)(q)
        for i in range(len(q)):
            T = robot_model.forward_kinematics(q[i], frame)
            assert np.allclose(positions[i], T[:3, 3], atol=1e-12)
            assert np.allclose(rotations[i], T[:3, :3], atol=1e-12)


def test_workspace_is_an_arm_sized_region_beside_the_shoulder(robot_model):
    points = sample_workspace(robot_model, samples=50_000, rng=np.random.default_rng(0))
    summary = summarise(points, frame='r_palm')
    shoulder = robot_model.forward_kinematics(np.zeros(7), 'r_shoulder_pitch')[:3, 3]
    reach = np.linalg.norm(points - shoulder, axis=1)
    assert 0.55 < reach.max() < 0.65  # 0.51 m shoulder-wrist + 0.06 m to the palm centre
    assert summary.maximum[0] > 0.4 and summary.minimum[2] < TABLE_TOP_Z_M  # down to the table
    assert 0.1 < summary.volume < 1.0


def test_workspace_command_writes_points_and_picture(tmp_path, capsys):
    assert main(['workspace', '--samples', '20000', '--out', str(tmp_path)]) == 0
    assert (tmp_path / 'workspace' / 'workspace.png').stat().st_size > 10_000
    ply = (tmp_path / 'workspace' / 'workspace.ply').read_bytes()
    assert b'element vertex 20000' in ply
    assert 'volume' in capsys.readouterr().out
