"""`ar601m-grasp detect CLOUD`: exit 0 with handles, 1 with none, 2 for a bad file."""

import json

import numpy as np
import pytest

from ar601m_grasp.cli import main
from ar601m_grasp.perception.synthetic import TabletopScene, render_scene, upright_cylinder
from ar601m_grasp.robot.workspace import write_ply

BOTTLE_XY, BOTTLE_RADIUS = (0.40, -0.20), 0.0325


@pytest.fixture(scope='module')
def bottle_points() -> np.ndarray:
    scene = TabletopScene(objects=(upright_cylinder(BOTTLE_XY, BOTTLE_RADIUS, 0.15),))
    points = render_scene(scene, seed=1).points.reshape(-1, 3)
    return points[np.all(np.isfinite(points), axis=1)]


def _run(capsys, *argv) -> tuple[int, str]:
    status = main(['detect', *argv])
    return status, capsys.readouterr()


@pytest.mark.parametrize('suffix', ['.npy', '.ply', '.pcd'])
def test_detect_finds_the_bottle_in_each_file_format(tmp_path, capsys, bottle_points, suffix):
    path = tmp_path / f'scene{suffix}'
    if suffix == '.npy':
        np.save(path, bottle_points)
    elif suffix == '.ply':
        write_ply(path, bottle_points)
    else:
        import open3d as o3d

        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(bottle_points))
        assert o3d.io.write_point_cloud(str(path), cloud)
    status, captured = _run(capsys, str(path), '--json')
    assert status == 0, captured.err
    report = json.loads(captured.out)
    best = report['handles'][0]
    assert best['kind'] == 'cylinder'
    assert best['radius'] == pytest.approx(BOTTLE_RADIUS, abs=0.002)
    assert np.hypot(best['center'][0] - BOTTLE_XY[0], best['center'][1] - BOTTLE_XY[1]) < 0.005
    assert report['points'] == len(bottle_points)


def test_a_table_alone_exits_1_and_says_so(tmp_path, capsys):
    points = render_scene(TabletopScene(), seed=2).points.reshape(-1, 3)
    path = tmp_path / 'table.npy'
    np.save(path, points)
    status, captured = _run(capsys, str(path))
    assert status == 1
    assert captured.out.startswith('0 handle(s)')


def test_bad_files_exit_2_with_the_reason(tmp_path, capsys):
    status, captured = _run(capsys, str(tmp_path / 'missing.npy'))
    assert status == 2 and 'not found' in captured.err
    wrong = tmp_path / 'wrong.npy'
    np.save(wrong, np.zeros((10, 4)))
    status, captured = _run(capsys, str(wrong))
    assert status == 2 and '(N, 3)' in captured.err
    text = tmp_path / 'cloud.txt'
    text.write_text('1 2 3\n')
    status, captured = _run(capsys, str(text))
    assert status == 2 and 'unknown cloud format' in captured.err
    garbage = tmp_path / 'garbage.ply'
    garbage.write_text('this is not a ply file')
    status, captured = _run(capsys, str(garbage))
    assert status == 2 and 'not a PLY file' in captured.err
    nan = tmp_path / 'nan.npy'
    np.save(nan, np.full((100, 3), np.nan))
    status, captured = _run(capsys, str(nan))
    assert status == 2 and 'finite' in captured.err.lower()
