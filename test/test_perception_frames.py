"""perception.frames: a cloud in the camera's frame, with its pose given or levelled on the
table, gives the same handles as the cloud in base_link; a cloud outside the workspace says
where it is."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.experiments.synthetic import (
    DEFAULT_TABLE_Z,
    TabletopScene,
    head_camera_pose,
    render_scene,
    upright_box,
    upright_cylinder,
)
from ar601m_grasp.perception import HandleDetectorConfig
from ar601m_grasp.perception.files import load_cloud_file
from ar601m_grasp.perception.frames import (
    detect_in_frame,
    handle_in_frame,
    invert,
    level_on_table,
    pose_from_transform,
    transform_from_pose,
    transform_points,
)
from ar601m_grasp.scene import TABLE_TOP_Z_M

DATA = Path(__file__).resolve().parents[1].parent / 'shared' / 'data'
MUG = DATA / 'pcl_mug' / 'table_scene_mug_stereo_textured.pcd'
LEARN = DATA / 'mosd_learn_cylinders'
# PCL's cylinder segmentation tutorial on the mug scan (camera frame), data/README.md.
MUG_AXIS_POINT = np.array([0.0452105, 0.0924601, 0.790215])
MUG_AXIS = np.array([0.20495, -0.721649, -0.661225])
MUG_RADIUS = 0.0396354
MUG_TABLE_NORMAL = np.array([-0.0161854, 0.837724, 0.545855])
CAN_XY, CAN_RADIUS, CAN_HEIGHT = (0.42, -0.18), 0.033, 0.14


@pytest.fixture(scope='module')
def camera_scene():
    """A can and a box rendered by the head camera: (T_base_camera, cloud (H, W, 3) in the
    camera's optical frame)."""
    scene = TabletopScene(objects=(upright_cylinder(CAN_XY, CAN_RADIUS, CAN_HEIGHT),
                                   upright_box((0.5, 0.05), (0.06, 0.04, 0.12), 0.3)))
    T_base_camera = head_camera_pose()
    points_base = render_scene(scene, T_base_optical=T_base_camera, seed=3).points
    return T_base_camera, transform_points(points_base, invert(T_base_camera))


def _can(handles):
    cylinders = [h for h in handles if h.kind == 'cylinder']
    assert cylinders, [h.kind for h in handles]
    return cylinders[0]


def test_a_pose_round_trips_and_matches_scipy():
    rng = np.random.default_rng(0)
    for _ in range(20):
        quaternion = Rotation.random(random_state=rng).as_quat(canonical=True)
        position = rng.uniform(-2, 2, 3)
        T = transform_from_pose(position, quaternion)
        assert np.allclose(T[:3, :3], Rotation.from_quat(quaternion).as_matrix())
        back_position, back_quaternion = pose_from_transform(T)
        assert np.allclose(back_position, position) and np.allclose(back_quaternion, quaternion)
        assert np.allclose(invert(T) @ T, np.eye(4))
        points = rng.normal(size=(7, 4, 3))
        assert np.allclose(transform_points(transform_points(points, T), invert(T)), points)


@pytest.mark.parametrize('position, quaternion, match', [
    ((0, 0, 0), (0, 0, 0, 0), 'norm 0'),
    ((0, 0, 0), (0, 0, 0, 2), 'unit quaternion'),
    ((0, 0, 0), (1e200, 0, 0, 1), 'norm 1e\\+200'),  # no overflow to inf / zeros
    ((0, 0, np.nan), (0, 0, 0, 1), 'finite'),
    ((0, 0, 500), (0, 0, 0, 1), 'metres, not mm'),
    ((0, 0), (0, 0, 0, 1), 'position x, y, z'),
])
def test_a_bad_pose_is_refused_with_the_reason(position, quaternion, match):
    with pytest.raises(InvalidInputError, match=match):
        transform_from_pose(position, quaternion)


def test_a_handle_maps_there_and_back(camera_scene):
    T_base_camera, points_camera = camera_scene
    handles = detect_in_frame(points_camera, T_base_camera=T_base_camera).handles
    assert {h.kind for h in handles} == {'cylinder', 'box'}
    for handle in handles:
        back = handle_in_frame(handle_in_frame(handle, invert(T_base_camera)), T_base_camera)
        for name in ('center', 'axis'):
            assert np.allclose(getattr(back, name), getattr(handle, name))
        if handle.box_rotation is not None:
            assert np.allclose(back.box_rotation, handle.box_rotation)
        assert np.allclose(back.shells.center, handle.shells.center)
        assert (back.radius, back.extent, back.object_span) == (
            handle.radius, handle.extent, handle.object_span)


def test_a_camera_cloud_with_its_pose_gives_the_base_link_handles(camera_scene):
    T_base_camera, points_camera = camera_scene
    in_base = detect_in_frame(transform_points(points_camera, T_base_camera)).handles
    found = detect_in_frame(points_camera, T_base_camera=T_base_camera)
    assert found.frame == 'base_link' and np.allclose(found.T_base_cloud, T_base_camera)
    assert len(found.handles) == len(in_base)
    can = _can(found.handles)
    assert np.hypot(*(can.center[:2] - CAN_XY)) < 0.004
    assert can.radius == pytest.approx(CAN_RADIUS, abs=0.002)
    assert can.center == pytest.approx(_can(in_base).center, abs=1e-6)
    in_camera = detect_in_frame(points_camera, T_base_camera=T_base_camera, frame='camera')
    expected = invert(T_base_camera) @ np.append(can.center, 1.0)
    assert _can(in_camera.handles).center == pytest.approx(expected[:3], abs=1e-9)
    assert abs(_can(in_camera.handles).axis @ T_base_camera[2, :3]) > 0.999  # base z


def test_levelling_recovers_the_table_and_the_same_handles(camera_scene):
    T_base_camera, points_camera = camera_scene
    levelling = level_on_table(points_camera)
    true_up = T_base_camera[:3, :3].T @ [0.0, 0.0, 1.0]  # base z in the camera frame
    assert np.degrees(np.arccos(levelling.normal_camera @ true_up)) < 0.5
    # The camera's height above the table is kept; the table goes to TABLE_TOP_Z_M.
    height = T_base_camera[2, 3] - DEFAULT_TABLE_Z
    assert levelling.T_base_camera[2, 3] - TABLE_TOP_Z_M == pytest.approx(height, abs=0.003)
    R = levelling.T_base_camera[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
    # x is the camera's view direction on the table: it looks forward and down.
    view_base = R @ [0.0, 0.0, 1.0]
    assert view_base[0] > 0 and abs(view_base[1]) < 1e-9 and view_base[2] < 0
    levelled = detect_in_frame(points_camera, level=True, frame='camera')
    assert levelled.levelling is not None and 'levelled' in levelled.levelling.describe()
    given = detect_in_frame(points_camera, T_base_camera=T_base_camera, frame='camera')
    can, reference = _can(levelled.handles), _can(given.handles)
    # The same axis line (where along it a handle's middle falls depends on the samples).
    offset = can.center - reference.center
    assert np.linalg.norm(offset - (offset @ reference.axis) * reference.axis) < 0.002
    assert can.radius == pytest.approx(reference.radius, abs=0.001)
    assert abs(can.axis @ reference.axis) > np.cos(np.radians(1.0))
    # In the levelled base_link the can's top is as high above the table as it truly is.
    in_base = _can(detect_in_frame(points_camera, level=True).handles)
    top = in_base.center[2] + in_base.object_span[1] * in_base.axis[2]
    assert top - TABLE_TOP_Z_M == pytest.approx(CAN_HEIGHT, abs=0.005)


def test_levelling_puts_the_objects_mid_workspace(camera_scene):
    _, points_camera = camera_scene
    config = HandleDetectorConfig()
    levelling = level_on_table(points_camera, config)
    middle = (np.array(config.workspace_min) + np.array(config.workspace_max)) / 2
    assert levelling.objects_median[:2] == pytest.approx(middle[:2])
    base = transform_points(points_camera, levelling.T_base_camera)
    above = base[np.isfinite(base).all(axis=-1) & (base[..., 2] > TABLE_TOP_Z_M + 0.02)]
    assert np.all(np.abs(np.median(above[:, :2], axis=0) - middle[:2]) < 0.1)


def test_a_cloud_outside_the_workspace_says_where_it_is(camera_scene):
    _, points_camera = camera_scene
    # A camera cloud taken for base_link, the table farther than the workspace's top.
    found = detect_in_frame(points_camera + [0.0, 0.0, 1.0])
    assert found.handles == () and found.empty_stage == 'crop'
    assert found.timings['n_cropped'] == 0
    for words in ('workspace box x [0.0, 1.2]', 'median', '--camera-pose', '--level-on-table'):
        assert words in found.empty_reason


def test_a_cloud_in_millimetres_gets_a_hint(camera_scene):
    T_base_camera, points_camera = camera_scene
    found = detect_in_frame(transform_points(points_camera, T_base_camera) * 1000.0)
    assert found.empty_stage == 'crop' and 'millimetres' in found.empty_reason
    assert 'millimetres' not in detect_in_frame(points_camera + [0, 0, 1.0]).empty_reason


def test_nothing_found_names_the_stage():
    points = render_scene(TabletopScene(), seed=2).points  # the table alone
    found = detect_in_frame(points)
    assert found.handles == () and found.empty_stage in ('table', 'cluster')
    assert found.timings['n_cropped'] > 0


def test_the_frame_and_pose_arguments_are_checked(camera_scene):
    T_base_camera, points = camera_scene
    with pytest.raises(InvalidInputError, match='camera-pose'):
        detect_in_frame(points, frame='camera')
    with pytest.raises(InvalidInputError, match='not both'):
        detect_in_frame(points, T_base_camera=T_base_camera, level=True)
    with pytest.raises(InvalidInputError, match='base_link, camera'):
        detect_in_frame(points, frame='optical')  # type: ignore[arg-type]


@pytest.mark.skipif(not MUG.is_file(), reason='../shared/data is not beside the checkout')
def test_the_real_mug_levelled_comes_out_on_pcls_cylinder():
    found = detect_in_frame(load_cloud_file(MUG), level=True, frame='camera')
    assert found.levelling is not None
    normal = found.levelling.normal_camera
    assert abs(normal @ MUG_TABLE_NORMAL) / np.linalg.norm(MUG_TABLE_NORMAL) > np.cos(
        np.radians(1.0))
    mug = _can(found.handles)
    assert mug.radius == pytest.approx(MUG_RADIUS, abs=0.002)
    axis = MUG_AXIS / np.linalg.norm(MUG_AXIS)
    offset = mug.center - MUG_AXIS_POINT
    assert np.linalg.norm(offset - (offset @ axis) * axis) < 0.01  # on PCL's axis line
    # The mug stands on the table: its axis is the table's normal (PCL's 5 cm RANSAC
    # threshold leaves its own axis 16 deg off that).
    assert abs(mug.axis @ normal) > np.cos(np.radians(5.0))


@pytest.mark.skipif(not LEARN.is_dir(), reason='../shared/data is not beside the checkout')
@pytest.mark.parametrize('scan', ['learn39.pcd', 'learn44.pcd'])
def test_real_scans_levelled_give_cylinders_standing_on_the_table(scan):
    found = detect_in_frame(load_cloud_file(LEARN / scan), level=True)
    cylinders = [h for h in found.handles if h.kind == 'cylinder']
    assert len(cylinders) >= 2
    tilts = [np.degrees(np.arccos(min(abs(h.axis[2]), 1.0))) for h in cylinders]
    assert np.median(tilts) < 4.0 and max(tilts) < 10.0  # upright in the levelled frame
    for handle in cylinders:
        assert 0.02 < handle.radius < 0.06
        assert TABLE_TOP_Z_M < handle.center[2] < TABLE_TOP_Z_M + 0.3
    # They stand on the table (its points end object_min_height above it).
    bottom = min(h.center[2] + h.object_span[0] * h.axis[2] for h in cylinders)
    assert bottom == pytest.approx(TABLE_TOP_Z_M, abs=0.02)


def test_a_matrix_pose_must_be_rigid(camera_scene):
    _, points = camera_scene
    scaled = np.diag([2.0, 1.0, 1.0, 1.0])
    with pytest.raises(InvalidInputError, match='rigid transform'):
        detect_in_frame(points, T_base_camera=scaled)
    with pytest.raises(InvalidInputError, match='shape'):
        detect_in_frame(points, T_base_camera=np.eye(3))


def test_a_cloud_that_is_not_xyz_is_refused_in_either_frame():
    from ar601m_grasp.errors import PerceptionError

    for kwargs in ({'level': True}, {'T_base_camera': np.eye(4)}, {}):
        with pytest.raises(PerceptionError, match='shape'):
            detect_in_frame(np.zeros((10, 4)), **kwargs)
