"""`ar601m-grasp detect CLOUD`: exit 0 with handles, 1 with none, 2 for a bad file or
argument; camera-frame clouds with a pose or levelled; every handle field in the JSON."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from ar601m_grasp.cli import main
from ar601m_grasp.experiments.synthetic import (
    TabletopScene,
    head_camera_pose,
    render_scene,
    upright_box,
    upright_cylinder,
)
from ar601m_grasp.paths import config_path
from ar601m_grasp.perception.frames import invert, pose_from_transform, transform_points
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


HANDLE_FIELDS = {'kind', 'center', 'axis', 'radius', 'extent', 'object_span', 'num_points',
                 'box_size', 'box_rotation', 'object_parts', 'score', 'cluster_id',
                 'num_shells'}


@pytest.fixture(scope='module')
def camera_cloud():
    """A bottle and a box seen by the head camera: (T_base_camera, (H, W, 3) in its frame)."""
    scene = TabletopScene(objects=(upright_cylinder(BOTTLE_XY, BOTTLE_RADIUS, 0.15),
                                   upright_box((0.5, 0.05), (0.06, 0.04, 0.12), 0.3)))
    T = head_camera_pose()
    points = render_scene(scene, T_base_optical=T, seed=1).points
    return T, transform_points(points, invert(T))


def test_json_has_every_field_of_cylinders_and_boxes(tmp_path, capsys, camera_cloud):
    T, points = camera_cloud
    path = tmp_path / 'camera.npy'
    np.save(path, points.astype(np.float32))
    position, quaternion = pose_from_transform(T)
    status, captured = _run(capsys, str(path), '--json', '--camera-pose',
                            *map(str, position + quaternion))
    assert status == 0, captured.err
    report = json.loads(captured.out)
    assert report['frame'] == 'base_link' and report['shape'] == [480, 640, 3]
    assert report['camera_pose']['source'] == 'given'
    assert report['camera_pose']['position'] == pytest.approx(position, abs=1e-5)
    assert report['empty'] is None and report['stages']['n_handles'] == len(report['handles'])
    assert list(report['stages'])[:2] == ['n_input', 'n_cropped']
    kinds = {row['kind']: row for row in report['handles']}
    assert set(kinds) == {'cylinder', 'box'}
    for row in report['handles']:
        assert set(row) == HANDLE_FIELDS
    bottle, box = kinds['cylinder'], kinds['box']
    assert np.hypot(bottle['center'][0] - BOTTLE_XY[0], bottle['center'][1] - BOTTLE_XY[1]) \
        < 0.005
    lo, hi = bottle['object_span']
    assert lo <= -bottle['extent'] / 2 < bottle['extent'] / 2 <= hi
    assert bottle['num_points'] > 100 and bottle['num_shells'] > 0
    assert bottle['box_size'] is None and bottle['box_rotation'] is None
    assert sorted(box['box_size'], reverse=True)[:2] == pytest.approx([0.12, 0.06], abs=0.01)
    rotation = np.array(box['box_rotation'])
    assert rotation.shape == (3, 3) and np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-4)


def test_handles_come_back_in_the_camera_frame(tmp_path, capsys, camera_cloud):
    T, points = camera_cloud
    path = tmp_path / 'camera.npy'
    np.save(path, points)
    position, quaternion = pose_from_transform(T)
    pose = [*map(str, position + quaternion)]
    _, base = _run(capsys, str(path), '--json', '--camera-pose', *pose)
    status, camera = _run(capsys, str(path), '--json', '--camera-pose', *pose,
                          '--frame', 'camera')
    assert status == 0
    in_base = json.loads(base.out)['handles'][0]
    in_camera = json.loads(camera.out)['handles'][0]
    expected = invert(T) @ np.append(in_base['center'], 1.0)
    assert in_camera['center'] == pytest.approx(expected[:3], abs=2e-5)
    assert in_camera['radius'] == in_base['radius']


def test_levelling_on_the_command_line_says_so(tmp_path, capsys, camera_cloud):
    _, points = camera_cloud
    path = tmp_path / 'camera.npy'
    np.save(path, points)
    status, captured = _run(capsys, str(path), '--level-on-table')
    assert status == 0, captured.err
    first, second = captured.out.splitlines()[:2]
    assert first.startswith('levelled on the dominant plane') and 'qx qy qz qw' in first
    assert re.match(r'\d+ handle\(s\) in ', second) and 'base_link frame' in second
    status, captured = _run(capsys, str(path), '--level-on-table', '--json')
    report = json.loads(captured.out)
    assert report['camera_pose']['source'] == 'levelled'
    assert report['levelling']['inliers'] > 0.5 * report['levelling']['scored']
    bottle = next(row for row in report['handles'] if row['kind'] == 'cylinder')
    assert bottle['radius'] == pytest.approx(BOTTLE_RADIUS, abs=0.002)


def test_a_camera_cloud_without_its_pose_is_explained(tmp_path, capsys, camera_cloud):
    _, points = camera_cloud
    path = tmp_path / 'far.npy'
    np.save(path, points + [0.0, 0.0, 1.0])  # the table beyond the workspace box
    status, captured = _run(capsys, str(path))
    assert status == 1
    assert 'nothing after stage crop: no point inside the workspace box' in captured.out
    assert '--camera-pose' in captured.out and 'median' in captured.out
    status, captured = _run(capsys, str(path), '--json')
    empty = json.loads(captured.out)['empty']
    assert empty['stage'] == 'crop' and 'span x' in empty['reason']


def test_an_empty_scene_says_which_stage_left_nothing(tmp_path, capsys):
    path = tmp_path / 'table.npy'
    np.save(path, render_scene(TabletopScene(), seed=2).points)
    status, captured = _run(capsys, str(path), '--json')
    assert status == 1
    report = json.loads(captured.out)
    assert report['handles'] == [] and report['empty']['stage'] in ('table', 'cluster')
    assert report['stages']['n_cropped'] > 100_000


@pytest.mark.parametrize('argv, words', [
    (['--frame', 'camera'], '--frame camera needs'),
    (['--camera-pose', '0', '0', '0', '0', '0', '0', '2'], 'unit quaternion'),
    (['--camera-pose', '0', '0', '0', '1e200', '0', '0', '1'], 'unit quaternion'),
    (['--camera-pose', '0', '0', 'nan', '0', '0', '0', '1'], 'finite'),
    (['--max-file-points', '0'], 'max_points must be >= 1'),
])
def test_bad_pose_arguments_exit_2(tmp_path, capsys, bottle_points, argv, words):
    path = tmp_path / 'scene.npy'
    np.save(path, bottle_points)
    status, captured = _run(capsys, str(path), *argv)
    assert status == 2 and words in captured.err, captured.err


def test_pose_and_levelling_exclude_each_other(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(['detect', 'x.npy', '--level-on-table', '--camera-pose', *'0000001'])
    assert exit_info.value.code == 2 and 'not allowed with' in capsys.readouterr().err


# What keeps `detect` quick to start (issue 17): modules its path must not import. The
# simulator, ROS, the robot model and the plots are seconds of imports between them; the
# detector reads files itself (not through open3d).
NOT_FOR_DETECT = ('open3d', 'pybullet', 'rclpy', 'pinocchio', 'matplotlib')
# --help needs no numerics beyond numpy: not even scipy (the detector's KD-trees).
NOT_FOR_HELP = (*NOT_FOR_DETECT, 'scipy')


def _imported(argv: list[str]) -> tuple[int, list[str], str]:
    """Run `ar601m-grasp ARGV` in a fresh interpreter: (exit status, the NOT_FOR_HELP
    modules it imported, stdout)."""
    code = ('import sys\nfrom ar601m_grasp.cli import main\ntry:\n    status = main('
            f'{argv!r})\nexcept SystemExit as exc:\n    status = exc.code\n'
            f'heavy = [m for m in {NOT_FOR_HELP!r} if m in sys.modules]\n'
            'print(status, *heavy, file=sys.stderr)')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    status, *heavy = run.stderr.strip().splitlines()[-1].split()
    return int(status), heavy, run.stdout


@pytest.mark.parametrize('with_config', [False, True])
def test_detect_imports_neither_open3d_nor_the_simulator(tmp_path, bottle_points,
                                                         with_config):
    path = tmp_path / 'scene.npy'
    np.save(path, bottle_points)
    config = ['--config', str(config_path('handle_detector.yaml'))] if with_config else []
    status, heavy, out = _imported(['detect', str(path), '--json', *config])
    assert status == 0 and json.loads(out)['handles']
    assert not set(heavy) & set(NOT_FOR_DETECT), heavy


def test_detect_help_imports_no_scipy_and_no_simulator():
    status, heavy, out = _imported(['detect', '--help'])
    assert status == 0 and '--level-on-table' in out
    assert heavy == [], heavy


def test_json_keeps_library_prints_off_stdout(tmp_path, capfd, monkeypatch, bottle_points):
    """A library writing on fd 1 (open3d's warnings do) lands on stderr under --json."""
    import os

    import ar601m_grasp.perception.frames as frames

    detect = frames.detect_in_frame

    def noisy(*args, **kwargs):
        os.write(1, b'[Open3D WARNING] something\n')
        return detect(*args, **kwargs)

    monkeypatch.setattr(frames, 'detect_in_frame', noisy)
    path = tmp_path / 'scene.npy'
    np.save(path, bottle_points)
    assert main(['detect', str(path), '--json']) == 0
    captured = capfd.readouterr()
    assert json.loads(captured.out)['handles'] and 'Open3D WARNING' in captured.err
