"""detect_handles on synthetic Kinect clouds: accuracy with the one default configuration,
the cup, the boxes, empty scenes, determinism, and bad input."""

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pytest

from ar601m_grasp.errors import PerceptionError
from ar601m_grasp.experiments import synthetic
from ar601m_grasp.perception import HandleDetectorConfig, detect_handles
from ar601m_grasp.perception import detector as detector_module

XY = synthetic.DEFAULT_OBJECT_XY
UP = np.array([0.0, 0.0, 1.0])
CONFIG = HandleDetectorConfig()

# The brief's tolerances.
RADIUS_TOL = 0.002  # [m]
CENTER_TOL = 0.003  # [m] from the true axis line
AXIS_TOL_DEG = 2.0
BOX_WIDTH_TOL = 0.003  # [m]


def _render(*objects, seed=0, **scene):
    return synthetic.render_scene(synthetic.TabletopScene(objects=objects, **scene),
                                  seed=seed).points


def _angle_deg(a, b):
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(a, b))))))


def _off_axis(point, line_point, line_axis):
    d = np.asarray(point) - np.asarray(line_point)
    return float(np.linalg.norm(d - (d @ line_axis) * line_axis))


def _cylinders(handles):
    return [h for h in handles if h.kind == 'cylinder']


CASES = [
    *[('vertical', r, 0.0) for r in (0.01, 0.015, 0.02, 0.03, 0.04, 0.05)],
    *[('horizontal', r, yaw) for r, yaw in ((0.01, 1.2), (0.015, 0.0), (0.02, 0.6),
                                             (0.03, 1.2), (0.04, 0.0), (0.05, 0.6))],
]


@pytest.mark.parametrize(('orientation', 'radius', 'yaw'), CASES,
                         ids=[f'{o}-r{r}-yaw{y}' for o, r, y in CASES])
def test_cylinder_pose_is_accurate_with_the_default_config(orientation, radius, yaw):
    if orientation == 'vertical':
        obj = synthetic.upright_cylinder(XY, radius, 0.15)
    else:  # lying above the table, clear of it
        obj = synthetic.lying_cylinder(XY, radius, 0.2, yaw, 0.03)
    axis_true = np.asarray(obj.axis) / np.linalg.norm(obj.axis)
    handles = detect_handles(_render(obj, seed=int(radius * 1000)), CONFIG)
    cylinders = _cylinders(handles)
    assert len(cylinders) == 1, 'one pose per handle'
    handle = cylinders[0]
    assert abs(handle.radius - radius) <= RADIUS_TOL
    assert _off_axis(handle.center, obj.center, axis_true) <= CENTER_TOL
    assert _angle_deg(handle.axis, axis_true) <= AXIS_TOL_DEG
    # The handle lies on the object and no longer than it; the shells back it up.
    along = float((handle.center - np.asarray(obj.center)) @ axis_true)
    assert abs(along) + handle.extent / 2 <= obj.length / 2 + 0.01
    assert 0.03 <= handle.extent <= obj.length + 0.01
    assert len(handle.shells) >= CONFIG.alignment_min_shells
    assert np.all(np.abs(handle.shells.radius - radius) <= CONFIG.alignment_radius + 0.003)
    assert 0.0 < handle.score <= 1.0
    np.testing.assert_allclose(np.linalg.norm(handle.axis), 1.0)


@pytest.mark.parametrize('radius', [0.0375, 0.05])
def test_adaptive_neighbourhood_gives_more_accurate_shells_than_a_fixed_one(radius):
    # The second pass fits each shell with a neighbourhood of 2 x its curvature radius,
    # on a voxel grid scaled with it: for large radii its shells are several times more
    # accurate than those of the original's fixed 0.025 m neighbourhood.
    obj = synthetic.lying_cylinder(XY, radius, 0.2, 1.2, 0.03)
    cloud = _render(obj, seed=5)
    fixed = dataclasses.replace(CONFIG, neighbourhood_radius_min=0.0249,
                                neighbourhood_radius_max=0.0251)
    errors = {}
    for name, config in (('adaptive', CONFIG), ('fixed', fixed)):
        handle = _cylinders(detect_handles(cloud, config))[0]
        errors[name] = float(np.median(np.abs(handle.shells.radius - radius)))
    assert errors['adaptive'] <= 0.0006
    assert errors['adaptive'] < 0.5 * errors['fixed']


def test_conical_cup_gives_a_handle_between_its_radii():
    cup = synthetic.cup(XY)  # top r 0.0375, bottom r 0.025, height 0.095, open top
    handles = detect_handles(_render(cup, seed=2), CONFIG)
    cylinders = _cylinders(handles)
    assert cylinders, 'the cup gives a cylinder handle'
    best = cylinders[0]
    assert 0.025 <= best.radius <= 0.0375
    assert _angle_deg(best.axis, UP) <= 10.0
    assert _off_axis(best.center, (*XY, 0.0), UP) <= 0.01


@pytest.mark.parametrize(('size', 'yaw'), [((0.060, 0.035, 0.110), 0.3),
                                           ((0.060, 0.035, 0.110), 1.0),
                                           ((0.063, 0.040, 0.105), 0.5),
                                           ((0.063, 0.040, 0.105), 2.2)])
def test_boxes_give_a_box_handle_with_the_right_width(size, yaw):
    box = synthetic.upright_box(XY, size, yaw)
    handles = detect_handles(_render(box, seed=3), CONFIG)
    assert [h.kind for h in handles] == ['box']
    handle = handles[0]
    assert abs(2 * handle.radius - min(size[:2])) <= BOX_WIDTH_TOL
    assert _angle_deg(handle.axis, UP) <= AXIS_TOL_DEG
    assert abs(handle.extent - size[2]) <= 0.005
    np.testing.assert_allclose(handle.box_size, [max(size[:2]), min(size[:2]), size[2]],
                               atol=0.004)
    np.testing.assert_allclose(handle.center, box.center, atol=0.004)
    R = handle.box_rotation
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # The short side (column 1) is across the box's short side.
    R_true = np.asarray(box.rotation)
    short_true = R_true[:, int(np.argmin(size[:2]))]
    assert abs(R[:, 1] @ short_true) > math.cos(math.radians(3))
    assert len(handle.shells) == 0


def test_a_big_box_is_fitted_to_a_stride_of_its_points_with_the_same_answer(monkeypatch):
    # A carton 90 x 60 x 200 mm has more voxel points than the box fit takes (the stride is
    # exercised); its box from the stride agrees with the fit to every point, and the
    # handle still counts all of the object's points.
    size = (0.090, 0.060, 0.200)
    box = synthetic.upright_box(XY, size, 0.4)
    cloud = _render(box, seed=5)
    cap = detector_module.BOX_FIT_MAX_POINTS
    strided = detect_handles(cloud, CONFIG)
    monkeypatch.setattr(detector_module, 'BOX_FIT_MAX_POINTS', 10**9)
    full = detect_handles(cloud, CONFIG)
    assert [h.kind for h in strided] == [h.kind for h in full] == ['box']
    assert full[0].num_points > cap
    assert strided[0].num_points == full[0].num_points
    np.testing.assert_allclose(strided[0].box_size, full[0].box_size, atol=0.001)
    np.testing.assert_allclose(strided[0].center, full[0].center, atol=0.001)
    assert strided[0].score == pytest.approx(full[0].score, abs=0.02)
    np.testing.assert_allclose(strided[0].box_size, [max(size[:2]), min(size[:2]), size[2]],
                               atol=0.005)


def test_a_scene_with_a_bottle_and_a_box_gives_one_handle_per_object():
    bottle = synthetic.upright_cylinder(XY, 0.0325, 0.2)
    box = synthetic.upright_box((XY[0] + 0.05, XY[1] - 0.15), (0.06, 0.035, 0.11), 0.4)
    handles = detect_handles(_render(bottle, box, seed=4), CONFIG)
    assert sorted(h.kind for h in handles) == ['box', 'cylinder']
    assert len({h.cluster_id for h in handles}) == 2
    assert handles[0].score >= handles[1].score
    cylinder = _cylinders(handles)[0]
    assert abs(cylinder.radius - 0.0325) <= RADIUS_TOL


def test_a_ladle_like_thin_handle_is_found():
    handle_rod = synthetic.lying_cylinder(XY, 0.009, 0.26, 1.4, 0.03)
    bowl = synthetic.Frustum((XY[0] + 0.13 * math.cos(1.4) + 0.0, XY[1] + 0.13 * math.sin(1.4),
                              synthetic.DEFAULT_TABLE_Z), (0, 0, 1), 0.02, 0.0425, 0.04,
                             open_top=True)
    handles = detect_handles(_render(handle_rod, bowl, seed=6), CONFIG)
    thin = [h for h in _cylinders(handles) if h.radius < 0.015]
    assert thin, 'the thin handle is found'
    assert abs(thin[0].radius - 0.009) <= RADIUS_TOL
    assert _angle_deg(thin[0].axis, handle_rod.axis) <= AXIS_TOL_DEG


REALISTIC = synthetic.DepthCamera(lateral_noise_px=0.8)  # OBJECTS.md: about 0.8 px


def _camera_at(distance, elevation_deg, target=(*XY, -0.05)):
    """A camera distance [m] from target, looking down at elevation_deg, from the robot."""
    elevation, yaw = math.radians(elevation_deg), -0.35
    offset = np.array([-math.cos(elevation) * math.cos(yaw),
                       -math.cos(elevation) * math.sin(yaw), math.sin(elevation)])
    return synthetic.look_at(np.asarray(target) + distance * offset, target)


@pytest.mark.parametrize('distance', [0.6, 1.0])
@pytest.mark.parametrize('kind', ['bottle', 'ladle', 'box', 'cup'])
def test_objects_are_found_from_0_6_to_1_m_with_lateral_noise_too(kind, distance):
    objects = {
        'bottle': synthetic.upright_cylinder(XY, 0.0325, 0.2),
        'ladle': synthetic.lying_cylinder(XY, 0.009, 0.26, 1.4, 0.03),
        'box': synthetic.upright_box(XY, (0.06, 0.035, 0.11), 0.7),
        'cup': synthetic.cup(XY),
    }
    obj = objects[kind]
    cloud = synthetic.render_scene(synthetic.TabletopScene(objects=(obj,)), camera=REALISTIC,
                                   T_base_optical=_camera_at(distance, 50.0), seed=12).points
    handles = detect_handles(cloud, CONFIG)
    assert handles
    best = handles[0]
    if kind == 'box':
        assert best.kind == 'box' and abs(2 * best.radius - 0.035) <= BOX_WIDTH_TOL
    elif kind == 'cup':
        assert best.kind == 'cylinder' and 0.025 <= best.radius <= 0.0375
    else:
        radius = obj.radius
        axis = np.asarray(obj.axis) / np.linalg.norm(obj.axis)
        assert len(_cylinders(handles)) == 1
        assert abs(best.radius - radius) <= RADIUS_TOL
        assert _off_axis(best.center, obj.center, axis) <= CENTER_TOL
        assert _angle_deg(best.axis, axis) <= AXIS_TOL_DEG


SIM_VITAMIN_BOX = Path(__file__).parent / 'fixtures' / 'sim_vitamin_box_seed10.npz'


def test_a_retry_cylinder_at_a_box_foot_does_not_replace_the_box():
    # The simulated Kinect's frame of the vitamin box (62 x 35 x 110 mm) in the grasp
    # bench's trial of seed 10, a window round the box (test/fixtures): its upright shells
    # at the foot, ignoring the table, aligned into a cylinder 64 mm across, wider than the
    # box by 45 %: the box must stay its handle (the retry's cylinder failed a bench trial).
    with np.load(SIM_VITAMIN_BOX) as data:
        cloud = data['points_base']
    handles = detect_handles(cloud, HandleDetectorConfig())
    assert [h.kind for h in handles] == ['box']
    assert handles[0].radius == pytest.approx(0.035 / 2, abs=0.002)


@pytest.mark.parametrize(('box_sides', 'diameter', 'fits'), [
    ((0.062, 0.035), 0.0634, False),  # the vitamin box's foot cylinder (45 % off)
    ((0.067, 0.066), 0.0738, True),  # real mugs' boxes and retry cylinders (docs/perception)
    ((0.064, 0.063), 0.0632, True),
    ((0.065, 0.060), 0.0754, True),
])
def test_a_retry_cylinder_replaces_a_box_only_if_it_fits_its_footprint(box_sides, diameter,
                                                                     fits):
    # The footprint rule itself, on the measured cases: the vitamin-box fixture above no
    # longer gets a cylinder at its foot since the first pass's grid left the table out
    # (percep6), so it does not reach the rule.
    empty = detector_module.ShellArray.concatenate([])
    cylinder = detector_module.Handle('cylinder', np.zeros(3), UP, diameter / 2, 0.05, 0.8,
                                      empty, 0, 100)
    box = detector_module.Handle('box', np.zeros(3), UP, min(box_sides) / 2, 0.1, 0.6, empty,
                                 0, 100, box_size=np.array([*box_sides, 0.1]),
                                 box_rotation=np.eye(3))
    assert detector_module._fits_footprint(cylinder, box) is fits


def test_a_table_alone_gives_no_handle():
    assert detect_handles(_render(seed=7), CONFIG) == []


def test_an_empty_scene_gives_no_handle():
    # The camera sees nothing inside the workspace: a wall far away, and no returns.
    wall = synthetic.Box((3.0, 0.0, 0.0), (0.1, 6.0, 6.0))
    cloud = synthetic.render(
        (wall,), synthetic.look_at((0.0, 0.0, 0.5), (3.0, 0.0, 0.5)),
        rng=np.random.default_rng(0)).points
    assert np.isfinite(cloud).any()
    timings: dict = {}
    assert detect_handles(cloud, CONFIG, timings=timings) == []
    assert timings['n_cropped'] == 0
    nothing = np.full((10, 3), 5.0)  # finite, outside the workspace
    assert detect_handles(nothing, CONFIG) == []


def test_the_same_cloud_and_seed_give_identical_handles():
    bottle = synthetic.upright_cylinder(XY, 0.0325, 0.2)
    box = synthetic.upright_box((XY[0], XY[1] - 0.15), (0.063, 0.04, 0.105), 0.2)
    cloud = _render(bottle, box, seed=8)
    runs = [detect_handles(cloud, CONFIG) for _ in range(2)]
    runs.append(detect_handles(cloud, CONFIG, rng=np.random.default_rng(CONFIG.seed)))
    runs.append(detect_handles(cloud.reshape(-1, 3).copy(), CONFIG))  # flat = organised
    first = runs[0]
    assert len(first) == 2
    for other in runs[1:]:
        assert len(other) == len(first)
        for a, b in zip(first, other, strict=True):
            for item in dataclasses.fields(a):
                va, vb = getattr(a, item.name), getattr(b, item.name)
                if item.name == 'shells':
                    for name in ('center', 'axis', 'radius', 'half_length', 'cluster'):
                        np.testing.assert_array_equal(getattr(va, name), getattr(vb, name))
                elif isinstance(va, np.ndarray):
                    np.testing.assert_array_equal(va, vb)
                else:
                    assert va == vb, item.name
    other_seed = detect_handles(cloud, dataclasses.replace(CONFIG, seed=123))
    assert sorted(h.kind for h in other_seed) == ['box', 'cylinder']


def test_handles_are_read_only_values():
    handles = detect_handles(_render(synthetic.upright_cylinder(XY, 0.03, 0.15)), CONFIG)
    handle = handles[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        handle.radius = 0.1  # type: ignore[misc]
    with pytest.raises(ValueError):
        handle.center[0] = 1.0
    with pytest.raises(ValueError):
        handle.shells.radius[0] = 1.0


def test_timings_record_each_stage_and_the_point_counts():
    timings: dict = {}
    cloud = _render(synthetic.upright_cylinder(XY, 0.03, 0.15), seed=9)
    detect_handles(cloud, CONFIG, timings=timings)
    stages = ['crop', 'table', 'voxel', 'cluster', 'quadric1', 'quadric2', 'clearance',
              'align', 'refine', 'box']
    for stage in stages:
        assert timings[f'{stage}_s'] >= 0.0 and timings[f'{stage}_cpu_s'] >= 0.0
    assert sum(timings[f'{s}_s'] for s in stages) <= timings['total_s'] + 1e-6
    assert sum(timings[f'{s}_cpu_s'] for s in stages) <= timings['total_cpu_s'] + 1e-6
    assert 0.0 < timings['total_cpu_s']
    assert timings['n_input'] == 640 * 480
    assert timings['n_input'] >= timings['n_cropped'] > timings['n_objects'] > 0
    assert timings['n_objects'] >= timings['n_voxels'] > 0
    assert timings['n_samples'] >= timings['n_curved'] >= timings['n_clear'] > 0
    assert timings['n_clusters'] == 1 and timings['n_handles'] == 1


@pytest.mark.parametrize('bad', [
    np.empty((0, 3)),
    np.full((480, 640, 3), np.nan),
    np.zeros((100, 4)),
    np.zeros((100,)),
    np.zeros((10, 10, 10, 3)),
    np.array([['a', 'b', 'c']]),
    np.zeros(5, dtype=[('x', 'f4'), ('y', 'f4'), ('z', 'f4')]),
], ids=['empty', 'all-nan', 'n-by-4', '1d', '4d', 'strings', 'structured'])
def test_bad_clouds_raise_a_clear_perception_error(bad):
    with pytest.raises(PerceptionError, match='cloud'):
        detect_handles(bad, CONFIG)


def test_five_million_points_give_a_result_within_seconds():
    rng = np.random.default_rng(10)
    frame = _render(synthetic.upright_cylinder(XY, 0.03, 0.15), seed=10).reshape(-1, 3)
    frame = frame[np.isfinite(frame).all(axis=1)]
    # Seventeen frames' worth of returns (a merged cloud), jittered by 1 mm.
    cloud = frame[rng.integers(0, len(frame), 5_000_000)]
    cloud += rng.normal(scale=0.001, size=cloud.shape)
    start = time.perf_counter()
    timings: dict = {}
    handles = detect_handles(cloud, CONFIG, timings=timings)
    elapsed = time.perf_counter() - start
    assert elapsed < 10.0
    assert timings['n_cropped'] == CONFIG.max_points
    assert abs(_cylinders(handles)[0].radius - 0.03) <= RADIUS_TOL


def test_five_million_random_points_do_not_crash_or_hang():
    cloud = np.random.default_rng(11).uniform([0.1, -0.5, -0.3], [1.0, 0.5, 0.3],
                                               size=(5_000_000, 3)).astype(np.float32)
    start = time.perf_counter()
    handles = detect_handles(cloud, CONFIG)
    assert time.perf_counter() - start < 10.0
    assert isinstance(handles, list)


def test_float32_and_list_clouds_are_accepted():
    cloud = _render(synthetic.upright_cylinder(XY, 0.03, 0.15), seed=13)
    handles = detect_handles(cloud.astype(np.float32), CONFIG)
    assert abs(_cylinders(handles)[0].radius - 0.03) <= RADIUS_TOL
    assert detect_handles([[0.5, 0.0, 0.0], [0.5, 0.01, 0.0]], CONFIG) == []


def test_what_stands_out_beyond_a_handles_end_is_boxed_below_it():
    from ar601m_grasp.perception.handles import wide_parts

    rng = np.random.default_rng(3)
    centre, axis, radius = np.array([0.0, 0.0, 0.04]), np.array([1.0, 0.0, 0.0]), 0.009
    # A lying handle 0.2 m long continued 0.03 m thinly at one end; at the other, beyond
    # x = 0.1, a bowl 0.08 m wide that rises from the table (z = 0) to 0.035 m.
    angle = rng.uniform(0.0, np.pi, 3000)  # the upper half, as a camera above sees it
    x = rng.uniform(-0.13, 0.12, 3000)
    handle = np.column_stack([x, radius * np.cos(angle), 0.04 + radius * np.sin(angle)])
    bowl = np.column_stack([rng.uniform(0.12, 0.2, 2000), rng.uniform(-0.04, 0.04, 2000),
                            rng.uniform(0.0, 0.035, 2000)])
    parts = wide_parts(np.vstack([handle, bowl]), centre, axis, radius, 0.0, 0.1)
    assert len(parts) == 1
    part = parts[0]
    low = part.center - 0.5 * np.abs(part.rotation) @ part.size
    high = part.center + 0.5 * np.abs(part.rotation) @ part.size
    np.testing.assert_allclose(low, [0.12, -0.04, 0.0], atol=0.002)
    np.testing.assert_allclose(high, [0.2, 0.04, 0.035], atol=0.002)
    np.testing.assert_allclose(part.rotation[:, 0], axis)
    np.testing.assert_allclose(part.rotation[:, 2], [0.0, 0.0, 1.0], atol=1e-12)
    # The handle alone, and a cone whose points follow its taper, stand out nowhere.
    assert wide_parts(handle, centre, axis, radius, 0.0, 0.1) == ()
    cone = handle.copy()
    cone[:, 1:] = centre[1:] + (cone[:, 1:] - centre[1:]) * (1.0 + 2.0 * cone[:, :1])
    assert wide_parts(cone, centre, axis, radius, 2.0 * radius, 0.1) == ()
