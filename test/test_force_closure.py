"""Force closure and Ferrari-Canny epsilon: textbook grasps, invariants, cross-checks, errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.grasp import force_closure
from ar601m_grasp.grasp.force_closure import (
    Contact,
    PlanarContact,
    box_contact,
    contact_wrenches,
    cylinder_contact,
    evaluate_grasp,
    evaluate_planar_grasp,
    friction_cone_edges,
    planar_contact_wrenches,
    planar_friction_cone_edges,
)

BOTTLE_RADIUS_M = 0.065 / 2.0  # shared/OBJECTS.md: bottle body diameter 0.065 m
AXIS_Z = np.array([0.0, 0.0, 1.0])
ORIGIN = np.zeros(3)


def _on_cylinder(angle_rad: float, height_m: float = 0.0, *, radius: float = BOTTLE_RADIUS_M,
                 center: np.ndarray = ORIGIN, axis: np.ndarray = AXIS_Z,
                 rotation: Rotation | None = None) -> Contact:
    """A contact on a cylinder with axis z, from a finger point 5 mm outside the surface."""
    local = np.array([np.cos(angle_rad) * (radius + 0.005),
                      np.sin(angle_rad) * (radius + 0.005), height_m])
    if rotation is not None:
        return cylinder_contact(center + rotation.apply(local), cylinder_center=center,
                                cylinder_axis=rotation.apply(axis), radius=radius)
    return cylinder_contact(center + local, cylinder_center=center, cylinder_axis=axis,
                            radius=radius)


def _planar_on_circle(angle_rad: float, radius: float = BOTTLE_RADIUS_M) -> PlanarContact:
    outward = np.array([np.cos(angle_rad), np.sin(angle_rad)])
    return PlanarContact(radius * outward, -outward)


# A power grasp on the bottle body: thumb on one side, four fingers at different heights
# wrapping the other side (fingertips at 150 deg, middle phalanges at 215 deg), as the
# finger solver will produce them: (angle [rad], height [m]).
POWER_GRASP = (
    [(0.0, 0.0), (np.radians(-30.0), -0.015)]                       # thumb tip, thumb base
    + [(np.radians(150.0), z) for z in (0.03, 0.01, -0.01, -0.03)]  # fingertips
    + [(np.radians(215.0), z) for z in (0.02, -0.02)]               # middle phalanges
)


def _power_grasp(**kwargs: object) -> list[Contact]:
    return [_on_cylinder(a, z, **kwargs) for a, z in POWER_GRASP]  # type: ignore[arg-type]


def _lp_margin(wrenches: np.ndarray) -> float:
    """Largest t with sum(lam w) = 0, sum(lam) = 1, lam >= t: > 0 iff 0 is in the relative
    interior of the hull (an independent check of the verdict, by linear programming)."""
    count, dim = wrenches.shape
    objective = np.zeros(count + 1)
    objective[-1] = -1.0
    a_eq = np.zeros((dim + 1, count + 1))
    a_eq[:dim, :count] = wrenches.T
    a_eq[dim, :count] = 1.0
    b_eq = np.zeros(dim + 1)
    b_eq[dim] = 1.0
    a_ub = np.hstack([-np.eye(count), np.ones((count, 1))])
    result = linprog(objective, A_ub=a_ub, b_ub=np.zeros(count), A_eq=a_eq, b_eq=b_eq,
                     bounds=[(0.0, None)] * count + [(None, None)], method='highs')
    if result.status == 2:  # infeasible: the origin is not in the hull at all
        return -np.inf
    assert result.status == 0, result.message
    return float(-result.fun)


def _lp_force_closure(wrenches: np.ndarray) -> bool:
    full_dimensional = np.linalg.matrix_rank(wrenches - wrenches.mean(axis=0)) == \
        wrenches.shape[1]
    return bool(full_dimensional and _lp_margin(wrenches) > 1e-9)


# --- textbook grasps --------------------------------------------------------------------

@pytest.mark.parametrize('mu', [0.2, 0.5, 1.0])
def test_planar_antipodal_pair_closes_with_the_analytic_epsilon(mu: float) -> None:
    contacts = [_planar_on_circle(0.0), _planar_on_circle(np.pi)]
    quality = evaluate_planar_grasp(contacts, mu=mu)
    assert quality.force_closure, quality.message
    # The four wrenches (-+1, +-mu, +-mu) (L = r) form a tetrahedron whose faces all lie
    # mu / sqrt(mu^2 + 2) from the origin.
    assert quality.epsilon == pytest.approx(mu / np.sqrt(mu**2 + 2.0), rel=1e-9)
    assert quality.torque_scale == pytest.approx(BOTTLE_RADIUS_M)


def test_planar_antipodal_pair_without_friction_does_not_close() -> None:
    quality = evaluate_planar_grasp([_planar_on_circle(0.0), _planar_on_circle(np.pi)], mu=0.0)
    assert not quality.force_closure
    assert quality.epsilon == 0.0


@pytest.mark.parametrize('mu', [0.5, 1.0, 3.0])
def test_spatial_antipodal_pair_never_closes(mu: float) -> None:
    # In 3-D every force through either contact point passes through the line joining them,
    # so no combination has a torque about that line: the wrenches span 5 of 6 dimensions,
    # however large mu. (The planar case above has no such axis, and closes.)
    quality = evaluate_grasp([_on_cylinder(0.0), _on_cylinder(np.pi)], mu=mu)
    assert not quality.force_closure
    assert quality.epsilon == 0.0
    assert '5 of the 6' in quality.message
    line = np.array([1.0, 0.0, 0.0])  # the contacts are at +-r x
    assert quality.weakest_direction is not None
    assert abs(quality.weakest_direction[3:] @ line) == pytest.approx(1.0, abs=1e-9)


def test_two_contacts_on_one_side_do_not_close() -> None:
    side = [np.radians(170.0), np.radians(190.0)]
    planar = evaluate_planar_grasp([_planar_on_circle(a) for a in side], mu=0.5)
    spatial = evaluate_grasp([_on_cylinder(a) for a in side], mu=0.5)
    assert not planar.force_closure and not spatial.force_closure
    # Both normals push +x by cos(10 deg) and the cone leans at most atan(0.5) = 27 deg, so
    # the grasp cannot push toward -x at all: the hull lies behind a plane through the origin.
    wrenches = planar_contact_wrenches([_planar_on_circle(a) for a in side], mu=0.5)
    assert np.max(wrenches @ planar.weakest_direction) <= 1e-9


def test_three_contacts_120_degrees_apart_close_in_the_plane_and_in_space() -> None:
    angles = [0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0]
    planar = evaluate_planar_grasp([_planar_on_circle(a) for a in angles], mu=0.5)
    assert planar.force_closure, planar.message
    # In 3-D: equal normal forces cancel (they meet on the axis); the friction along the axis
    # at three non-collinear points gives f_z and both torques about in-plane axes (the map
    # f_z,i -> (f_z, tau_x, tau_y) = f_z,i (1, y_i, -x_i) is invertible), and the friction
    # around the axis gives f_x, f_y and tau_z as in the plane: so three non-collinear
    # frictional contacts are 3-D force closure.
    contacts = [_on_cylinder(a) for a in angles]
    spatial = evaluate_grasp(contacts, mu=0.5)
    assert spatial.force_closure, spatial.message
    assert _lp_force_closure(contact_wrenches(contacts, mu=0.5))
    # Without friction three normals through the axis cannot resist torque about it.
    assert not evaluate_grasp(contacts, mu=0.0).force_closure


def test_three_collinear_contacts_never_close_in_space() -> None:
    # Contacts on one line: no force through them has torque about that line.
    normals = [[-1.0, 0.2, 0.1], [-1.0, -0.3, 0.0], [-0.8, 0.0, -0.4]]
    contacts = [Contact(np.array([0.03, 0.0, z]), np.array(n))
                for z, n in zip((-0.02, 0.0, 0.02), normals, strict=True)]
    quality = evaluate_grasp(contacts, mu=1.0)
    assert not quality.force_closure
    assert '5 of the 6' in quality.message


def test_power_grasp_on_the_bottle_closes_and_needs_the_thumb() -> None:
    contacts = _power_grasp()
    quality = evaluate_grasp(contacts, mu=0.5, center=ORIGIN)
    assert quality.force_closure, quality.message
    assert quality.epsilon > 0.05
    assert quality.num_contacts == len(POWER_GRASP)
    assert _lp_force_closure(contact_wrenches(contacts, mu=0.5, center=ORIGIN))
    # The fingers alone all push toward +x (normals at 150 and 215 deg, cone 27 deg).
    fingers = evaluate_grasp(contacts[2:], mu=0.5, center=ORIGIN)
    assert not fingers.force_closure
    assert not _lp_force_closure(contact_wrenches(contacts[2:], mu=0.5, center=ORIGIN))


def test_frictionless_planar_closure_needs_four_contacts() -> None:
    # A square [-1, 1]^2 with one contact per side, offset so that the torques of the
    # left/right pair and of the bottom/top pair have opposite signs.
    a, b = 0.4, 0.6
    sides = [([-1.0, a], [1.0, 0.0]), ([1.0, -a], [-1.0, 0.0]),
             ([b, -1.0], [0.0, 1.0]), ([-b, 1.0], [0.0, -1.0])]
    contacts = [PlanarContact(np.array(p), np.array(n)) for p, n in sides]
    assert evaluate_planar_grasp(contacts, mu=0.0).force_closure
    for dropped in range(4):
        rest = contacts[:dropped] + contacts[dropped + 1:]
        assert not evaluate_planar_grasp(rest, mu=0.0).force_closure


def test_six_frictionless_contacts_never_close_in_space() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        positions = rng.normal(size=(6, 3))
        contacts = [Contact(p, -p) for p in positions]
        quality = evaluate_grasp(contacts, mu=0.0)
        assert not quality.force_closure  # 6 wrenches cannot enclose a 6-D ball: 7 are needed
        assert 'at least 7' in quality.message


# --- invariants -------------------------------------------------------------------------

def test_epsilon_grows_with_mu() -> None:
    mus = [0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5]
    epsilons = [evaluate_grasp(_power_grasp(), mu=mu, center=ORIGIN).epsilon for mu in mus]
    # Edges have unit normal component, so each cone contains the cones of smaller mu and the
    # hull can only grow: non-decreasing exactly, and clearly increasing overall.
    assert all(later >= earlier - 1e-12 for earlier, later in zip(epsilons, epsilons[1:]))
    assert epsilons[-1] > 3.0 * epsilons[0] > 0.0


def test_finer_cones_only_add_edges_so_epsilon_grows_with_num_edges() -> None:
    # With the same first edge, the 4 edges are among the 8 and the 8 among the 16: the hulls
    # nest, so a coarse cone is a cheaper, conservative check of a fine one.
    epsilons = [evaluate_grasp(_power_grasp(), num_edges=e, center=ORIGIN).epsilon
                for e in (4, 8, 16)]
    assert 0.0 < epsilons[0] <= epsilons[1] + 1e-12 <= epsilons[2] + 2e-12
    assert epsilons[2] > epsilons[0]


@pytest.mark.parametrize('num_edges', [4, 8, 16])
def test_the_lazy_hull_finds_the_same_epsilon_as_the_whole_hull(num_edges: int) -> None:
    three = [_on_cylinder(a) for a in (0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0)]
    for contacts in (_power_grasp(), three):  # the symmetric one ties many facets
        wrenches = contact_wrenches(contacts, num_edges=num_edges)
        whole = -np.max(ConvexHull(wrenches).equations[:, -1])
        assert evaluate_grasp(contacts, num_edges=num_edges).epsilon == pytest.approx(
            whole, rel=1e-8)


def test_epsilon_does_not_depend_on_the_order_of_contacts() -> None:
    contacts = _power_grasp()
    reference = evaluate_grasp(contacts, center=ORIGIN).epsilon
    rng = np.random.default_rng(7)
    for _ in range(5):
        shuffled = [contacts[i] for i in rng.permutation(len(contacts))]
        assert evaluate_grasp(shuffled, center=ORIGIN).epsilon == pytest.approx(reference,
                                                                               rel=1e-9)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_epsilon_is_invariant_to_a_rigid_transform_of_the_grasp(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rotation = Rotation.random(random_state=np.random.default_rng(seed + 100))
    translation = rng.uniform(-1.0, 1.0, size=3)
    original = _power_grasp()
    moved = _power_grasp(center=translation, rotation=rotation)
    # The contacts carry tangents (the cylinder's axis), so their cones move with them.
    for before, after in zip(original, moved, strict=True):
        # (np.array: scipy's Rotation refuses the contacts' read-only arrays)
        expected = rotation.apply(np.array(before.position)) + translation
        np.testing.assert_allclose(after.position, expected, atol=1e-12)
        np.testing.assert_allclose(after.normal, rotation.apply(np.array(before.normal)),
                                   atol=1e-12)
    reference = evaluate_grasp(original, center=ORIGIN)
    transformed = evaluate_grasp(moved, center=translation)
    assert transformed.epsilon == pytest.approx(reference.epsilon, rel=1e-9)
    # Also with the default reference point (the centroid, which moves with the grasp).
    assert evaluate_grasp(moved).epsilon == pytest.approx(evaluate_grasp(original).epsilon,
                                                          rel=1e-9)


def test_default_torque_scale_makes_epsilon_scale_free() -> None:
    small = _power_grasp(radius=0.01)
    large = _power_grasp(radius=0.1)
    scaled = [Contact(10.0 * c.position, c.normal, c.tangent) for c in small]
    assert evaluate_grasp(scaled, center=ORIGIN).epsilon == pytest.approx(
        evaluate_grasp(small, center=ORIGIN).epsilon, rel=1e-9)
    # With a fixed L in metres the same grasp, ten times larger, resists torque differently.
    fixed = [evaluate_grasp(g, center=ORIGIN, torque_scale=0.05).epsilon
             for g in (small, scaled)]
    assert abs(fixed[0] - fixed[1]) > 1e-3
    assert evaluate_grasp(large, center=ORIGIN).force_closure


def test_force_closure_does_not_depend_on_the_reference_point() -> None:
    closing, open_ = _power_grasp(), _power_grasp()[2:]
    epsilons = set()
    for center in ([0.0, 0.0, 0.0], [0.05, -0.02, 0.1], [-0.3, 0.2, -0.1]):
        quality = evaluate_grasp(closing, center=np.array(center))
        assert quality.force_closure
        epsilons.add(round(quality.epsilon, 9))
        assert not evaluate_grasp(open_, center=np.array(center)).force_closure
    assert len(epsilons) == 3  # but epsilon does


def test_random_grasps_agree_with_linear_programming_and_the_full_hull() -> None:
    rng = np.random.default_rng(11)
    closures = 0
    for _ in range(40):
        count = int(rng.integers(3, 8))
        positions = rng.normal(size=(count, 3)) * 0.05
        normals = -positions + rng.normal(size=(count, 3)) * 0.03
        contacts = [Contact(p, n) for p, n in zip(positions, normals, strict=True)]
        mu = float(rng.uniform(0.2, 1.0))
        quality = evaluate_grasp(contacts, mu=mu)
        wrenches = contact_wrenches(contacts, mu=mu)
        assert quality.force_closure == _lp_force_closure(wrenches), quality.message
        support = wrenches @ quality.weakest_direction
        if not quality.force_closure:
            assert np.max(support) <= 1e-9  # the grasp cannot push along this direction
            continue
        closures += 1
        full = ConvexHull(wrenches)
        assert quality.epsilon == pytest.approx(-np.max(full.equations[:, -1]), rel=1e-8)
        # The ball of radius epsilon fits: every direction has at least that much support,
        # and the weakest direction has exactly that much.
        directions = rng.normal(size=(500, 6))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        assert np.min(np.max(wrenches @ directions.T, axis=0)) >= quality.epsilon - 1e-9
        assert np.max(support) == pytest.approx(quality.epsilon, rel=1e-8)
    assert 5 <= closures <= 35  # the sample holds both kinds of grasp


# --- degenerate input and failure paths -------------------------------------------------

def test_too_few_or_coincident_contacts_give_a_verdict_not_an_exception() -> None:
    empty = evaluate_grasp([])
    assert (empty.force_closure, empty.epsilon, empty.num_contacts) == (False, 0.0, 0)
    assert 'no contacts' in empty.message
    assert not evaluate_grasp([_on_cylinder(0.0)]).force_closure
    same_point = [Contact(np.zeros(3), n) for n in np.eye(3)]
    assert not evaluate_grasp(same_point, mu=1.0).force_closure  # no torque at all
    assert not evaluate_planar_grasp([_planar_on_circle(0.0)]).force_closure


def test_a_qhull_failure_falls_back_to_the_full_hull(monkeypatch: pytest.MonkeyPatch) -> None:
    contacts = _power_grasp()
    expected = evaluate_grasp(contacts, center=ORIGIN)

    def failing(*_args: object) -> None:
        raise QhullError('simulated precision error')

    monkeypatch.setattr(force_closure, '_nearest_facet', failing)
    fallback = evaluate_grasp(contacts, center=ORIGIN)
    assert fallback.force_closure
    assert fallback.epsilon == pytest.approx(expected.epsilon, rel=1e-8)

    def no_hull(*_args: object, **_kwargs: object) -> None:
        raise QhullError('QH6154 qhull precision error: initial simplex is flat')

    monkeypatch.setattr(force_closure, 'ConvexHull', no_hull)
    broken = evaluate_grasp(contacts, center=ORIGIN)
    assert not broken.force_closure and broken.epsilon == 0.0
    assert 'initial simplex is flat' in broken.message


def test_the_tolerance_is_the_margin_closure_requires() -> None:
    epsilon = evaluate_grasp(_power_grasp(), center=ORIGIN).epsilon
    assert evaluate_grasp(_power_grasp(), center=ORIGIN, tolerance=0.9 * epsilon).force_closure
    strict = evaluate_grasp(_power_grasp(), center=ORIGIN, tolerance=1.1 * epsilon)
    assert not strict.force_closure and strict.epsilon == 0.0
    assert 'boundary' in strict.message


@pytest.mark.parametrize('mu', [-0.1, float('nan'), float('inf'), 'high', None])
def test_bad_mu_is_rejected(mu: object) -> None:
    with pytest.raises(InvalidInputError, match='mu'):
        evaluate_grasp(_power_grasp(), mu=mu)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match='mu'):
        evaluate_planar_grasp([_planar_on_circle(0.0)], mu=mu)  # type: ignore[arg-type]


@pytest.mark.parametrize('kwargs, match', [
    ({'num_edges': 2}, 'num_edges'), ({'num_edges': 8.0}, 'num_edges'),
    ({'num_edges': True}, 'num_edges'), ({'torque_scale': 0.0}, 'torque_scale'),
    ({'torque_scale': -1.0}, 'torque_scale'), ({'torque_scale': float('nan')}, 'torque_scale'),
    ({'tolerance': -1e-9}, 'tolerance'), ({'center': [0.0, 0.0]}, 'center'),
    ({'center': [0.0, float('nan'), 0.0]}, 'center'),
])
def test_bad_parameters_are_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        evaluate_grasp(_power_grasp(), **kwargs)


@pytest.mark.parametrize('position, normal, tangent, match', [
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], None, 'normal'),
    ([0.0, 0.0, 0.0], [1e-15, 0.0, 0.0], None, 'normal'),
    ([0.0, float('nan'), 0.0], [1.0, 0.0, 0.0], None, 'position'),
    ([0.0, 0.0], [1.0, 0.0, 0.0], None, 'position'),
    ([0.0, 0.0, 0.0], [1.0, 0.0, float('inf')], None, 'normal'),
    ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], 'tangent'),
])
def test_bad_contacts_are_rejected(position: list, normal: list, tangent: list | None,
                                   match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        Contact(np.array(position), np.array(normal),
                None if tangent is None else np.array(tangent))


def test_only_contacts_are_accepted() -> None:
    with pytest.raises(InvalidInputError, match=r'contacts\[1\] must be a Contact'):
        evaluate_grasp([_on_cylinder(0.0), ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])])  # type: ignore
    with pytest.raises(InvalidInputError, match='PlanarContact'):
        evaluate_planar_grasp([_on_cylinder(0.0)])  # type: ignore[list-item]


def test_contacts_are_immutable_and_normalised() -> None:
    contact = Contact(np.zeros(3), np.array([0.0, 3.0, 4.0]), np.array([1.0, 1.0, 0.0]))
    np.testing.assert_allclose(contact.normal, [0.0, 0.6, 0.8])
    assert contact.tangent is not None
    assert abs(contact.tangent @ contact.normal) < 1e-12
    assert np.linalg.norm(contact.tangent) == pytest.approx(1.0)
    with pytest.raises(ValueError, match='read-only'):
        contact.position[0] = 1.0
    with pytest.raises(AttributeError):
        contact.normal = np.array([1.0, 0.0, 0.0])  # type: ignore[misc]


# --- cones and wrenches -----------------------------------------------------------------

@pytest.mark.parametrize('mu', [0.0, 0.3, 1.2])
def test_friction_cone_edges_lie_on_the_cone(mu: float) -> None:
    normal = np.array([0.3, -0.5, 0.8])
    unit = normal / np.linalg.norm(normal)
    edges = friction_cone_edges(normal, mu, 8)
    assert edges.shape == ((1, 3) if mu == 0.0 else (8, 3))
    np.testing.assert_allclose(edges @ unit, 1.0, atol=1e-12)
    tangential = edges - np.outer(edges @ unit, unit)
    np.testing.assert_allclose(np.linalg.norm(tangential, axis=1), mu, atol=1e-12)
    if mu > 0.0:
        np.testing.assert_allclose(tangential.mean(axis=0), 0.0, atol=1e-12)  # symmetric


def test_the_first_cone_edge_leans_along_the_given_tangent() -> None:
    edges = friction_cone_edges([0.0, 0.0, 2.0], 0.5, 4, tangent=[1.0, 0.0, 0.3])
    np.testing.assert_allclose(edges[0], [0.5, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(edges[1], [0.0, 0.5, 1.0], atol=1e-12)  # right-handed about n


def test_planar_cone_and_wrenches() -> None:
    np.testing.assert_allclose(planar_friction_cone_edges([0.0, -2.0], 0.5),
                               [[-0.5, -1.0], [0.5, -1.0]], atol=1e-12)
    contact = PlanarContact(np.array([0.0, 0.2]), np.array([0.0, -1.0]))
    wrenches = planar_contact_wrenches([contact], mu=0.5, center=np.zeros(2),
                                       torque_scale=0.1)
    # tau_z = x f_y - y f_x = -0.2 f_x, divided by L = 0.1
    np.testing.assert_allclose(wrenches[:, 2], -2.0 * wrenches[:, 0], atol=1e-12)


def test_contact_wrenches_are_force_and_scaled_torque() -> None:
    contacts = _power_grasp()
    center = np.array([0.01, -0.02, 0.03])
    wrenches = contact_wrenches(contacts, mu=0.4, num_edges=6, center=center,
                                torque_scale=0.05)
    assert wrenches.shape == (6 * len(contacts), 6)
    for index, contact in enumerate(contacts):
        block = wrenches[6 * index:6 * index + 6]
        expected = np.cross(contact.position - center, block[:, :3]) / 0.05
        np.testing.assert_allclose(block[:, 3:], expected, atol=1e-12)
    assert contact_wrenches(contacts, mu=0.0).shape == (len(contacts), 6)
    assert contact_wrenches([]).shape == (0, 6)


# --- surface contacts -------------------------------------------------------------------

@pytest.mark.parametrize('offset_m', [0.01, -0.005])
def test_cylinder_contact_projects_onto_the_surface(offset_m: float) -> None:
    rotation = Rotation.from_euler('xyz', [0.3, -0.7, 1.1])
    axis = rotation.apply(AXIS_Z)
    center = np.array([0.4, -0.2, 0.8])
    radial = rotation.apply([np.cos(0.5), np.sin(0.5), 0.0])
    point = center + 0.07 * axis + (BOTTLE_RADIUS_M + offset_m) * radial
    contact = cylinder_contact(point, cylinder_center=center, cylinder_axis=-2.0 * axis,
                               radius=BOTTLE_RADIUS_M)
    np.testing.assert_allclose(contact.position,
                               center + 0.07 * axis + BOTTLE_RADIUS_M * radial, atol=1e-12)
    np.testing.assert_allclose(contact.normal, -radial, atol=1e-12)  # toward the axis
    assert abs(contact.tangent @ axis) == pytest.approx(1.0)


def test_cylinder_contact_rejects_a_point_on_the_axis_and_a_bad_radius() -> None:
    with pytest.raises(InvalidInputError, match='axis'):
        cylinder_contact([0.0, 0.0, 0.3], cylinder_center=ORIGIN, cylinder_axis=AXIS_Z,
                         radius=0.02)
    with pytest.raises(InvalidInputError, match='radius'):
        cylinder_contact([0.1, 0.0, 0.0], cylinder_center=ORIGIN, cylinder_axis=AXIS_Z,
                         radius=0.0)
    with pytest.raises(InvalidInputError, match='cylinder_axis'):
        cylinder_contact([0.1, 0.0, 0.0], cylinder_center=ORIGIN, cylinder_axis=ORIGIN,
                         radius=0.02)


VITAMIN_BOX_M = np.array([0.060, 0.035, 0.110])  # shared/OBJECTS.md


@pytest.mark.parametrize('local_point, position, normal', [
    ([0.04, 0.0, 0.01], [0.03, 0.0, 0.01], [-1.0, 0.0, 0.0]),         # outside +x face
    ([0.0, 0.0, 0.05], [0.0, 0.0, 0.055], [0.0, 0.0, -1.0]),          # inside, near the top
    ([0.0, -0.015, 0.0], [0.0, -0.0175, 0.0], [0.0, 1.0, 0.0]),       # inside, near -y
    ([0.035, 0.03, 0.0], [0.03, 0.0175, 0.0], [0.0, -1.0, 0.0]),      # outside an edge: y wins
])
def test_box_contact_takes_the_nearest_face(local_point: list, position: list,
                                            normal: list) -> None:
    rotation = Rotation.from_euler('z', 40.0, degrees=True).as_matrix()
    center = np.array([0.45, -0.25, 0.77])
    contact = box_contact(center + rotation @ np.array(local_point), box_center=center,
                          R_world_box=rotation, box_size=VITAMIN_BOX_M)
    np.testing.assert_allclose(contact.position, center + rotation @ np.array(position),
                               atol=1e-12)
    np.testing.assert_allclose(contact.normal, rotation @ np.array(normal), atol=1e-12)
    assert abs(contact.tangent @ contact.normal) < 1e-12


def test_a_box_pinched_on_two_faces_closes_only_with_friction_and_extent() -> None:
    size = VITAMIN_BOX_M
    pinch = [box_contact([x, 0.0, z], box_center=ORIGIN, R_world_box=np.eye(3), box_size=size)
             for x, z in ((0.05, 0.02), (0.05, -0.02), (-0.05, 0.02), (-0.05, -0.02))]
    assert evaluate_grasp(pinch, mu=0.5).force_closure
    assert not evaluate_grasp(pinch, mu=0.0).force_closure
    assert not evaluate_grasp(pinch[::2], mu=0.5).force_closure  # one point per face


@pytest.mark.parametrize('kwargs, match', [
    ({'R_world_box': 2.0 * np.eye(3)}, 'R_world_box'),
    ({'R_world_box': np.diag([1.0, 1.0, -1.0])}, 'R_world_box'),
    ({'box_size': [0.06, 0.0, 0.11]}, 'box_size'),
    ({'box_size': [0.06, 0.11]}, 'box_size'),
])
def test_box_contact_rejects_bad_boxes(kwargs: dict, match: str) -> None:
    arguments = {'box_center': ORIGIN, 'R_world_box': np.eye(3), 'box_size': VITAMIN_BOX_M}
    arguments.update(kwargs)
    with pytest.raises(InvalidInputError, match=match):
        box_contact([0.1, 0.0, 0.0], **arguments)
