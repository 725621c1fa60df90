"""Unit tests of the perception building blocks: quadrics, circles, planes, clusters, voxels,
shells, alignment, cylinder and box fits, and the synthetic Kinect."""

import math

import numpy as np
import pytest

from ar601m_grasp.experiments import synthetic
from ar601m_grasp.perception.boxes import box_surface_distance, fit_upright_box
from ar601m_grasp.perception.cloud import voxel_downsample, voxel_downsample_rows, workspace_mask
from ar601m_grasp.perception.handles import align_shells, canonical_axis, fit_cylinder
from ar601m_grasp.perception.neighbourhoods import (
    Neighbourhoods,
    ScaleLevel,
    build_level,
    gather,
    level_radii,
)
from ar601m_grasp.perception.quadric import (
    _N_TENSOR,
    fit_quadrics_taubin,
    lower_triangular_inverse,
    monomials,
    surface_patches,
)
from ar601m_grasp.perception.shells import (
    ShellArray,
    _ClearanceRule,
    clearance,
    fit_circles_taubin,
    fit_shells,
)
from ar601m_grasp.perception.table import (
    TablePlane,
    cluster_on_grid,
    cluster_points,
    fit_table_plane,
)
from ar601m_grasp.perception.vectors import mean_std, median, percentiles


def _rng(seed=0):
    return np.random.default_rng(seed)


# --- quadrics ---

def test_gradient_tensor_matches_finite_differences():
    q = _rng().normal(size=(40, 3))
    eps = 1e-6
    jac = np.stack([(monomials(q + eps * e) - monomials(q - eps * e)) / (2 * eps)
                    for e in np.eye(3)], axis=1)  # (P, 3, 10)
    N_fd = np.einsum('pka,pkb->ab', jac, jac)
    N = np.einsum('abc,c->ab', _N_TENSOR, monomials(q).sum(axis=0))
    np.testing.assert_allclose(N, N_fd, atol=1e-6)


def test_lower_triangular_inverse_matches_numpy():
    A = _rng().normal(size=(50, 9, 9))
    L = np.linalg.cholesky(A @ np.swapaxes(A, 1, 2) + 9 * np.eye(9))
    np.testing.assert_allclose(lower_triangular_inverse(L), np.linalg.inv(L), atol=1e-10)


def _patches(points_local, scale):
    q = points_local / scale
    return surface_patches(fit_quadrics_taubin(q, np.ones(q.shape[:2])))


def test_taubin_on_a_sphere_gives_both_curvatures():
    rng = _rng(1)
    radius = 0.03
    S, K = 20, 60
    direction = rng.normal(size=(S, K, 3)) * [0.3, 0.3, 0.0] + [0, 0, 1]
    direction /= np.linalg.norm(direction, axis=2, keepdims=True)
    sample = np.array([0, 0, radius])
    patches = _patches(radius * direction - sample, 0.02)
    # Curvatures come in the fit's units: the neighbourhood scale 0.02 m over the radius.
    np.testing.assert_allclose(np.abs(patches.curvature_max), 0.02 / radius, rtol=1e-6)
    np.testing.assert_allclose(np.abs(patches.curvature_min), 0.02 / radius, rtol=1e-6)
    np.testing.assert_allclose(np.abs(patches.normal[:, 2]), 1.0, atol=1e-9)
    assert patches.valid.all()


@pytest.mark.parametrize('radius', [0.01, 0.03, 0.05])
def test_taubin_on_a_cylinder_gives_radius_and_axis(radius):
    rng = _rng(2)
    S, K = 30, 64
    rho = 0.025
    angle = rng.uniform(-1, 1, (S, K)) * min(rho / radius, 1.2)
    axial = rng.uniform(-rho, rho, (S, K))
    points = np.stack([radius * np.cos(angle), radius * np.sin(angle), axial], axis=-1)
    points += rng.normal(scale=2e-4, size=points.shape)
    patches = _patches(points - [radius, 0, 0], rho)
    curvature_radius = rho / np.abs(patches.curvature_max)
    assert np.median(np.abs(curvature_radius - radius)) < 0.05 * radius
    assert np.median(np.abs(patches.axis[:, 2])) > math.cos(math.radians(2))
    assert np.median(np.abs(patches.normal[:, 0])) > 0.999


@pytest.mark.parametrize('noise', [1e-3, 0.03])
def test_taubin_on_a_plane_is_flat_or_flagged(noise):
    # Taubin's fit likes a double plane on noisy flat data; its curvature is then noise
    # over a vanishing gradient and must be flagged, while the normal stays right.
    rng = _rng(3)
    S = 200
    points = np.concatenate([rng.uniform(-1, 1, (S, 50, 2)), np.zeros((S, 50, 1))], axis=2)
    points[..., 2] += rng.normal(scale=noise, size=(S, 50))
    patches = _patches(points, 1.0)
    assert np.mean(patches.valid) >= 0.9
    trusted = patches.curvature_valid
    assert np.mean(np.abs(patches.normal[trusted, 2]) > 0.995) >= 0.95
    assert np.mean(np.abs(patches.normal[:, 2]) > 0.99) >= 0.9
    # A curvature radius under 4 neighbourhood radii is what the detector takes as curved.
    curved = np.abs(patches.curvature_max) > 0.25
    assert np.mean(curved & trusted) <= 0.02


# --- circles ---

def test_circle_fit_recovers_arcs_and_rejects_lines():
    rng = _rng(4)
    S, K = 6, 40
    centre = rng.normal(size=(S, 2))
    radius = rng.uniform(0.5, 2.0, S)
    t = rng.uniform(-1.0, 1.0, (S, K))  # arcs of about 115 degrees
    u = centre[:, :1] + radius[:, None] * np.cos(t)
    v = centre[:, 1:] + radius[:, None] * np.sin(t)
    weights = np.ones((S, K))
    weights[:, 30:] = 0.0
    u[:, 30:], v[:, 30:] = 1e3, -1e3  # padding must not matter
    cu, cv, r, rms = fit_circles_taubin(u, v, weights)
    np.testing.assert_allclose(np.c_[cu, cv], centre, atol=1e-8)
    np.testing.assert_allclose(r, radius, rtol=1e-8)
    assert np.all(rms < 1e-8)
    line_u = np.linspace(0, 1, K)[None, :]
    _, _, r_line, _ = fit_circles_taubin(line_u, 2 * line_u, np.ones((1, K)))
    assert not np.isfinite(r_line[0]) or r_line[0] > 1e3


# --- table and clusters ---

def test_ransac_finds_a_tilted_table_and_skips_a_wall():
    rng = _rng(5)
    normal = np.array([0.1, -0.05, 1.0])
    normal /= np.linalg.norm(normal)
    e1 = np.cross(normal, [1, 0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    plane = rng.uniform(-0.4, 0.4, (3000, 2)) @ np.stack([e1, e2]) + normal * -0.1
    plane += rng.normal(scale=0.001, size=plane.shape) * normal
    wall = np.c_[np.full(4000, 0.8), rng.uniform(-1, 1, (4000, 2))]  # larger, vertical
    clutter = rng.uniform(-0.3, 0.3, (500, 3)) + [0, 0, 0.1]
    points = np.concatenate([plane, wall, clutter])
    table = fit_table_plane(points, distance=0.005, iterations=200, sample_points=2000,
                            max_tilt_deg=20, min_fraction=0.1, rng=rng)
    assert table is not None
    assert table.normal @ normal > math.cos(math.radians(0.5))
    assert abs(table.offset - 0.1) < 0.002
    assert np.all(np.abs(table.height(plane)) < 0.005)
    vertical_only = fit_table_plane(wall, distance=0.005, iterations=200, sample_points=2000,
                                    max_tilt_deg=20, min_fraction=0.1, rng=rng)
    assert vertical_only is None


def test_dbscan_separates_blobs_and_marks_noise():
    rng = _rng(6)
    big = rng.uniform(0, 0.03, size=(300, 3))
    small = rng.uniform(0, 0.02, size=(100, 3)) + [0.2, 0, 0]
    stray = np.array([[1.0, 1.0, 1.0]])
    points = np.concatenate([small, stray, big])
    labels = cluster_points(points, distance=0.01, min_neighbours=4, min_points=10)
    assert set(np.unique(labels[101:])) == {0}  # the largest cluster is 0
    assert set(np.unique(labels[:100])) == {1}
    assert labels[100] == -1
    grid_labels = cluster_on_grid(points, distance=0.01, min_neighbours=3, min_points=10)
    assert len(set(grid_labels[101:]) - {-1}) == 1 and len(set(grid_labels[:100]) - {-1}) == 1
    assert grid_labels[100] == -1


# --- cloud ---

def test_workspace_mask_drops_nan_outside_and_far_points():
    points = np.array([[0.5, 0, 0], [np.nan, 0, 0], [2.0, 0, 0], [0.5, 0, np.inf],
                       [0.9, 0.9, 0.9]])
    mask = workspace_mask(points.T, lower=(0, -1, -1), upper=(1, 1, 1), max_range=1.2)
    assert mask.tolist() == [True, False, False, False, False]


def test_voxel_grid_dense_and_sorted_paths_agree_and_keep_labels_apart():
    import ar601m_grasp.perception.cloud as cloud

    rng = _rng(7)
    points = rng.uniform(0, 0.1, (5000, 3))
    labels = rng.integers(0, 3, 5000)
    weights = rng.uniform(1, 3, 5000)
    dense = voxel_downsample(points, 0.01, labels, weights)
    saved = cloud._DENSE_CELLS_PER_POINT, cloud._DENSE_MIN_CELLS
    try:
        cloud._DENSE_CELLS_PER_POINT, cloud._DENSE_MIN_CELLS = 0, 0
        sort = voxel_downsample(points, 0.01, labels, weights)
    finally:
        cloud._DENSE_CELLS_PER_POINT, cloud._DENSE_MIN_CELLS = saved
    np.testing.assert_allclose(dense.points, sort.points)
    np.testing.assert_array_equal(dense.labels, sort.labels)
    assert np.all(dense.labels[dense.index] == labels)
    np.testing.assert_allclose(dense.counts.sum(), weights.sum())
    np.testing.assert_allclose(dense.counts @ dense.points, weights @ points)


def test_level_radii_are_geometric_and_span_the_range():
    radii = level_radii(0.02, 0.06, 1.45)
    assert radii[0] == pytest.approx(0.02) and radii[-1] == pytest.approx(0.06)
    ratios = radii[1:] / radii[:-1]
    np.testing.assert_allclose(ratios, ratios[0])
    assert ratios[0] <= 1.45


# --- shells, clearance, alignment ---

def _cylinder_points(radius, length, spacing, rng, axis=2):
    count = int(2 * np.pi * radius * length / spacing**2)
    angle = rng.uniform(0, 2 * np.pi, count)
    along = rng.uniform(-length / 2, length / 2, count)
    points = np.stack([radius * np.cos(angle), radius * np.sin(angle), along], axis=1)
    return np.roll(points, axis - 2, axis=1)


def _level(points, radius=0.03):
    from scipy.spatial import cKDTree

    return ScaleLevel(radius, 0.003, points, np.zeros(len(points), dtype=np.int64),
                      np.ones(len(points)), cKDTree(points))


def _shells(center, axis, radius, half_length=0.02, cluster=0):
    n = len(center)
    return ShellArray(np.asarray(center, float), np.asarray(axis, float),
                      np.full(n, radius), np.full(n, half_length), np.zeros(n),
                      np.full(n, 100), np.full(n, cluster))


def _clearance_by_steps(rule, shell, excess, count):
    """The clearance rule as defined, one pass over the points per growth step."""
    clear = np.zeros(count, dtype=bool)
    inner_out, gap_out = np.zeros(count, dtype=np.int64), np.zeros(count, dtype=np.int64)
    for k in range(rule.steps):
        growth = k * rule.step
        inside = excess <= growth
        inner = np.bincount(shell[inside], minlength=count)
        ring = np.bincount(shell[~inside & (excess <= growth + rule.gap)], minlength=count)
        ok = (ring <= rule.max_gap_points) & (inner >= rule.min_inner_points) & ~clear
        first = ok | ((k == 0) & ~clear)
        inner_out[first], gap_out[first] = inner[first], ring[first]
        clear |= ok
    return clear, inner_out, gap_out


@pytest.mark.parametrize('seed', range(6))
def test_clearance_counts_match_the_step_by_step_rule(seed):
    # The binary search over the steps must count a point exactly on a ring's edge as the
    # comparisons of one pass per step do: a tenth of the points sit on the edges.
    rng = np.random.default_rng(seed)
    count, points = int(rng.integers(1, 200)), int(rng.integers(0, 5_000))
    rule = _ClearanceRule(0.008, 0.002, 0.008, int(rng.integers(0, 6)),
                          int(rng.integers(1, 40)))
    shell = rng.integers(0, count, points)
    excess = rng.normal(0.0, 0.01, points)
    edges = [k * rule.step + extra for k in range(rule.steps) for extra in (0.0, rule.gap)]
    excess[:points // 10] = rng.choice(edges, points // 10)
    for got, want in zip(rule.apply(shell, excess, count),
                         _clearance_by_steps(rule, shell, excess, count), strict=True):
        assert np.array_equal(got, want)


def test_clearance_passes_a_free_cylinder_and_fails_one_next_to_a_wall():
    rng = _rng(8)
    points = _cylinder_points(0.02, 0.2, 0.003, rng)
    shells = _shells([[0, 0, 0]], [[0, 0, 1]], 0.02)
    kwargs = dict(gap=0.008, step=0.002, max_growth=0.008, max_gap_points=4,
                  min_inner_points=40)
    clear, inner, _ = clearance(shells, _level(points), **kwargs)
    assert clear[0] and inner[0] >= 40
    wall = np.c_[np.full(400, 0.026), rng.uniform(-0.05, 0.05, (400, 2))]
    blocked, _, gap = clearance(shells, _level(np.concatenate([points, wall])), **kwargs)
    assert not blocked[0] and gap[0] > 4


def test_alignment_groups_shells_by_line_and_radius():
    z = np.linspace(-0.1, 0.1, 20)
    line_a = np.c_[np.zeros(20), np.zeros(20), z]
    line_b = np.c_[np.full(20, 0.2), np.zeros(20), z]
    centers = np.concatenate([line_a, line_b, line_a[:10]])
    axes = np.tile([0.0, 0.0, 1.0], (50, 1))
    shells = ShellArray(centers, axes, np.r_[np.full(40, 0.02), np.full(10, 0.04)],
                        np.full(50, 0.02), np.zeros(50), np.full(50, 100), np.zeros(50, int))
    sets = align_shells(shells, distance=0.02, orientation=0.3, radius_tolerance=0.005,
                        min_shells=5, max_sets=10)
    groups = sorted(sorted(s.tolist()) for s in sets)
    assert groups == [list(range(0, 20)), list(range(20, 40)), list(range(40, 50))]


def test_cylinder_fit_recovers_a_tilted_cylinder_from_a_rough_guess():
    rng = _rng(9)
    points = _cylinder_points(0.03, 0.2, 0.004, rng)
    points = points[points[:, 0] > 0]  # the visible half
    points += rng.normal(scale=0.001, size=points.shape)
    R = synthetic.Rotation.from_euler('xyz', [0.4, -0.3, 0.2]).as_matrix()
    center = np.array([0.4, -0.1, 0.05])
    points = points @ R.T + center
    axis_true = R[:, 2]
    guess_axis = axis_true + [0.05, -0.03, 0.0]
    fit = fit_cylinder(points, center + 0.005, guess_axis, 0.026, band=0.01,
                       axial_range=(-0.08, 0.08), iterations=8)
    assert fit is not None
    assert abs(fit.radius - 0.03) < 5e-4
    assert abs(fit.axis @ axis_true) > math.cos(math.radians(0.5))
    d = fit.point - center
    assert np.linalg.norm(d - (d @ axis_true) * axis_true) < 5e-4


def test_canonical_axis_is_unit_on_the_same_line_and_up_or_forward():
    axes = _rng(10).normal(size=(200, 3))
    out = canonical_axis(axes)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0)
    np.testing.assert_allclose(np.abs(np.einsum('ij,ij->i', out, axes)),
                               np.linalg.norm(axes, axis=1))
    steep = np.abs(out[:, 2]) >= 0.5
    assert np.all(out[steep, 2] > 0) and np.all(out[~steep, 0] >= 0)
    np.testing.assert_allclose(canonical_axis(-axes), out)


# --- boxes ---

@pytest.mark.parametrize('count', [1, 2, 7, 10, 1_001, 4_096])
def test_mean_std_and_median_give_numpys_bits(count):
    # The box fit's decisions (a side seen or not, its plane) compare these with
    # thresholds: the fast versions must not move them by a single bit.
    values = np.random.default_rng(count).normal(0.3, 0.05, count) ** 3
    mean, std = mean_std(values)
    assert mean == float(np.mean(values)) and std == float(np.std(values))
    assert median(values) == float(np.median(values))
    assert median(np.sort(values)[::-1].copy()) == float(np.median(values))


@pytest.mark.parametrize('count', [1, 2, 3, 10, 100, 5_237])
@pytest.mark.parametrize('q', [[2.0, 98.0], [98.0], [0.5, 99.5], [0.0, 100.0], [50.0]])
def test_percentiles_give_numpys_bits(count, q):
    # Box sides and handle extents come from these: the same bits as np.percentile's.
    values = np.random.default_rng(count).normal(0.3, 0.05, count) ** 3
    assert np.array_equal(percentiles(values, q), np.percentile(values, q))


def test_box_surface_distance_is_zero_on_faces_and_grows_off_them():
    R = np.eye(3)
    size = np.array([0.06, 0.04, 0.1])
    on_faces = np.array([[0.03, 0.0, 0.0], [0.0, -0.02, 0.01], [0.01, 0.0, 0.05]])
    np.testing.assert_allclose(box_surface_distance(on_faces, np.zeros(3), R, size), 0.0,
                               atol=1e-12)
    off = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]])
    np.testing.assert_allclose(box_surface_distance(off, np.zeros(3), R, size), [0.02, 0.02])


def test_box_fit_from_visible_faces_and_the_table():
    box = synthetic.upright_box(synthetic.DEFAULT_OBJECT_XY, (0.063, 0.04, 0.105), 0.5)
    rendered = synthetic.render_scene(synthetic.TabletopScene(objects=(box,)), seed=3)
    points = rendered.points[rendered.labels == 1]
    table = TablePlane(np.array([0.0, 0.0, 1.0]), -synthetic.DEFAULT_TABLE_Z, 0)
    fit = fit_upright_box(points, np.empty((0, 3)), table, side_normal_cos=0.35,
                          fit_distance=0.006)
    assert fit is not None
    np.testing.assert_allclose(fit.size, [0.063, 0.04, 0.105], atol=0.003)
    assert fit.fit_fraction > 0.9
    np.testing.assert_allclose(fit.center, box.center, atol=0.003)
    assert abs(fit.rotation[:, 2] @ [0, 0, 1]) > 0.9999
    np.testing.assert_allclose(np.linalg.det(fit.rotation), 1.0)


# --- the synthetic Kinect ---

def test_render_sees_only_the_near_half_of_a_cylinder_with_the_kinect_noise():
    xy = synthetic.DEFAULT_OBJECT_XY
    cylinder = synthetic.upright_cylinder(xy, 0.03, 0.15)
    scene = synthetic.TabletopScene(objects=(cylinder,))
    clean = synthetic.render_scene(scene, seed=None)
    assert clean.points.shape == (480, 640, 3) and clean.labels.shape == (480, 640)
    side = clean.points[clean.labels == 1]
    side = side[side[:, 2] < synthetic.DEFAULT_TABLE_Z + 0.15 - 1e-6]
    radial = np.linalg.norm(side[:, :2] - xy, axis=1)
    np.testing.assert_allclose(radial, 0.03, atol=1e-9)
    eye = synthetic.head_camera_pose()[:3, 3]
    toward = (eye[:2] - xy) / np.linalg.norm(eye[:2] - xy)
    assert np.all((side[:, :2] - xy) @ toward > -1e-9)  # never the far half
    noisy = synthetic.render_scene(scene, seed=1)
    same = (noisy.labels == 1) & (clean.labels == 1)
    depth_clean = np.linalg.norm(clean.points[same] - eye, axis=1)
    depth_noisy = np.linalg.norm(noisy.points[same] - eye, axis=1)
    ratio = (depth_noisy - depth_clean) / depth_clean
    z = (clean.points[same] - eye) @ synthetic.head_camera_pose()[:3, 2]
    sigma = synthetic.DepthCamera().depth_sigma(z)
    assert 0.9 < np.std(ratio * z / sigma) < 1.1
    assert np.all(np.isnan(noisy.points[noisy.labels == -1]))


def test_look_at_points_the_optical_axis_at_the_target():
    T = synthetic.look_at([0.0, 0.0, 0.5], [0.5, -0.2, -0.1])
    direction = np.array([0.5, -0.2, -0.6]) / np.linalg.norm([0.5, -0.2, -0.6])
    np.testing.assert_allclose(T[:3, 2], direction)
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    assert T[2, 1] < 0  # image y (down) points downwards


def test_voxel_grid_of_rows_is_the_grid_of_the_points():
    rng = _rng(11)
    points = rng.uniform(-0.2, 0.2, (3000, 3))
    labels = rng.integers(0, 4, 3000)
    of_points = voxel_downsample(points, 0.01, labels)
    of_rows = voxel_downsample_rows(np.ascontiguousarray(points.T), 0.01, labels)
    for name in ('points', 'labels', 'counts', 'index'):
        assert np.array_equal(getattr(of_points, name), getattr(of_rows, name))
    assert len(voxel_downsample_rows(np.empty((3, 0)), 0.01).points) == 0


def test_levels_fitted_in_one_batch_give_each_levels_own_shells():
    # The detector's second pass joins the levels' neighbourhoods into one batch: a shell
    # must not depend on which other neighbourhoods share its call, and a level with fewer
    # points than max_neighbours is padded.
    rng = _rng(12)
    points = _cylinder_points(0.03, 0.2, 0.002, rng)
    labels = np.zeros(len(points), dtype=np.int64)
    parts, fitted = [], []
    for radius, count in ((0.02, len(points)), (0.04, len(points)), (0.03, 40)):
        level = build_level(points[:count], labels[:count], np.ones(count), radius=radius,
                            points_per_radius=4.5, min_voxel=0.003)
        centres = level.points[rng.choice(len(level.points), 7, replace=False)]
        near = gather(level, centres, np.zeros(7, dtype=np.int64), max_neighbours=64)
        patches = surface_patches(fit_quadrics_taubin(near.local, near.weights))
        fitted.append(fit_shells(near, patches, centres, np.zeros(7, dtype=np.int64)))
        parts.append((near, centres))
    assert parts[2][0].local.shape[1] < 64  # the padded level
    batch = Neighbourhoods.concatenate([near for near, _ in parts])
    centres = np.concatenate([c for _, c in parts])
    shells = fit_shells(batch, surface_patches(fit_quadrics_taubin(batch.local, batch.weights)),
                        centres, np.zeros(len(centres), dtype=np.int64))
    alone = ShellArray.concatenate(fitted)
    for name in ('center', 'axis', 'radius', 'half_length', 'rms', 'num_points'):
        np.testing.assert_allclose(getattr(shells, name), getattr(alone, name), rtol=1e-9,
                                   atol=1e-12, err_msg=name)
    for name in ('center', 'radius', 'half_length'):  # unpadded levels: the same bits
        assert np.array_equal(getattr(shells, name)[:14], getattr(alone, name)[:14])
    np.testing.assert_allclose(shells.radius[:14], 0.03, atol=0.002)
