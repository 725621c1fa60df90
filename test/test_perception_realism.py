"""What makes the detector hold on real scans: the silhouette check of a flattened fit, samples
per cluster, the table plane in the clearance test (upright shells need no gap), the noise-aware
shell residual, and the viewpoint argument."""

import dataclasses
import math

import numpy as np
import pytest

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.perception import HandleDetectorConfig, detect_handles, synthetic
from ar601m_grasp.perception.detector import _clear_of_table, _sample_per_cluster
from ar601m_grasp.perception.handles import SILHOUETTE_MARGIN, silhouette_radius
from ar601m_grasp.perception.sensor import depth_sigma
from ar601m_grasp.perception.shells import ShellArray, table_gap
from ar601m_grasp.perception.table import TablePlane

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
    assert counts[0] == round(400 * 9000 / 9350)  # its share by size
    assert counts[1] == 100  # the minimum
    assert counts[2] == 50  # all its points
    assert len(np.unique(chosen)) == len(chosen)
    assert np.all(np.diff(chosen) > 0)


def _shell(center, axis, radius=0.02, half_length=0.02):
    return ShellArray(np.array([center], float), np.array([axis], float), np.array([radius]),
                      np.array([half_length]), np.array([0.001]), np.array([50]),
                      np.array([0], dtype=np.int64))


def test_the_gap_to_the_table_of_a_lying_a_tilted_and_an_upright_shell():
    table = TablePlane(UP, 0.13, 1000)  # z = -0.13
    lying = _shell([0.4, 0.0, -0.13 + 0.03], [1.0, 0.0, 0.0])
    assert table_gap(lying, UP, 0.13)[0] == pytest.approx(0.01)  # 3 cm axis, 2 cm radius
    tilt = math.radians(30)
    tilted = _shell([0.4, 0.0, -0.10], [math.cos(tilt), 0.0, math.sin(tilt)])
    expected = 0.03 - 0.02 * math.cos(tilt) - 0.02 * math.sin(tilt)
    assert table_gap(tilted, UP, 0.13)[0] == pytest.approx(expected)
    config = HandleDetectorConfig()
    assert _clear_of_table(lying, table, config)[0]  # 10 mm >= the 8 mm gap
    flush = _shell([0.4, 0.0, -0.13 + 0.025], [1.0, 0.0, 0.0])  # 5 mm above the table
    assert not _clear_of_table(flush, table, config)[0]
    upright = _shell([0.4, 0.0, -0.12], UP)  # reaching into the table: fingers go above
    assert table_gap(upright, UP, 0.13)[0] < 0
    assert _clear_of_table(upright, table, config)[0]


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
