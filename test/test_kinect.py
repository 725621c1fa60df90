"""The simulated Kinect v1: projection, range, noise statistics and a bottle's cloud."""

import dataclasses
import math

import numpy as np
import pybullet
import pytest
from scipy.optimize import least_squares

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.sim.kinect import (
    KinectConfig,
    SimulatedKinect,
    add_noise,
    axial_sigma,
    depth_step,
    depth_to_cloud,
    intrinsics,
    look_at,
    project,
    render_depth,
)
from ar601m_grasp.sim.objects import load_object, object_info

TABLE_TOP = 0.72  # [m]
BOTTLE_RADIUS = 0.065 / 2  # [m], OBJECTS.md
NOISE_STD_TOLERANCE = 0.15  # relative, the brief's
DEPTH_TOLERANCE = 0.5e-3  # [m], noise-free render vs geometry


@pytest.fixture
def client():
    client_id = pybullet.connect(pybullet.DIRECT)
    yield client_id
    pybullet.disconnect(physicsClientId=client_id)


def _static_box(client_id: int, half_extents, position) -> int:
    visual = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=half_extents,
                                        physicsClientId=client_id)
    collision = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half_extents,
                                              physicsClientId=client_id)
    return pybullet.createMultiBody(0.0, collision, visual, basePosition=position,
                                    physicsClientId=client_id)


def _to_world(T_world_optical: np.ndarray, cloud: np.ndarray) -> np.ndarray:
    points = cloud.reshape(-1, 3).astype(np.float64)
    points = points[np.all(np.isfinite(points), axis=1)]
    return points @ T_world_optical[:3, :3].T + T_world_optical[:3, 3]


def test_every_parameter_has_a_description_and_a_range():
    config = KinectConfig()
    for spec in dataclasses.fields(KinectConfig):
        assert spec.metadata['description']
        low, high = spec.metadata['range']
        assert low <= getattr(config, spec.name) <= high


@pytest.mark.parametrize('change', [
    {'width': 0}, {'horizontal_fov_deg': 170.0}, {'min_range_m': 5.0},
    {'render_near_m': 0.6}, {'noise': 'yes'}, {'width': 640.5}, {'lateral_noise_px': -1.0},
])
def test_bad_parameters_are_rejected(change):
    with pytest.raises(InvalidInputError):
        KinectConfig(**change)


def test_look_at_builds_an_optical_frame():
    T = look_at((0.0, 0.0, 1.0), (1.0, 0.0, 0.0))
    rotation = T[:3, :3]
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(rotation[:, 2], np.array([1.0, 0.0, -1.0]) / math.sqrt(2))
    assert rotation[2, 0] == pytest.approx(0.0), 'image x stays horizontal'
    assert rotation[2, 1] < 0.0, 'image y points down'
    with pytest.raises(InvalidInputError):
        look_at((0.0, 0.0, 1.0), (0.0, 0.0, 0.0))


def test_depth_to_cloud_inverts_projection():
    config = KinectConfig()
    camera = intrinsics(config)
    rng = np.random.default_rng(0)
    rows = rng.integers(0, config.height, 50)
    cols = rng.integers(0, config.width, 50)
    depth = np.full((config.height, config.width), np.nan, dtype=np.float32)
    depth[rows, cols] = rng.uniform(0.5, 4.0, 50)
    cloud = depth_to_cloud(depth, camera)
    assert cloud.shape == (config.height, config.width, 3) and cloud.dtype == np.float32
    pixels = project(cloud[rows, cols], camera)
    np.testing.assert_allclose(pixels, np.column_stack([cols, rows]), atol=1e-3)
    np.testing.assert_array_equal(cloud[rows, cols, 2], depth[rows, cols])
    assert np.isnan(cloud).sum() == 3 * (depth.size - np.isfinite(depth).sum())


def test_render_matches_a_plane_and_has_no_return_outside_the_range(client):
    """A floor seen at a grazing angle, from nearer than 0.5 m to the horizon: every pixel."""
    config = KinectConfig()
    _static_box(client, (20.0, 20.0, 0.5), (0.0, 0.0, -0.5))
    # Rolled (up tilted) so that depth varies along the rows as well as the columns.
    T_world_optical = look_at((0.0, 0.0, 0.3), (1.0, 0.4, 0.0), up=(0.0, 0.4, 1.0))
    depth = render_depth(client, T_world_optical, config)
    assert depth.shape == (config.height, config.width) and depth.dtype == np.float32
    camera = intrinsics(config)
    rows, cols = np.indices(depth.shape)
    rays = np.stack([(cols - camera.cx) / camera.fx, (rows - camera.cy) / camera.fy,
                     np.ones(depth.shape)], axis=-1)
    # The floor z = 0 in the optical frame: n . p = offset.
    normal = T_world_optical[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    offset = -T_world_optical[2, 3]
    with np.errstate(divide='ignore'):
        expected = offset / (rays @ normal)
    expected[expected <= 0.0] = np.inf  # rays above the horizon
    inside = (expected > config.min_range_m + 0.01) & (expected < config.max_range_m - 0.01)
    outside = (expected < config.min_range_m - 0.01) | (expected > config.max_range_m + 0.01)
    too_near = expected < config.min_range_m - 0.01
    assert inside.sum() > 100000 and too_near.sum() > 1000 and (outside & ~too_near).sum() > 1000
    assert np.all(np.isfinite(depth[inside]))
    np.testing.assert_allclose(depth[inside], expected[inside], atol=DEPTH_TOLERANCE)
    assert np.all(np.isnan(depth[outside]))
    finite = depth[np.isfinite(depth)]
    assert finite.min() >= config.min_range_m and finite.max() <= config.max_range_m


def test_rendered_point_lies_where_it_projects(client):
    """The centre of a box's face, projected to a pixel, comes back from the cloud."""
    config = KinectConfig(noise=False)
    centre, half = np.array([1.2, 0.1, 0.9]), 0.05
    _static_box(client, (half, half, half), centre)
    face_centre = centre - (half, 0.0, 0.0)  # the face x = 1.15 looks at the camera
    T_world_optical = look_at((0.0, -0.2, 1.3), (1.0, 0.3, 0.8))
    kinect = SimulatedKinect(config)
    depth, cloud = kinect.capture(client, T_world_optical, None)
    face_optical = np.linalg.inv(T_world_optical) @ np.append(face_centre, 1.0)
    u, v = np.rint(project(face_optical[None, :3], kinect.intrinsics)[0]).astype(int)
    point = (T_world_optical @ np.append(cloud[v, u], 1.0))[:3]
    assert point[0] == pytest.approx(face_centre[0], abs=DEPTH_TOLERANCE)
    # Rounding to the pixel moves the point by half a pixel footprint [m], more on a tilted face.
    footprint = face_optical[2] / min(kinect.intrinsics.fx, kinect.intrinsics.fy)
    assert np.linalg.norm(point - face_centre) < 2.0 * footprint
    assert depth[v, u] == pytest.approx(cloud[v, u, 2])
    assert np.isfinite(depth).sum() < 0.2 * depth.size, 'only the box returns'


@pytest.mark.parametrize('distance', [1.0, 2.0])
def test_noise_spread_on_a_wall_matches_the_model(client, distance):
    config = KinectConfig()
    _static_box(client, (0.05, 5.0, 5.0), (distance + 0.05, 0.0, 1.0))
    T_world_optical = look_at((0.0, 0.0, 1.0), (1.0, 0.0, 1.0))
    clean = render_depth(client, T_world_optical, config)
    assert np.all(np.isfinite(clean))
    np.testing.assert_allclose(clean, distance, atol=DEPTH_TOLERANCE)
    noisy = add_noise(clean, config, np.random.default_rng(1))
    sigma = float(axial_sigma(distance, config))
    step = float(depth_step(distance, config))
    # Rounding to a grid of step s adds s^2 / 12 of variance (Sheppard) to the Gaussian's.
    expected = math.sqrt(sigma**2 + step**2 / 12.0)
    values = noisy[np.isfinite(noisy)]
    assert values.size > 0.99 * noisy.size
    assert np.std(values) == pytest.approx(expected, rel=NOISE_STD_TOLERANCE)
    assert np.mean(values) == pytest.approx(distance, abs=0.1 * sigma)
    # Without the quantisation the spread is the axial model's alone.
    smooth = add_noise(clean, dataclasses.replace(config, disparity_step_px=0.0),
                       np.random.default_rng(1))
    assert np.std(smooth) == pytest.approx(sigma, rel=0.02)


def test_quantised_depths_lie_on_the_disparity_grid():
    config = dataclasses.replace(KinectConfig(), axial_noise_base_m=0.0,
                                 axial_noise_quadratic_per_m=0.0, lateral_noise_px=0.0)
    depth = np.random.default_rng(2).uniform(0.6, 3.9, (40, 50))
    quantised = add_noise(depth, config, np.random.default_rng(3))
    steps = config.disparity_focal_px * config.baseline_m / quantised / config.disparity_step_px
    np.testing.assert_allclose(steps, np.rint(steps), atol=1e-3)
    np.testing.assert_array_less(np.abs(quantised - depth), depth_step(depth, config) * 0.51)


def test_lateral_noise_moves_an_edge_by_the_pixel_spread():
    """A depth step: a pixel next to it reads the far side when its offset rounds across."""
    config = dataclasses.replace(KinectConfig(), axial_noise_base_m=0.0,
                                 axial_noise_quadratic_per_m=0.0, disparity_step_px=0.0)
    depth = np.full((400, 100), 1.0)
    depth[:, 50:] = 2.0
    noisy = add_noise(depth, config, np.random.default_rng(4))
    flipped = np.mean(noisy[:, 49] == 2.0)
    # P(N(0, sigma) rounds to +1 or more) = P(N > 0.5) for nearest-pixel resampling.
    expected = 0.5 * math.erfc(0.5 / (config.lateral_noise_px * math.sqrt(2.0)))
    assert flipped == pytest.approx(expected, abs=0.04)
    assert set(np.unique(noisy)) <= {1.0, 2.0}


def test_capture_needs_a_generator_with_noise_on(client):
    with pytest.raises(InvalidInputError):
        SimulatedKinect().capture(client, look_at((0, 0, 1), (1, 0, 1)), None)
    with pytest.raises(InvalidInputError):
        render_depth(client, np.diag([1.0, 1.0, 2.0, 1.0]), KinectConfig())


def _fit_circle(points_xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle (centre (2,), radius) through points (N, 2): algebraic, geometric."""
    a = np.column_stack([2.0 * points_xy, np.ones(len(points_xy))])
    b = np.sum(points_xy**2, axis=1)
    (cx, cy, c), *_ = np.linalg.lstsq(a, b, rcond=None)
    start = np.array([cx, cy, math.sqrt(c + cx * cx + cy * cy)])

    def residual(x):
        return np.linalg.norm(points_xy - x[:2], axis=1) - x[2]

    fit = least_squares(residual, start, loss='soft_l1', f_scale=0.002)
    return fit.x[:2], float(fit.x[2])


@pytest.mark.parametrize('elevation_deg', [45.0, 60.0])
def test_noisy_cloud_of_the_bottle_fits_its_cylinder(client, elevation_deg):
    _static_box(client, (0.4, 0.6, TABLE_TOP / 2), (0.6, 0.0, TABLE_TOP / 2))
    bottle_xy = np.array([0.6, -0.1])
    load_object(client, 'bottle', position=(*bottle_xy, TABLE_TOP))
    target = np.array([*bottle_xy, TABLE_TOP + 0.1])
    elevation = math.radians(elevation_deg)
    eye = target + 0.8 * np.array([-math.cos(elevation), 0.0, math.sin(elevation)])
    T_world_optical = look_at(eye, target)
    _, cloud = SimulatedKinect().capture(client, T_world_optical, np.random.default_rng(5))
    points = _to_world(T_world_optical, cloud)
    height = points[:, 2] - TABLE_TOP
    near_axis = np.linalg.norm(points[:, :2] - bottle_xy, axis=1) < 2 * BOTTLE_RADIUS
    body = points[(height > 0.03) & (height < 0.12) & near_axis]
    assert len(body) > 500
    centre, radius = _fit_circle(body[:, :2])
    assert radius == pytest.approx(BOTTLE_RADIUS, abs=0.003)
    assert np.linalg.norm(centre - bottle_xy) < 0.005
    assert object_info('bottle').height > 0.12, 'the band lies on the body'
