"""What makes the detector hold on real scans: the silhouette check of a flattened fit, samples
per cluster, upright shells that ignore the table in the clearance test, the noise-aware
shell residual, and the viewpoint argument."""

import dataclasses
import math

import numpy as np
import pytest

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.experiments import synthetic
from ar601m_grasp.perception import HandleDetectorConfig, detect_handles
from ar601m_grasp.perception.detector import _sample_per_cluster
from ar601m_grasp.perception.handles import SILHOUETTE_MARGIN, silhouette_radius
from ar601m_grasp.perception.neighbourhoods import TABLE_LABEL, build_level
from ar601m_grasp.perception.sensor import depth_sigma
from ar601m_grasp.perception.shells import (
    ShellArray,
    clearance,
    clearance_of_levels,
    clearance_with_exemption,
)

UP = np.array([0.0, 0.0, 1.0])
CAMERA = np.array([-0.5, 0.0, 0.4])


def _upright_arc(center, radius, rng, n=3000, height=0.08):
    """Points on the half of an upright cylinder that faces CAMERA."""
    view = np.asarray(center, float) - CAMERA
    facing = math.atan2(-view[1], -view[0])
    angle = facing + rng.uniform(-math.pi / 2, math.pi / 2, n)
    return np.column_stack([center[0] + radius * np.cos(angle),
                            center[1] + radius * np.sin(angle),
                            center[2] + rng.uniform(-height / 2, height / 2, n)])


def test_a_fit_wider_than_the_silhouette_is_corrected_to_it():
    rng = np.random.default_rng(0)
    center, radius = np.array([0.4, 0.0, 0.0]), 0.036
    points = _upright_arc(center, radius, rng)
    # The fit a flattened front gives: 6 mm wider, its centre 6 mm farther from the camera.
    view = (center - CAMERA) * [1, 1, 0]
    view /= np.linalg.norm(view)
    wide_center = center + 0.006 * view
    fixed_center, fixed_radius = silhouette_radius(points, wide_center, UP, radius + 0.006,
                                                   CAMERA)
    assert abs(fixed_radius - radius) <= 0.001
    assert np.linalg.norm(fixed_center - center) <= 0.001


def test_the_silhouette_leaves_a_fit_within_its_margin_or_narrower_alone():
    rng = np.random.default_rng(1)
    center, radius = np.array([0.4, 0.1, 0.0]), 0.03
    points = _upright_arc(center, radius, rng)
    for fitted in (radius + 0.5 * SILHOUETTE_MARGIN, radius - 0.004):
        out_center, out_radius = silhouette_radius(points, center, UP, fitted, CAMERA)
        assert out_radius == fitted
        assert np.array_equal(out_center, center)


def test_the_silhouette_needs_both_edges():
    rng = np.random.default_rng(2)
    center, radius = np.array([0.4, 0.0, 0.0]), 0.036
    points = _upright_arc(center, radius, rng)
    side = np.cross(UP, (center - CAMERA) * [1, 1, 0])
    one_side = points[(points - center) @ side > 0]  # the other half hidden by a neighbour
    _, out_radius = silhouette_radius(one_side, center, UP, radius + 0.006, CAMERA)
    assert out_radius == radius + 0.006


def test_each_cluster_gets_its_minimum_share_of_the_samples():
    config = HandleDetectorConfig(num_samples=400, cluster_min_samples=100)
    labels = np.repeat([0, 1, 2], [9000, 300, 50])
    chosen = _sample_per_cluster(labels, 3, config, np.random.default_rng(0))
    counts = np.bincount(labels[chosen], minlength=3)
    # 400 drawn over all points (about 385 of them on the big cluster), then topped up
    assert 360 <= counts[0] <= 400
    assert counts[1] == 100  # the minimum
    assert counts[2] == 50  # all its points
    assert len(chosen) == 400 + (100 + 50) - (400 - counts[0])
    assert len(np.unique(chosen)) == len(chosen)
    assert np.all(np.diff(chosen) > 0)


def test_one_cluster_with_enough_points_is_sampled_as_a_whole_scene_is():
    config = HandleDetectorConfig(num_samples=400, cluster_min_samples=100)
    labels = np.zeros(5000, dtype=np.int64)
    chosen = _sample_per_cluster(labels, 1, config, np.random.default_rng(7))
    expected = np.sort(np.random.default_rng(7).choice(5000, 400, replace=False))
    assert np.array_equal(chosen, expected)


def _ring_scene():
    """An upright shell (r 31 mm, its wall at 30) whose gap ring holds table points only
    (its lower end reaches the table), as on a short mug."""
    rng = np.random.default_rng(5)
    angle = rng.uniform(0, 2 * math.pi, 400)
    wall = np.column_stack([0.03 * np.cos(angle), 0.03 * np.sin(angle),
                            rng.uniform(0.0, 0.06, 400)])
    r = rng.uniform(0.032, 0.07, 800)
    t = rng.uniform(0, 2 * math.pi, 800)
    table = np.column_stack([r * np.cos(t), r * np.sin(t), np.zeros(800)])
    points = np.concatenate([wall, table])
    labels = np.concatenate([np.zeros(400, dtype=np.int64), np.full(800, TABLE_LABEL)])
    level = build_level(points, labels, np.ones(len(points)), radius=0.03,
                        points_per_radius=4.5, min_voxel=0.05)
    shells = ShellArray(np.array([[0.0, 0.0, 0.025]]), UP[None, :], np.array([0.031]),
                        np.array([0.03]), np.array([0.001]), np.array([50]),
                        np.array([0], dtype=np.int64))
    return shells, level


def test_an_upright_shell_ignores_the_table_across_its_end_when_exempt():
    shells, level = _ring_scene()
    kwargs = dict(gap=0.008, step=0.002, max_growth=0.0, max_gap_points=4,
                  min_inner_points=40)
    blocked, _, gap = clearance(shells, level, **kwargs)
    assert not blocked[0] and gap[0] > 4  # the table fills the ring
    clear, _, gap = clearance(shells, level, table_exempt=np.array([True]), **kwargs)
    assert clear[0] and gap[0] == 0


def _ring_shells_upright_and_tilted(shells: ShellArray) -> ShellArray:
    """The ring scene's shell copied six times along x: three upright, three tilted 0.9 rad,
    each set at radii 31, 34 and 28 mm (where the strict and table-exempt tests differ)."""
    tilt = np.array([math.sin(0.9), 0.0, math.cos(0.9)])
    return ShellArray(np.repeat(shells.center, 6, axis=0) + np.linspace(0, 0.01, 6)[:, None],
                      np.array([UP, UP, UP, tilt, tilt, tilt]),
                      np.array([0.031, 0.034, 0.028, 0.031, 0.034, 0.028]),
                      np.full(6, 0.03), np.full(6, 0.001), np.full(6, 50),
                      np.zeros(6, dtype=np.int64))


def test_one_search_gives_both_clearance_tests_as_two_calls_do():
    # The detector takes the strict and the table-exempt test from one search of the level:
    # it must agree with clearance() called twice, shell by shell, on a scene where they
    # differ (the ring scene's shell, copied upright and tilted, at several radii).
    shells, level = _ring_scene()
    many = _ring_shells_upright_and_tilted(shells)
    exempt = np.array([True, True, True, False, False, True])
    kwargs = dict(gap=0.008, step=0.002, max_growth=0.004, max_gap_points=4,
                  min_inner_points=40)
    clear, clear_exempt = clearance_with_exemption(many, level, table_exempt=exempt, **kwargs)
    assert np.array_equal(clear, clearance(many, level, **kwargs)[0])
    assert np.array_equal(clear_exempt,
                          clearance(many, level, table_exempt=exempt, **kwargs)[0])
    assert clear_exempt[:2].all() and not clear[:2].any()  # the two tests differ here


def test_a_lying_handle_flush_on_the_table_is_no_handle_an_upright_one_is():
    config = HandleDetectorConfig()
    for clearance_m, found in ((0.0, False), (0.03, True)):
        rod = synthetic.lying_cylinder(synthetic.DEFAULT_OBJECT_XY, 0.015, 0.2, 0.6,
                                       clearance_m)
        cloud = synthetic.render_scene(synthetic.TabletopScene(objects=(rod,)), seed=3).points
        lying = [h for h in detect_handles(cloud, config)
                 if h.kind == 'cylinder' and abs(h.axis[2]) < 0.5]
        assert bool(lying) == found, clearance_m


def test_the_shell_residual_allowed_grows_with_the_depth_noise_at_range():
    assert float(depth_sigma(1.5)) == pytest.approx(0.0012 + 0.0019 * 1.1**2)
    config = HandleDetectorConfig()
    near = max(config.shell_max_rms, config.shell_rms_noise * float(depth_sigma(0.8)))
    far = max(config.shell_max_rms, config.shell_rms_noise * float(depth_sigma(1.6)))
    assert near == config.shell_max_rms  # the head camera's 0.6-1 m: unchanged
    assert far > 1.5 * config.shell_max_rms


def test_the_viewpoint_is_checked_and_defaults_to_the_config():
    cloud = synthetic.render_scene(synthetic.TabletopScene(objects=(
        synthetic.upright_cylinder(synthetic.DEFAULT_OBJECT_XY, 0.03, 0.15),)), seed=0).points
    config = HandleDetectorConfig()
    default = detect_handles(cloud, config)
    same = detect_handles(cloud, config, viewpoint=config.viewpoint)
    assert [h.radius for h in default] == [h.radius for h in same]
    with pytest.raises(InvalidInputError, match='viewpoint'):
        detect_handles(cloud, config, viewpoint=(0.0, 0.0))
    with pytest.raises(InvalidInputError, match='viewpoint'):
        detect_handles(cloud, config, viewpoint=(0.0, math.nan, 0.0))
    off = dataclasses.replace(config, refine_silhouette=False)
    cylinder = [h for h in detect_handles(cloud, off) if h.kind == 'cylinder'][0]
    assert abs(cylinder.radius - 0.03) <= 0.002  # synthetic fits need no silhouette


def test_all_levels_counted_at_once_give_each_levels_own_clearance():
    # The detector counts every level's shells in one pass (clearance_of_levels); each level
    # must get what clearance_with_exemption (and clearance, without a table) gives it alone.
    shells, level = _ring_scene()
    many = _ring_shells_upright_and_tilted(shells)
    coarse = build_level(level.points, level.labels, level.weights, radius=0.045,
                         points_per_radius=4.5, min_voxel=0.005)
    parts, levels = [many.take(np.arange(4)), many.take(np.arange(4, 6)), shells], \
        [level, coarse, level]
    exempt = [np.array([True, True, False, False]), np.array([False, True]),
              np.array([True])]
    kwargs = dict(gap=0.008, step=0.002, max_growth=0.004, max_gap_points=4,
                  min_inner_points=40)
    clear, clear_exempt = clearance_of_levels(parts, levels, table_exempt_by_level=exempt,
                                              **kwargs)
    assert clear_exempt is not None
    for part, lvl, mask, c, e in zip(parts, levels, exempt, clear, clear_exempt, strict=True):
        alone, alone_exempt = clearance_with_exemption(part, lvl, table_exempt=mask, **kwargs)
        assert np.array_equal(c, alone) and np.array_equal(e, alone_exempt)
    assert any(e.any() and not c.all() for c, e in zip(clear, clear_exempt, strict=True))
    plain, none = clearance_of_levels(parts, levels, **kwargs)
    assert none is None
    for part, lvl, c in zip(parts, levels, plain, strict=True):
        assert np.array_equal(c, clearance(part, lvl, **kwargs)[0])
    assert clearance_of_levels([], [], **kwargs) == ([], None)
