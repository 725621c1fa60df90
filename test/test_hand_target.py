"""The hand target: the paper's B and displacement, palm orientations, IK ranking, bad input.

The AR-601M arm of urdf/ reaches an upright handle with the hand's grasp axis vertical only
from about 0.13 m above the table on (measured; see the report to the lead), so the upright
bottle whose target is IK-checked here stands on a shelf; the ladle lies on the table.
"""

from dataclasses import replace

import numpy as np
import pytest

from ar601m_grasp.errors import InvalidInputError, UnreachableError
from ar601m_grasp.grasp import candidates as candidates_module
from ar601m_grasp.grasp.candidates import (
    axial_shifts,
    axial_shifts_many,
    candidate_orientations,
    palm_target,
    tilted_axis_palm,
)
from ar601m_grasp.grasp.config import FingerSolverConfig, HandTargetConfig
from ar601m_grasp.grasp.fingers import HandleTooLargeError, preshape, solve_pinch
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.surfaces import surface_from_handle
from ar601m_grasp.grasp.target import compute_hand_target, paper_displacement
from ar601m_grasp.perception.handles import Handle
from ar601m_grasp.robot.ik import IkConfig, IkSolver
from ar601m_grasp.scene import TABLE_TOP_Z_M

TABLE_Z = TABLE_TOP_Z_M
TARGET = HandTargetConfig()
FINGERS = FingerSolverConfig()
EXACT_IK = IkConfig(position_tolerance=1e-9, orientation_tolerance=1e-9, time_budget=0.5,
                    max_iterations=200)


def cylinder(center, axis, diameter, extent=0.14) -> Handle:
    return Handle(kind='cylinder', center=np.asarray(center, float),
                  axis=np.asarray(axis, float), radius=diameter / 2.0, extent=extent,
                  score=1.0, shells=None, cluster_id=0, num_points=100)


LADLE = cylinder((0.40, -0.25, TABLE_Z + 0.04), (0, 1, 0), 0.018, 0.20)
SHELF_BOTTLE = cylinder((0.30, -0.30, 0.0), (0, 0, 1), 0.065)
JUICE_BOX = Handle(kind='box', center=np.array([0.30, -0.30, 0.0]),
                   axis=np.array([0.0, 0.0, 1.0]), radius=0.02, extent=0.105, score=1.0,
                   shells=None, cluster_id=0, num_points=100,
                   box_size=np.array([0.063, 0.040, 0.105]), box_rotation=np.eye(3))


@pytest.fixture(scope='module')
def hand(robot_model):
    return HandKinematics.from_model(robot_model)


@pytest.fixture(scope='module')
def q_home(robot_model):
    # Elbow bent, arm in front: a plausible "current" configuration.
    q = np.zeros(robot_model.n_arm)
    q[0], q[3] = 0.6, 1.2
    return np.clip(q, robot_model.arm_lower, robot_model.arm_upper)


def _tips_midpoint(model, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    thumb, index = model.fingers[0].tip_frame, model.fingers[1].tip_frame
    poses = model.frame_poses(q, [thumb, index], model.open_hand())
    C, D = poses[thumb][:3, 3], poses[index][:3, 3]
    return C, D, 0.5 * (C + D)


def test_b_is_equidistant_from_c_and_d_and_fixed_in_the_palm(hand):
    model = hand.model
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = model.random_arm_configuration(rng)
        C, D, B = _tips_midpoint(model, q)
        assert abs(np.linalg.norm(B - C) - np.linalg.norm(B - D)) < 1e-12
        assert np.linalg.norm(B - C) == pytest.approx(hand.open_width / 2, abs=1e-12)
        T = model.forward_kinematics(q)
        np.testing.assert_allclose(np.linalg.inv(T)[:3, :3] @ B + np.linalg.inv(T)[:3, 3],
                                   hand.B_palm, atol=1e-12)


def test_moving_the_hand_by_the_displacement_puts_b_on_a(hand, q_home):
    model = hand.model
    _, _, B_now = _tips_midpoint(model, q_home)
    A = B_now + np.array([0.04, -0.03, 0.02])
    displacement, B, T_paper = paper_displacement(hand, q_home, A)
    np.testing.assert_allclose(B, B_now, atol=1e-12)
    np.testing.assert_allclose(displacement, A - B_now, atol=1e-12)
    # The paper's target keeps the orientation; reach it (exact IK) and measure B by FK.
    np.testing.assert_allclose(T_paper[:3, :3], model.forward_kinematics(q_home)[:3, :3])
    q = IkSolver(model, config=EXACT_IK).solve_or_raise(T_paper, seed=q_home)
    assert np.linalg.norm(_tips_midpoint(model, q)[2] - A) < 1e-6


def test_the_best_target_puts_b_on_a_by_fk(hand, q_home):
    result = compute_hand_target(hand, LADLE, q_home, config=TARGET, finger_config=FINGERS)
    best = result.best
    assert best.reachable
    assert best.axial_shift == 0.0  # the paper's A: the ladle's handle is reachable there
    T = np.asarray(best.T_base_palm)
    np.testing.assert_allclose(T[:3, :3] @ hand.B_palm + T[:3, 3], LADLE.center, atol=1e-12)
    q = IkSolver(hand.model, config=EXACT_IK).solve_or_raise(T, seed=best.q_target)
    assert np.linalg.norm(_tips_midpoint(hand.model, q)[2] - LADLE.center) < 1e-6
    np.testing.assert_allclose(result.displacement, LADLE.center - result.B_current, atol=1e-12)


@pytest.mark.parametrize('handle', [LADLE, SHELF_BOTTLE])
def test_candidate_orientations_follow_the_rules(hand, handle):
    surface = surface_from_handle(handle, taper_threshold=FINGERS.taper_threshold)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
    candidates, considered = candidate_orientations(hand, surface, pinch, config=TARGET,
                                                    finger_config=FINGERS)
    shape = preshape(hand, surface.pinch_diameter, clearance=TARGET.preshape_clearance,
                     config=FINGERS)
    shifts = axial_shifts(surface.extent, TARGET)
    # 12 approach directions x 2 axis signs x 3 tilts x the grasp points along the handle;
    # an upright handle's rotations come twice (along the palm normal and between the tips).
    upright = abs(float(surface.axis[2])) > 0.7
    assert considered == 12 * 2 * 3 * len(shifts) * (2 if upright else 1)
    assert shifts[0] == 0.0 and np.all(np.abs(shifts) <= handle.extent / 2 - TARGET.axial_margin)
    # A lying handle is never taken along the fingers' flexion axis (tilt 0): it pivoted.
    tilts = TARGET.tilt_fractions if upright else TARGET.lying_tilt_fractions
    assert {c.tilt for c in candidates} == set(tilts)
    assert (0.0 in {c.tilt for c in candidates}) == upright
    axis = surface.axis
    for c in candidates:
        T = np.asarray(c.T_base_palm)
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        # B lands on the handle's axis, at the centre moved along the axis by the shift.
        np.testing.assert_allclose(c.grasp_point, handle.center + c.axial_shift * axis,
                                   atol=1e-12)
        np.testing.assert_allclose(R @ hand.B_palm + T[:3, 3], c.grasp_point, atol=1e-12)
        if c.tilt == 1.0:
            # The thumb-index line at S = d is perpendicular to the handle's axis ...
            assert abs(float((R @ pinch.line_palm) @ axis)) < 1e-12
        elif c.tilt == 0.0:
            # ... or the fingers' flexion axis runs along it ...
            assert abs(float((R @ hand.wrap_axis_palm) @ axis)) == pytest.approx(1.0)
        else:
            # ... or an axis that fraction of the way between them.
            between = tilted_axis_palm(hand, pinch, c.tilt)
            assert abs(float((R @ between) @ axis)) == pytest.approx(1.0)
        # The palm faces the handle, approaching perpendicular to the axis, not from below,
        # along the palm normal or (upright handles) midway between the preshaped tips,
        tips_line = R @ (hand.fingers[0].tip_points(np.array([shape[0]]))[0]
                         - hand.fingers[1].tip_points(np.array([shape[1]]))[0])
        tips_line -= (tips_line @ axis) * axis
        along_normal = np.allclose(c.approach, R @ hand.approach_palm, atol=1e-12)
        assert along_normal or (upright and abs(float(c.approach @ tips_line)) < 1e-9)
        if upright:  # with the thumb's path clear of the handle until the last 5 mm,
            thumb = hand.fingers[0].capsules(np.array([shape[0]]))[0].reshape(-1, 3)
            for back in np.linspace(0.005, TARGET.pregrasp_distance, 20):
                points = thumb @ R.T + T[:3, 3] - back * np.asarray(c.approach)
                assert np.all(surface.query(points).distance
                              > hand.fingers[0].capsule_radius.max())
        assert abs(float(c.approach @ axis)) < 1e-12
        assert c.approach[2] <= TARGET.max_approach_up
        # and the pre-grasp backs off along the approach.
        np.testing.assert_allclose(T[:3, 3] - np.asarray(c.T_base_pregrasp)[:3, 3],
                                   TARGET.pregrasp_distance * np.asarray(c.approach),
                                   atol=1e-12)
    assert [c.prior for c in candidates] == sorted((c.prior for c in candidates), reverse=True)


def test_ladle_lying_is_approached_from_above(hand, q_home):
    result = compute_hand_target(hand, LADLE, q_home, config=TARGET, finger_config=FINGERS)
    assert result.best.approach[2] < -0.5
    # The finger check ranked a force-closure grasp first, and says so on the candidate.
    assert result.fingers is not None and result.fingers.force_closure
    assert result.best.force_closure and result.best.epsilon == result.fingers.epsilon
    unchecked = compute_hand_target(hand, LADLE, q_home, finger_config=FINGERS,
                                    config=replace(TARGET, check_fingers=False))
    assert unchecked.fingers is None and unchecked.best.force_closure is None
    for c in result.candidates:
        if c.reachable:
            for q, T in ((c.q_target, c.T_base_palm), (c.q_pregrasp, c.T_base_pregrasp)):
                assert hand.model.within_limits(q)
                reached = hand.model.forward_kinematics(q)
                assert np.linalg.norm(reached[:3, 3] - np.asarray(T)[:3, 3]) \
                    <= TARGET.ik_position_tolerance
    # The first force-closure candidate leads; the others stay in (reachable, score) order.
    assert result.candidates[0].force_closure
    rest = result.candidates[1:]
    assert rest == tuple(sorted(rest, key=lambda c: (not c.reachable, -c.score)))


def test_a_lying_handle_may_also_be_approached_straight_down(hand):
    surface = surface_from_handle(LADLE, taper_threshold=FINGERS.taper_threshold)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
    config = replace(TARGET, table_height=-10.0)  # no table: compare the orientations alone
    usual, made = candidate_orientations(hand, surface, pinch, config=config,
                                         finger_config=FINGERS)
    # Every palm rotation, whichever way it approaches (a palm leaning far towards the body is
    # dropped as an approach from beyond the object; coming straight down it is not).
    every, _ = candidate_orientations(
        hand, surface, pinch, finger_config=FINGERS,
        config=replace(config, max_approach_up=1.0, min_approach_outward=-1.0))
    down, made_down = candidate_orientations(hand, surface, pinch, config=config,
                                             finger_config=FINGERS, pregrasp_above=True)
    straight_down = np.isclose(down.approach[:, 2], -1.0)
    assert np.count_nonzero(straight_down) > np.count_nonzero(np.isclose(usual.approach[:, 2],
                                                                          -1.0))
    # Each palm that leans over the handle once more, the same rotation and grasp point, its
    # pre-grasp straight above the target; only palms that face down.
    assert made_down > made and len(down) > len(usual)
    assert np.all(down.T_base_palm[straight_down][:, 2, :3] @ hand.approach_palm < 0.0)
    for k in np.flatnonzero(straight_down)[:20]:
        T, T_pre = down[int(k)].T_base_palm, down[int(k)].T_base_pregrasp
        np.testing.assert_allclose(T_pre[:3, 3], T[:3, 3] + [0.0, 0.0, config.pregrasp_distance],
                                   atol=1e-12)
        assert any(np.allclose(T, U) for U in every.T_base_palm)
    leaning = down.approach[~straight_down]
    assert len(leaning) == len(usual) - np.count_nonzero(np.isclose(usual.approach[:, 2], -1.0))
    # Not for an upright handle: there the hand comes from the side.
    bottle = surface_from_handle(SHELF_BOTTLE, taper_threshold=FINGERS.taper_threshold)
    bottle_pinch = solve_pinch(hand, bottle.pinch_diameter, config=FINGERS)
    side, _ = candidate_orientations(hand, bottle, bottle_pinch, config=config,
                                     finger_config=FINGERS)
    side_down, _ = candidate_orientations(hand, bottle, bottle_pinch, config=config,
                                          finger_config=FINGERS, pregrasp_above=True)
    assert len(side_down) == len(side)


def test_no_pose_puts_the_closing_hand_into_a_part_beyond_the_handle(hand):
    from ar601m_grasp.grasp.candidates import _FINGER_CLEARANCE, PART_CHECK_CLOSURES
    from ar601m_grasp.perception.handles import ObjectPart

    # The ladle's bowl beyond the handle's -y end: a box 76 x 83 x 33 mm on the table.
    bowl = ObjectPart(center=np.array([0.40, -0.25 - 0.10 - 0.045, TABLE_Z + 0.0165]),
                      rotation=np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
                      size=np.array([0.083, 0.076, 0.033]))
    surface = surface_from_handle(LADLE, taper_threshold=FINGERS.taper_threshold)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
    shape = preshape(hand, surface.pinch_diameter, clearance=TARGET.preshape_clearance,
                     config=FINGERS)
    kwargs = dict(config=TARGET, finger_config=FINGERS, approach_shape=shape)
    free, _ = candidate_orientations(hand, surface, pinch, **kwargs)
    kept, _ = candidate_orientations(hand, surface, pinch, object_parts=(bowl,), **kwargs)

    def in_bowl(T: np.ndarray) -> bool:
        for f in PART_CHECK_CLOSURES:
            points, radii = hand.hull(shape + f * (hand.model.finger_upper - shape))
            local = np.abs((points @ T[:3, :3].T + T[:3, 3] - bowl.center) @ bowl.rotation)
            grown = 0.5 * bowl.size + (radii + _FINGER_CLEARANCE)[:, None]
            if np.any(np.all(local < grown, axis=1)):
                return True
        return False

    dropped = [T for T in free.T_base_palm
               if not any(np.allclose(T, U) for U in kept.T_base_palm)]
    # Some poses near the bowl are dropped, each one reaching into it; none kept does; poses
    # far from the bowl stay.
    assert dropped and all(in_bowl(T) for T in dropped)
    assert not any(in_bowl(T) for T in kept.T_base_palm)
    far = free.grasp_point[:, 1] > LADLE.center[1] + 0.02
    assert np.count_nonzero(kept.grasp_point[:, 1] > LADLE.center[1] + 0.02) \
        == np.count_nonzero(far)


def test_upright_bottle_is_approached_from_the_side(hand, q_home):
    result = compute_hand_target(hand, SHELF_BOTTLE, q_home, config=TARGET,
                                 finger_config=FINGERS)
    assert result.best.reachable
    assert abs(result.best.approach[2]) < 1e-12
    assert 0.0 <= result.best.joint_margin <= 0.5
    assert hand.model.within_limits(result.best.q_target)


def _box_distance(box, points):
    """Signed distance [m] of points (N, 3) from the box (negative inside)."""
    local = np.abs((points - box.center) @ box.R_base_box) - box.half
    return np.linalg.norm(np.maximum(local, 0.0), axis=1) + np.minimum(local.max(axis=1), 0.0)


def test_box_candidates_pinch_across_the_width_or_face_it_and_clear_it(hand):
    surface = surface_from_handle(JUICE_BOX, taper_threshold=FINGERS.taper_threshold)
    assert surface.pinch_diameter == pytest.approx(0.040)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
    config = replace(TARGET, tilt_fractions=(1.0,), table_height=-10.0)
    candidates, considered = candidate_orientations(hand, surface, pinch, config=config,
                                                    finger_config=FINGERS)
    assert considered >= len(candidates) > 0
    width = surface.pinch_direction
    shape = preshape(hand, surface.pinch_diameter, clearance=config.preshape_clearance,
                     config=FINGERS)
    points, radii = hand.hull(shape)
    rigid = len(hand.rigid_hull_radii)
    families = set()
    for c in candidates:
        T = np.asarray(c.T_base_palm)
        R = T[:3, :3]
        across = abs(abs(float((R @ pinch.line_palm) @ width)) - 1.0) < 1e-9
        facing = np.max(np.abs(surface.R_base_box.T @ (R @ hand.approach_palm))) > 1 - 1e-9
        assert across or facing
        families.add('across' if across else 'facing')
        if across:  # it slides in along the faces of the width
            assert abs(float(np.asarray(c.approach) @ width)) < 1e-9
        # The approaching hand clears the box: the palm by the table clearance, the fingers
        # by a little less; and B lies inside the box.
        spheres = points @ R.T + T[:3, 3]
        gap = _box_distance(surface, spheres) - radii
        assert gap[:rigid].min() >= config.table_clearance - 1e-9
        assert gap.min() >= 0.0
        B = R @ hand.B_palm + T[:3, 3]
        assert _box_distance(surface, B[None])[0] <= -config.axial_margin + 1e-12
        # The thumb's path clears the box until the last 5 mm (for a box square to a face,
        # the thumb, deeper than the palm, crosses the upright juice box: those are dropped).
        thumb = hand.fingers[0].capsules(np.array([shape[0]]))[0].reshape(-1, 3)
        for back in np.linspace(0.005, config.pregrasp_distance, 20):
            moved = thumb @ R.T + T[:3, 3] - back * np.asarray(c.approach)
            assert np.all(_box_distance(surface, moved) > hand.fingers[0].capsule_radius.max())
    assert 'across' in families


def test_pinch_tips_centring_puts_both_tips_on_the_surface(hand):
    config = replace(TARGET, hand_centre='pinch_tips', tilt_fractions=(1.0,))
    surface = surface_from_handle(SHELF_BOTTLE, taper_threshold=FINGERS.taper_threshold)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
    candidates, _ = candidate_orientations(hand, surface, pinch, config=config,
                                           finger_config=FINGERS)
    T = np.asarray(candidates[0].T_base_palm)
    tips = np.array([pinch.thumb_tip, pinch.index_tip]) @ T[:3, :3].T + T[:3, 3]
    # Each tip is off by half of the pinch's own |S - d|, nothing more.
    np.testing.assert_allclose(surface.query(tips).distance, 0.0, atol=pinch.error / 2 + 1e-12)


def test_table_filter_keeps_the_hand_above_the_table(hand):
    surface = surface_from_handle(LADLE, taper_threshold=FINGERS.taper_threshold)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
    kept, _ = candidate_orientations(hand, surface, pinch, config=TARGET,
                                     finger_config=FINGERS)
    free, _ = candidate_orientations(hand, surface, pinch,
                                     config=replace(TARGET, table_height=-10.0),
                                     finger_config=FINGERS)
    assert len(kept) < len(free)  # the table removes some: it is tested, not ignored


def test_handle_outside_the_workspace_is_a_clear_error(hand, q_home):
    far = cylinder((1.5, -0.2, 0.0), (0, 0, 1), 0.065)
    with pytest.raises(UnreachableError, match='outside the workspace'):
        compute_hand_target(hand, far, q_home, config=TARGET, finger_config=FINGERS)
    # Within the reach bound, but under the table top: every orientation is filtered out.
    under = cylinder((0.3, -0.25, TABLE_Z - 0.05), (0, 0, 1), 0.065)
    with pytest.raises(UnreachableError, match='into the table'):
        compute_hand_target(hand, under, q_home, config=TARGET, finger_config=FINGERS)
    # No IK solution: here because no pose may be tried (seed gate 0).
    with pytest.raises(UnreachableError, match='no palm orientation reaches'):
        compute_hand_target(hand, SHELF_BOTTLE, q_home, config=replace(TARGET, seed_gate=0.0),
                            finger_config=FINGERS)


@pytest.mark.parametrize('change, error, match', [
    ({'radius': -0.01}, InvalidInputError, 'radius'),
    ({'radius': float('nan')}, InvalidInputError, 'radius'),
    ({'axis': np.zeros(3)}, InvalidInputError, 'axis'),
    ({'radius': 0.07}, HandleTooLargeError, 'too large'),
])
def test_bad_handles_are_clear_errors(hand, q_home, change, error, match):
    with pytest.raises(error, match=match):
        compute_hand_target(hand, replace(SHELF_BOTTLE, **change), q_home, config=TARGET,
                            finger_config=FINGERS)


def test_bad_configuration_is_a_clear_error(hand):
    with pytest.raises(InvalidInputError, match='q_current'):
        compute_hand_target(hand, LADLE, np.zeros(3), config=TARGET, finger_config=FINGERS)


def test_palm_target_formula(hand):
    rng = np.random.default_rng(5)
    A = rng.normal(size=3)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R *= np.linalg.det(R)
    T = palm_target(A, R, hand.B_palm)
    np.testing.assert_allclose(T[:3, :3] @ hand.B_palm + T[:3, 3], A, atol=1e-12)


def test_a_lying_handle_is_taken_nearest_the_middle_of_its_object(hand):
    from ar601m_grasp.grasp.candidates import balance_shift

    # The ladle: its points reach 0.20 m beyond the handle's centre on the bowl's side and
    # 0.13 m on the other; the middle of that span lies 0.035 m towards the bowl.
    ladle = replace(LADLE, object_span=(-0.13, 0.20))
    assert balance_shift(ladle, TARGET) == pytest.approx(0.035)
    # Inside the handle's grasp points; the handle's centre without a span, on upright
    # handles and on boxes (their object hangs below the grasp).
    half = 0.5 * LADLE.extent - TARGET.axial_margin
    assert balance_shift(replace(LADLE, object_span=(-0.1, 0.5)), TARGET) == \
        pytest.approx(half)
    assert balance_shift(LADLE, TARGET) == 0.0
    assert balance_shift(replace(SHELF_BOTTLE, object_span=(-0.07, 0.2)), TARGET) == 0.0
    assert balance_shift(replace(JUICE_BOX, object_span=(-0.05, 0.2)), TARGET) == 0.0
    # The prior then ranks the grasp point nearest that middle first.
    surface = surface_from_handle(ladle, taper_threshold=FINGERS.taper_threshold)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
    for centre in (0.0, 0.04, -0.06):
        candidates, _ = candidate_orientations(hand, surface, pinch, config=TARGET,
                                               finger_config=FINGERS, axial_centre=centre)
        assert candidates.axial_shift[0] == pytest.approx(centre)


def test_axial_shifts_many_gives_each_extents_shifts_in_one_array():
    # Rows of the batched form against the loop they replace (np.arange per extent),
    # including extents with no room (half <= 0) and ones ending just past a step.
    rng = np.random.default_rng(3)
    step, margin = TARGET.axial_step, TARGET.axial_margin
    extents = np.concatenate([rng.uniform(0.0, 0.3, 200),
                              2.0 * (margin + step * np.arange(6)) + 1e-12, [2.0 * margin]])
    batched = axial_shifts_many(extents, TARGET)
    for extent, row in zip(extents, batched):
        half = 0.5 * extent - margin
        if half <= 0.0:
            expected = np.zeros(1)
        else:
            steps = np.arange(step, half, step)
            steps = np.append(steps[steps < half - 0.25 * step], half)
            expected = np.concatenate([[0.0], np.column_stack([steps, -steps]).ravel()])
        np.testing.assert_array_equal(row[np.isfinite(row)], expected)
        assert np.all(np.isnan(row[len(expected):]))
        np.testing.assert_array_equal(axial_shifts(extent, TARGET), expected)


def test_box_depths_only_for_kept_directions_keep_the_candidates(hand):
    # The box's depths are computed only where the direction filter keeps the rotation: the
    # candidates must be those of a filter that keeps every direction, less the dropped ones,
    # in the same order and bit for bit.
    box = replace(JUICE_BOX, center=np.array([0.32, -0.28, TABLE_Z + 0.06]))
    surface = surface_from_handle(box, taper_threshold=FINGERS.taper_threshold)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
    config = replace(TARGET, table_height=TABLE_Z)
    gated, _ = candidate_orientations(hand, surface, pinch, config=config,
                                      finger_config=FINGERS)
    every, _ = candidate_orientations(
        hand, surface, pinch, config=replace(config, max_approach_up=1.0,
                                             min_approach_outward=-1.0),
        finger_config=FINGERS)
    outward = box.center - hand.shoulder_base
    outward[2] = 0.0
    outward /= np.linalg.norm(outward)
    keep = (every.approach[:, 2] <= config.max_approach_up) \
        & (every.approach @ outward >= config.min_approach_outward)
    assert 0 < len(gated) < len(every)
    np.testing.assert_array_equal(gated.T_base_palm, every.T_base_palm[keep])
    np.testing.assert_array_equal(gated.prior, every.prior[keep])
    np.testing.assert_array_equal(gated.axis_sign, every.axis_sign[keep])
    np.testing.assert_array_equal(gated.grasp_point, every.grasp_point[keep])


def _sweep_every_point(hand, surface, shape, R, v, positions, ok, pregrasp_distance):
    """The thumb-sweep test with every point of every placement queried (no screening)."""
    capsules = hand.fingers[0].capsules(np.array([shape[0]]))[0]
    fractions = np.linspace(0.0, 1.0, candidates_module._SWEEP_POINTS_PER_CAPSULE)
    points = (capsules[:, :1, :] * (1.0 - fractions)[None, :, None]
              + capsules[:, 1:, :] * fractions[None, :, None]).reshape(-1, 3)
    radii = np.repeat(hand.fingers[0].capsule_radius,
                      candidates_module._SWEEP_POINTS_PER_CAPSULE)
    k, j = np.nonzero(ok)
    back = np.linspace(candidates_module._SWEEP_FREE_END, pregrasp_distance,
                       candidates_module._SWEEP_STEPS)
    placed = np.einsum('nij,pj->npi', R[k], points)[:, None, :, :] \
        + (positions[k, j][:, None, :] - back[None, :, None] * v[k][:, None, :])[:, :, None, :]
    distance = surface.query(placed.reshape(-1, 3)).distance.reshape(placed.shape[:3])
    return np.any(distance < radii + candidates_module._FINGER_CLEARANCE, axis=(1, 2))


def test_the_thumb_sweeps_query_only_points_within_reach_and_keep_the_candidates(
        hand, monkeypatch):
    # The thumb-sweep test screens whole thumb placements, then (a round handle) points,
    # that cannot come within reach of the surface: the candidates must be those of querying
    # every point, for round handles and boxes.
    box = replace(JUICE_BOX, center=np.array([0.32, -0.28, TABLE_Z + 0.06]))
    hits = []
    for handle in (SHELF_BOTTLE, replace(SHELF_BOTTLE, radius=0.02, extent=0.08), box):
        surface = surface_from_handle(handle, taper_threshold=FINGERS.taper_threshold)
        pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
        config = replace(TARGET, table_height=TABLE_Z) if handle is box else TARGET
        fast, _ = candidate_orientations(hand, surface, pinch, config=config,
                                         finger_config=FINGERS)
        inner = candidates_module._thumb_sweeps_through

        def compared(*args, inner=inner):
            # Each call's verdicts against every point's, and how many poses it drops.
            found = inner(*args)
            np.testing.assert_array_equal(found, _sweep_every_point(*args))
            hits.append(int(np.count_nonzero(found)))
            return found
        with monkeypatch.context() as patch:
            patch.setattr(candidates_module, '_thumb_sweeps_through', compared)
            every, _ = candidate_orientations(hand, surface, pinch, config=config,
                                              finger_config=FINGERS)
        assert len(fast) > 0
        np.testing.assert_array_equal(fast.T_base_palm, every.T_base_palm)
        np.testing.assert_array_equal(fast.prior, every.prior)
    # The sweeps dropped poses (the comparison tested hits, not only misses).
    assert sum(hits) > 0


def _depths_every_sphere(hand, box, R, v, along, hull_points, hull_radii, config):
    """A box's depth offsets with every sphere's exits computed (no sparse gather)."""
    spheres = np.einsum('kij,mj->kmi', R, hull_points - np.asarray(hand.B_palm))
    spheres = (spheres[:, None, :, :] + along[:, :, None, :]) @ box.R_base_box
    motion = (-v @ box.R_base_box)[:, None, None, :]
    clearance = np.full(len(hull_radii), candidates_module._FINGER_CLEARANCE)
    clearance[:len(hand.rigid_hull_radii)] = config.table_clearance
    grown = box.half + (hull_radii + clearance)[:, None]
    inside = np.all(np.abs(spheres) < grown, axis=-1)
    with np.errstate(divide='ignore', invalid='ignore'):
        exits = (np.sign(motion) * grown - spheres) / motion
    exits = np.where(np.abs(motion) > 1e-9, exits, np.inf)
    return np.max(np.where(inside, np.min(exits, axis=-1), 0.0), axis=-1)


def test_a_boxs_depths_from_the_spheres_inside_only_are_those_of_every_sphere(
        hand, monkeypatch):
    # _box_depth_offsets computes the exits of the spheres inside the box only: the depths,
    # and so the candidates, must be those of computing every sphere's, bit for bit.
    compared_calls = []
    for center, rotation in (((0.32, -0.28, TABLE_Z + 0.06), np.eye(3)),
                             ((0.30, -0.22, TABLE_Z + 0.06),
                              np.array([[0.8, -0.6, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 1.0]]))):
        box = replace(JUICE_BOX, center=np.array(center), box_rotation=rotation)
        surface = surface_from_handle(box, taper_threshold=FINGERS.taper_threshold)
        pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
        config = replace(TARGET, table_height=TABLE_Z)
        inner = candidates_module._box_depth_offsets

        def compared(*args, inner=inner):
            depth = inner(*args)
            np.testing.assert_array_equal(depth, _depths_every_sphere(*args))
            compared_calls.append(int(np.count_nonzero(depth > 0.0)))
            return depth
        with monkeypatch.context() as patch:
            patch.setattr(candidates_module, '_box_depth_offsets', compared)
            found, _ = candidate_orientations(hand, surface, pinch, config=config,
                                              finger_config=FINGERS)
        assert len(found) > 0
    # Some depths were moved back (the comparison tested the inside spheres, not only zeros).
    assert compared_calls and sum(compared_calls) > 0


def test_the_rotations_about_a_round_handle_are_those_of_one_matrix_at_a_time(hand):
    # _revolution_rotations builds its rotations as arrays: the same matrices, bit for bit,
    # and signs as building them one at a time (the candidates' order and priors rest on
    # them).
    rng = np.random.default_rng(5)
    pinch = solve_pinch(hand, 0.03, config=FINGERS)
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        outward = np.array([*rng.normal(size=2), 0.0])
        outward /= np.linalg.norm(outward)
        axis_palm = tilted_axis_palm(hand, pinch, float(rng.uniform()))
        step = float(rng.uniform(0.1, 0.6))
        made = candidates_module._revolution_rotations(hand, axis, axis_palm, outward, step)
        e1 = outward - axis * float(outward @ axis)
        e1 /= np.linalg.norm(e1)
        e2 = candidates_module._cross(axis, e1)
        n = hand.approach_palm
        R_palm_grasp = np.column_stack([candidates_module._cross(axis_palm, n), axis_palm, n])
        count = max(int(np.floor(2.0 * np.pi / step + 1e-9)), 1)
        angles = np.arange(count) * (2.0 * np.pi / count)
        expected = []
        for v in np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2:
            for sign in (1, -1):
                R_base_grasp = np.column_stack([candidates_module._cross(sign * axis, v),
                                                sign * axis, v])
                expected.append((R_base_grasp @ R_palm_grasp.T, sign))
        assert [sign for _, sign in made] == [sign for _, sign in expected]
        np.testing.assert_array_equal(np.array([R for R, _ in made]),
                                      np.array([R for R, _ in expected]))
