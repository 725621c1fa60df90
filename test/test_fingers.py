"""The finger solver: hand kinematics, the thumb-index pinch, closing on handles, force closure.

Scenes follow ar601m_grasp.scene: the table top at TABLE_TOP_Z_M in base_link.
"""

from dataclasses import replace

import numpy as np
import pytest

from ar601m_grasp.errors import InvalidInputError, UrdfError
from ar601m_grasp.grasp.config import FingerSolverConfig, HandTargetConfig
from ar601m_grasp.grasp.fingers import (
    HandleTooLargeError,
    HandleTooSmallError,
    closest_pinch,
    preshape,
    solve_fingers,
    solve_pinch,
    thumb_index_distance,
)
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.surfaces import ConeSurface, standing_on, surface_from_handle
from ar601m_grasp.grasp.target import default_palm_pose
from ar601m_grasp.paths import urdf_path
from ar601m_grasp.perception.handles import Handle
from ar601m_grasp.perception.shells import ShellArray
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.scene import TABLE_TOP_Z_M

TABLE_Z = TABLE_TOP_Z_M
FINGERS = FingerSolverConfig()
TARGET = HandTargetConfig()
MAX_ERROR = 0.002  # the issue: |S - d| under 2 mm
THREE_FINGER_TIPS = ('thumb_tip', 'index_tip', 'middle_tip')


def cylinder(center, axis, diameter, extent, shells=None) -> Handle:
    return Handle(kind='cylinder', center=np.asarray(center, float),
                  axis=np.asarray(axis, float), radius=diameter / 2.0, extent=extent,
                  score=1.0, shells=shells, cluster_id=0, num_points=100)


def cone_shells(center, axis, r_bottom, r_top, height, count=7) -> ShellArray:
    """Shells along a truncated cone, bottom to top, as the detector would fit them."""
    center, axis = np.asarray(center, float), np.asarray(axis, float)
    s = np.linspace(-0.45 * height, 0.45 * height, count)
    radius = r_bottom + (r_top - r_bottom) * (s + height / 2.0) / height
    return ShellArray(center=center + s[:, None] * axis, axis=np.tile(axis, (count, 1)),
                      radius=radius, half_length=np.full(count, 0.005), rms=np.zeros(count),
                      num_points=np.full(count, 50), cluster=np.zeros(count, dtype=int))


# The three shipped cases of the issue, on the table in front of the right arm.
BOTTLE = cylinder((0.30, -0.25, TABLE_Z + 0.075), (0, 0, 1), 0.065, 0.14)
CUP_CENTER = (0.30, -0.25, TABLE_Z + 0.0475)
CUP = cylinder(CUP_CENTER, (0, 0, 1), 0.0625, 0.09,
               cone_shells(CUP_CENTER, (0, 0, 1), 0.025, 0.0375, 0.095))
LADLE = cylinder((0.30, -0.25, TABLE_Z + 0.04), (0, 1, 0), 0.018, 0.20)


@pytest.fixture(scope='module')
def hand(robot_model):
    return HandKinematics.from_model(robot_model)


@pytest.fixture(scope='module')
def small_hand():
    model = RobotModel(urdf_path('test_hands/three_finger_hand.urdf'), palm_frame='palm',
                       tip_frames=THREE_FINGER_TIPS)
    return HandKinematics.from_model(model)


# --- hand kinematics ------------------------------------------------------------------------

@pytest.mark.parametrize('which', ['hand', 'small_hand'])
def test_finger_kinematics_match_pinocchio(which, request):
    hand = request.getfixturevalue(which)
    model = hand.model
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = model.random_arm_configuration(rng)
        active = rng.uniform(model.finger_lower, model.finger_upper)
        frames = [model.palm_frame, *(f.tip_frame for f in model.fingers)]
        poses = model.frame_poses(q, frames, active)
        T_palm_base = np.linalg.inv(poses[model.palm_frame])
        for finger, chain, angle in zip(model.fingers, hand.fingers, active):
            expected = (T_palm_base @ poses[finger.tip_frame])[:3, 3]
            np.testing.assert_allclose(chain.tip_points(angle)[0], expected, atol=1e-12)


def test_capsule_radii_come_from_the_urdf(hand, small_hand):
    for chain in hand.fingers:
        np.testing.assert_allclose(chain.capsule_radius, 0.0085)  # generate_ar601m.py
    for chain in small_hand.fingers:
        np.testing.assert_allclose(chain.capsule_radius, 0.008)  # three_finger_hand.urdf
    assert [len(c.capsule_radius) for c in hand.fingers] == [2, 3, 3, 3, 2]


def test_grasp_axes_are_derived_not_assumed(hand, small_hand):
    # The two hands' palm frames differ (see the test hand's URDF). The AR-601M's follows the
    # documented convention: z the palm normal, x along the fingers, y towards the pinky.
    np.testing.assert_allclose(hand.approach_palm, [0.0, 0.0, 1.0], atol=1e-3)
    np.testing.assert_allclose(hand.wrap_axis_palm, [0.0, 1.0, 0.0], atol=1e-3)
    # The test hand's palm frame has x as the palm normal and z across the fingers; they
    # spread from the index (z = +0.02) to the middle (z = -0.01), so the wrap axis is -z.
    np.testing.assert_allclose(small_hand.approach_palm, [1.0, 0.0, 0.0], atol=1e-3)
    np.testing.assert_allclose(small_hand.wrap_axis_palm, [0.0, 0.0, -1.0], atol=1e-6)
    for h in (hand, small_hand):
        assert abs(float(h.approach_palm @ h.wrap_axis_palm)) < 1e-9
        assert float(h.B_palm @ h.approach_palm) > 0.0  # B lies in front of the palm


def test_urdf_without_the_named_tips_is_a_clear_error(small_hand):
    path = small_hand.model.path
    with pytest.raises(UrdfError, match="'ring_tip'.*not found"):
        RobotModel(path, palm_frame='palm', tip_frames=('thumb_tip', 'index_tip', 'ring_tip'))
    only_thumb = RobotModel(path, palm_frame='palm', tip_frames=('thumb_tip',))
    with pytest.raises(UrdfError, match='thumb and an index'):
        HandKinematics.from_model(only_thumb)


# --- the pinch ------------------------------------------------------------------------------

@pytest.mark.parametrize('which', ['hand', 'small_hand'])
def test_pinch_matches_every_diameter_the_hand_can_take(which, request):
    hand = request.getfixturevalue(which)
    _, s_min = closest_pinch(hand, steps=FINGERS.scan_steps, tolerance=1e-6)
    low = max(0.01, s_min)
    for d in np.linspace(low, hand.open_width, 25):
        pinch = solve_pinch(hand, d, config=FINGERS)
        assert pinch.error < MAX_ERROR
        # S is re-measured by FK of the solved angles, not taken from the solver.
        thumb, index = hand.fingers[0], hand.fingers[1]
        s = np.linalg.norm(thumb.tip_points(pinch.thumb_angle)[0]
                           - index.tip_points(pinch.index_angle)[0])
        assert abs(s - d) < MAX_ERROR
        assert thumb.lower <= pinch.thumb_angle <= thumb.upper
        assert index.lower <= pinch.index_angle <= index.upper


def test_pinch_range_and_too_large_answer(hand):
    assert hand.open_width == pytest.approx(0.118, abs=0.001)  # ROBOT.md
    tau_min, s_min = closest_pinch(hand, steps=FINGERS.scan_steps, tolerance=1e-6)
    assert s_min < 0.01 < hand.open_width
    # S decreases monotonically up to its minimum: the pinch path is well posed there.
    assert np.all(np.diff(thumb_index_distance(hand, np.linspace(0, tau_min, 50))) < 0)
    with pytest.raises(HandleTooLargeError, match=r'too large.*0\.1179'):
        solve_pinch(hand, 0.13, config=FINGERS)
    with pytest.raises(HandleTooLargeError):
        solve_fingers(hand, cylinder((0.3, -0.25, 0.0), (0, 0, 1), 0.125, 0.1), np.eye(4),
                      config=FINGERS)


def test_too_small_for_the_small_hand(small_hand):
    _, s_min = closest_pinch(small_hand, steps=FINGERS.scan_steps, tolerance=1e-6)
    assert s_min > 0.015
    with pytest.raises(HandleTooSmallError, match='too small'):
        solve_pinch(small_hand, 0.01, config=FINGERS)


@pytest.mark.parametrize('diameter', [-0.01, 0.0, float('nan'), float('inf')])
def test_bad_diameter_is_a_clear_error(hand, diameter):
    with pytest.raises(InvalidInputError, match='diameter'):
        solve_pinch(hand, diameter, config=FINGERS)


# --- surfaces -------------------------------------------------------------------------------

def test_cone_distance_matches_brute_force():
    rng = np.random.default_rng(7)
    axis = np.array([0.2, -0.3, 0.9])
    axis /= np.linalg.norm(axis)
    surface = ConeSurface(center=np.array([0.1, 0.2, 0.3]), axis=axis, radius=0.03,
                          slope=0.12, extent=0.1)
    # A dense sampling of the lateral surface.
    e1 = np.cross(axis, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    s, phi = np.meshgrid(np.linspace(-0.05, 0.05, 400), np.linspace(0, 2 * np.pi, 400))
    r = surface.radius_at(s)
    cloud = (surface.center + s[..., None] * axis
             + r[..., None] * (np.cos(phi)[..., None] * e1 + np.sin(phi)[..., None] * e2))
    cloud = cloud.reshape(-1, 3)
    points = surface.center + rng.uniform(-0.04, 0.04, size=(40, 3))
    query = surface.query(points)
    for p, d, q, n in zip(points, query.distance, query.points, query.normals):
        along = float((p - surface.center) @ axis)
        if abs(along) > 0.05:
            assert d == np.inf
            continue
        nearest = np.min(np.linalg.norm(cloud - p, axis=1))
        assert abs(abs(d) - nearest) < 5e-4
        assert abs(np.linalg.norm(q - p) - abs(d)) < 1e-12
        # The inward normal points towards the axis and is perpendicular to the surface line.
        radial = (q - surface.center) - axis * float((q - surface.center) @ axis)
        assert float(n @ radial) < 0.0
        meridian = axis + surface.slope * radial / np.linalg.norm(radial)
        assert abs(float(n @ meridian)) < 1e-9


def test_cup_shells_make_a_cone_and_a_cylinder_stays_one():
    cup = surface_from_handle(CUP, taper_threshold=FINGERS.taper_threshold)
    assert cup.slope == pytest.approx((0.0375 - 0.025) / 0.095, rel=1e-6)
    noisy = cone_shells(BOTTLE.center, (0, 0, 1), 0.0325, 0.0330, 0.14)
    bottle = surface_from_handle(replace(BOTTLE, shells=noisy),
                                 taper_threshold=FINGERS.taper_threshold)
    assert bottle.slope == 0.0
    assert bottle.pinch_diameter == pytest.approx(0.065)


@pytest.mark.parametrize('change, match', [
    ({'radius': -0.01}, 'radius'), ({'radius': float('nan')}, 'radius'),
    ({'axis': np.zeros(3)}, 'axis'), ({'axis': np.array([np.nan, 0, 1])}, 'axis'),
    ({'extent': 0.0}, 'extent'), ({'center': np.array([0.3, np.inf, 0])}, 'center'),
    ({'kind': 'sphere'}, 'kind'), ({'kind': 'box'}, 'box_size'),
])
def test_bad_handles_are_clear_errors(hand, change, match):
    bad = replace(BOTTLE, **change)
    with pytest.raises(InvalidInputError, match=match):
        solve_fingers(hand, bad, np.eye(4), config=FINGERS)


# --- closing the hand -----------------------------------------------------------------------

def _solve(hand, handle, **config_changes):
    config = replace(FINGERS, **config_changes)
    T = default_palm_pose(hand, handle, config=TARGET, finger_config=config)
    return T, solve_fingers(hand, handle, T, config=config)


@pytest.mark.parametrize('name, handle, touching', [
    ('bottle', BOTTLE, 5), ('cup', CUP, 4), ('ladle', LADLE, 5)])
def test_full_hand_grasp_is_force_closure(hand, name, handle, touching):
    _, solution = _solve(hand, handle)
    assert solution.force_closure, solution.message
    assert solution.epsilon > 0.0
    assert solution.distance_error < MAX_ERROR
    assert len(solution.contacts) == touching, solution.message
    if name == 'cup':
        # The pinky flexes above the cup's rim (the hand goes pinky-up, the table is below):
        # reported, not hidden.
        assert solution.untouched == ('pinky',)
        assert 'pinky closed without touching' in solution.message


def test_contacts_lie_on_the_surface_with_inward_normals(hand):
    for handle in (BOTTLE, CUP, LADLE):
        surface = surface_from_handle(handle, taper_threshold=FINGERS.taper_threshold)
        _, solution = _solve(hand, handle)
        for contact in solution.contacts:
            assert abs(surface.query(contact.point).distance[0]) < 1e-9
            radial = contact.point - surface.center
            radial -= surface.axis * float(radial @ surface.axis)
            assert float(contact.normal @ radial) < 0.0, contact
            assert abs(contact.gap) <= FINGERS.contact_tolerance


def test_mimic_joints_follow_their_masters_exactly(hand):
    model = hand.model
    _, solution = _solve(hand, BOTTLE)
    assert solution.joint_names == model.finger_joint_names
    assert len(solution.positions) == 13
    position = dict(zip(solution.joint_names, solution.positions))
    active = dict(zip(model.finger_active_names, solution.active))
    assert len(model.mimic) == 8
    for follower, rule in model.mimic.items():
        assert position[follower] == rule.multiplier * active[rule.master] + rule.offset
    for name, angle in active.items():
        assert position[name] == angle
    assert np.all(solution.positions >= model.finger_joint_lower - 1e-12)
    assert np.all(solution.positions <= model.finger_joint_upper + 1e-12)


def test_squeeze_presses_past_touching(hand):
    _, pressed = _solve(hand, BOTTLE)
    _, touching = _solve(hand, BOTTLE, squeeze_margin=0.0)
    np.testing.assert_allclose(touching.active, touching.contact_active)
    np.testing.assert_allclose(pressed.contact_active, touching.contact_active, atol=1e-9)
    assert np.all(pressed.active > pressed.contact_active)


def test_fingers_beyond_a_short_handle_are_reported(hand):
    short = replace(LADLE, extent=0.03)
    _, solution = _solve(hand, short)
    assert {'ring', 'pinky'} <= set(solution.untouched)
    assert all(c.finger not in solution.untouched for c in solution.contacts)
    assert 'without touching' in solution.message
    # Untouched fingers close fully (config.close_untouched).
    for name in solution.untouched:
        i = hand.model.finger_names.index(name)
        assert solution.active[i] == hand.model.finger_upper[i]


def test_solution_does_not_depend_on_the_approach_around_the_axis(hand):
    # A cylinder is symmetric about its axis: rotating the palm pose about it rotates the
    # contacts and leaves the angles and the verdict alone.
    T, solution = _solve(hand, BOTTLE)
    angle = 0.7
    c, s = np.cos(angle), np.sin(angle)
    spin = np.eye(4)
    spin[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    centre = np.eye(4)
    centre[:3, 3] = BOTTLE.center
    T_spun = centre @ spin @ np.linalg.inv(centre) @ T
    spun = solve_fingers(hand, BOTTLE, T_spun, config=FINGERS)
    np.testing.assert_allclose(spun.active, solution.active, atol=1e-9)
    assert spun.epsilon == pytest.approx(solution.epsilon, rel=1e-3)


def test_hand_links_inside_the_handle_are_reported(hand):
    # B lies ~0.04 m in front of the finger bases: a 0.1 m handle centred on it contains them.
    _, thick = _solve(hand, cylinder((0.30, -0.30, 0.0), (0, 0, 1), 0.10, 0.14))
    assert 'middle is inside the handle already when open' in thick.message
    _, bottle = _solve(hand, BOTTLE)
    assert not bottle.warnings, bottle.message
    # A handle through the palm itself (the palm frame on the palm's surface, here = base).
    through = cylinder((0.0, 0.0, -0.015), (0, 1, 0), 0.06, 0.2)
    solution = solve_fingers(hand, through, np.eye(4), config=FINGERS)
    assert any(w.startswith('the palm is') for w in solution.warnings), solution.message


def test_bad_pose_and_friction_are_clear_errors(hand):
    T, _ = _solve(hand, BOTTLE)
    skewed = T.copy()
    skewed[:3, :3] *= 1.1
    with pytest.raises(InvalidInputError, match='rigid transform'):
        solve_fingers(hand, BOTTLE, skewed, config=FINGERS)
    with pytest.raises(InvalidInputError, match='friction'):
        solve_fingers(hand, BOTTLE, T, config=FINGERS, friction=-0.1)
    # No friction: point contacts on a cylinder cannot resist a twist about its axis.
    assert not solve_fingers(hand, BOTTLE, T, config=FINGERS, friction=0.0).force_closure


def test_preshape_opens_to_the_diameter_plus_clearance(hand):
    active = preshape(hand, 0.018, clearance=0.03, config=FINGERS)
    thumb, index = hand.fingers[0], hand.fingers[1]
    s = np.linalg.norm(thumb.tip_points(active[0])[0] - index.tip_points(active[1])[0])
    assert s == pytest.approx(0.048, abs=1e-4)
    np.testing.assert_array_equal(active[2:], hand.model.open_hand()[2:])
    np.testing.assert_array_equal(preshape(hand, 0.1, clearance=0.03, config=FINGERS),
                                  hand.model.open_hand())


def test_the_same_solver_grasps_with_the_three_finger_hand(small_hand):
    for d in (0.05, 0.06, 0.07):
        handle = cylinder((0.0, 0.0, 0.0), (0, 0, 1), d, 0.12)
        _, solution = _solve(small_hand, handle)
        assert solution.distance_error < MAX_ERROR
        assert solution.force_closure, solution.message
        assert [c.finger for c in solution.contacts] == ['thumb', 'index', 'middle']
        assert solution.positions.shape == (6,)
        position = dict(zip(solution.joint_names, solution.positions))
        assert position['thumb_distal'] == 0.8 * position['thumb_proximal']


def test_an_upright_cylinder_goes_on_down_to_the_table_for_the_fingers():
    table = -0.13
    # The bottle's side as detected: 81 mm of it, ending 50 mm above the table.
    fitted = ConeSurface(center=np.array([0.3, -0.2, -0.04]), axis=np.array([0.0, 0.0, 1.0]),
                         radius=0.033, slope=0.0, extent=0.08)
    down = standing_on(fitted, table)
    assert down.radius == fitted.radius and down.pinch_diameter == fitted.pinch_diameter
    assert down.center[2] - down.extent / 2 == pytest.approx(table)
    assert down.center[2] + down.extent / 2 == pytest.approx(fitted.center[2] + 0.04)
    below = np.array([[0.3 + 0.05, -0.2, -0.11]])  # beside the bottle, 20 mm above the table
    assert np.isinf(fitted.query(below).distance[0])
    assert down.query(below).distance[0] == pytest.approx(0.05 - 0.033)
    flipped = ConeSurface(center=fitted.center, axis=-fitted.axis, radius=0.033, slope=0.0,
                          extent=0.08)
    assert standing_on(flipped, table).center[2] == pytest.approx(down.center[2])
    # A lying handle, and a cone (its radius changes along the axis), are left alone.
    lying = ConeSurface(center=fitted.center, axis=np.array([0.0, 1.0, 0.0]), radius=0.009,
                        slope=0.0, extent=0.2)
    cone = ConeSurface(center=fitted.center, axis=fitted.axis, radius=0.033, slope=0.1,
                       extent=0.08)
    assert standing_on(lying, table) is lying and standing_on(cone, table) is cone


def test_an_upright_cylinder_goes_on_up_to_the_top_of_its_objects_points():
    table = -0.13
    fitted = ConeSurface(center=np.array([0.3, -0.2, -0.04]), axis=np.array([0.0, 0.0, 1.0]),
                         radius=0.033, slope=0.0, extent=0.08)
    # The bottle's points reach 0.115 m above the handle's centre (its cap).
    whole = standing_on(fitted, table, (-0.09, 0.115))
    assert whole.center[2] - whole.extent / 2 == pytest.approx(table)
    assert whole.center[2] + whole.extent / 2 == pytest.approx(-0.04 + 0.115)
    above = np.array([[0.3 + 0.05, -0.2, 0.03]])  # beside the bottle, above the handle
    assert np.isinf(fitted.query(above).distance[0])
    assert whole.query(above).distance[0] == pytest.approx(0.05 - 0.033)
    # The axis signed down: its top is the span's lower end.
    flipped = ConeSurface(center=fitted.center, axis=-fitted.axis, radius=0.033, slope=0.0,
                          extent=0.08)
    again = standing_on(flipped, table, (-0.115, 0.09))
    assert again.center[2] == pytest.approx(whole.center[2])
    assert again.extent == pytest.approx(whole.extent)
    # A span inside the handle changes nothing above it; a lying handle is left alone.
    assert standing_on(fitted, table, (-0.01, 0.01)).extent == \
        pytest.approx(standing_on(fitted, table).extent)
    lying = ConeSurface(center=fitted.center, axis=np.array([0.0, 1.0, 0.0]), radius=0.009,
                        slope=0.0, extent=0.2)
    assert standing_on(lying, table, (-0.1, 0.3)) is lying


@pytest.mark.parametrize('which', ['hand', 'small_hand'])
def test_the_pinch_scan_from_the_hands_constants_finds_the_same_angles(which, request):
    # _pinch_tau scans from the open hand on a grid cached on the hand: for every width the
    # same tau, bit for bit, as scanning S - width afresh.
    from ar601m_grasp.grasp import fingers as fingers_module

    hand = request.getfixturevalue(which)
    tolerance = fingers_module._tau_tolerance(hand, FINGERS)
    tau_min, s_min = fingers_module.closest_pinch(hand, steps=FINGERS.scan_steps,
                                                  tolerance=tolerance)
    widths = np.linspace(s_min + 1e-4, hand.open_width - 1e-4, 37)
    for width in widths:
        found = fingers_module._crossing(
            lambda t, width=width: fingers_module.thumb_index_distance(hand, t) - width,
            0.0, tau_min, steps=FINGERS.scan_steps, tolerance=tolerance)
        assert found is not None
        assert fingers_module._pinch_tau(hand, float(width), FINGERS) == found[0]
