"""The fallback palm poses of round handles (grasp.candidates rim_family, raised_family):
where they go, that they rank after every other candidate, and that they give the short
cans and the lying bottle a reachable palm pose where the other candidates give none.

The handles are the detector's at tuning raw draws (bench seeds 200 and 201).
"""

from dataclasses import replace

import numpy as np
import pytest

from ar601m_grasp.errors import UnreachableError
from ar601m_grasp.grasp.candidates import (
    RAISED_DEPTHS,
    RIM_DEPTHS,
    RIM_MAX_ABOVE_HANDLE,
    RIM_SHALLOW_DEPTHS,
    candidate_orientations,
    fallback_prior_offset,
)
from ar601m_grasp.grasp.fingers import preshape, solve_pinch
from ar601m_grasp.grasp.surfaces import surface_from_handle
from ar601m_grasp.perception.handles import Handle
from ar601m_grasp.pipeline.config import pipeline_target_config
from ar601m_grasp.pipeline.solvers import LocalSolvers

CONFIG = pipeline_target_config()


def cylinder(center, axis, radius, extent, span) -> Handle:
    return Handle(kind='cylinder', center=np.asarray(center, float),
                  axis=np.asarray(axis, float), radius=radius, extent=extent, score=1.0,
                  shells=None, cluster_id=0, num_points=100, object_span=span)


# Soda can, raw draw 200: 115 mm tall, its handle 58 mm long about its middle.
SODA_CAN = cylinder((0.347, -0.1933, -0.0663), (0.0, 0.0, 1.0), 0.03325, 0.0583,
                    (-0.052, 0.055))
# Lying bottle, raw draw 201: r 33 mm, its axis 33 mm above the table.
LYING_BOTTLE = cylinder((0.31, -0.276, -0.097), (0.54, -0.84, -0.01), 0.033, 0.081,
                        (-0.095, 0.112))


@pytest.fixture(scope='module')
def solvers(robot_model):
    return LocalSolvers(robot_model)


@pytest.fixture(scope='module')
def hand(solvers):
    return solvers.hand


def _candidates(hand, solvers, handle):
    surface = surface_from_handle(handle, taper_threshold=solvers.finger_config.taper_threshold)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=solvers.finger_config)
    shape = preshape(hand, surface.pinch_diameter, clearance=CONFIG.preshape_clearance,
                     config=solvers.finger_config)
    span = handle.object_span if surface.axis[2] > 0.9 else None
    return candidate_orientations(hand, surface, pinch, config=CONFIG,
                                  finger_config=solvers.finger_config, approach_shape=shape,
                                  object_span=span)[0]


def _lowest_standard(candidates, n_standard):
    return float(np.min(candidates.prior[:n_standard])) if n_standard else np.inf


def test_the_rim_family_ranks_after_the_side_grasps_and_leaves_them_unchanged(hand, solvers):
    without = _candidates(hand, solvers, replace(SODA_CAN, object_span=None))
    with_rim = _candidates(hand, solvers, SODA_CAN)
    assert len(with_rim) > len(without)
    # The side grasps come first, the same poses in the same order; then the rim family.
    np.testing.assert_array_equal(with_rim.T_base_palm[:len(without)], without.T_base_palm)
    fallback = slice(len(without), None)
    assert np.max(with_rim.prior[fallback]) < _lowest_standard(with_rim, len(without))
    assert np.max(with_rim.prior[fallback]) < np.min(without.prior) - 0.5 * \
        fallback_prior_offset(CONFIG)
    # Where B goes: on the handle's axis, at the handle's grasp points or 25/35 mm below the
    # object's top (RIM_DEPTHS), or 15 mm (RIM_SHALLOW_DEPTHS); approached from the side (rim
    # heights only) or straight down.
    points = with_rim.grasp_point[fallback]
    radial = points[:, :2] - SODA_CAN.center[:2]
    np.testing.assert_allclose(radial, 0.0, atol=1e-9)
    top = SODA_CAN.center[2] + SODA_CAN.object_span[1]
    heights = top - points[:, 2]
    deep = np.isclose(heights[:, None], RIM_DEPTHS, atol=1e-9).any(axis=1)
    shallow = np.isclose(heights[:, None], RIM_SHALLOW_DEPTHS, atol=1e-9).any(axis=1)
    rim = deep | shallow
    assert deep.any() and shallow.any()
    # The shallow rim grasps rank after every other rim grasp (and every side grasp).
    assert np.max(with_rim.prior[fallback][shallow]) < np.min(with_rim.prior[fallback][~shallow])
    approach = with_rim.approach[fallback]
    down = np.isclose(approach[:, 2], -1.0)
    assert down.any() and (~down).any()
    assert np.all(rim[~down])  # from the side only at the rim heights
    np.testing.assert_allclose(approach[~down][:, 2], 0.0, atol=1e-9)
    # A straight-down approach's pre-grasp lies straight above its target.
    index = len(without) + int(np.flatnonzero(down)[0])
    candidate = with_rim[index]
    offset = np.asarray(candidate.T_base_pregrasp)[:3, 3] \
        - np.asarray(candidate.T_base_palm)[:3, 3]
    np.testing.assert_allclose(offset, [0.0, 0.0, CONFIG.pregrasp_distance], atol=1e-12)
    # Every kept pose's hand clears the table (the rim heights keep the little finger off it).
    assert np.all(with_rim.grasp_point[:, 2] > CONFIG.table_height)


def test_no_rim_grasps_where_the_object_rises_far_above_its_handle(hand, solvers):
    # A bottle: the neck ends more than RIM_MAX_ABOVE_HANDLE above the body's handle.
    bottle = replace(SODA_CAN, object_span=(-0.052, 0.5 * SODA_CAN.extent
                                            + RIM_MAX_ABOVE_HANDLE + 0.01))
    candidates = _candidates(hand, solvers, bottle)
    top = bottle.center[2] + 0.5 * bottle.extent
    assert np.all(candidates.grasp_point[:, 2] <= top + 1e-9)


def test_the_raised_family_puts_b_above_a_lying_handles_axis(hand, solvers):
    candidates = _candidates(hand, solvers, LYING_BOTTLE)
    assert len(candidates)
    # With B on its axis every orientation of this handle is filtered out (the fingers in the
    # table): each candidate left is the raised family's, B inside the surface toward the palm.
    assert np.all(candidates.prior < -0.5 * fallback_prior_offset(CONFIG))
    axis = LYING_BOTTLE.axis / np.linalg.norm(LYING_BOTTLE.axis)
    rel = candidates.grasp_point - LYING_BOTTLE.center
    off_axis = rel - np.outer(rel @ axis, axis)
    depth = LYING_BOTTLE.radius - np.linalg.norm(off_axis, axis=1)
    assert np.isclose(depth[:, None], RAISED_DEPTHS, atol=1e-9).any(axis=1).all()
    # ... moved back along the approach (the palm normal), so above the axis.
    np.testing.assert_allclose(off_axis / np.linalg.norm(off_axis, axis=1)[:, None],
                               -candidates.approach, atol=1e-9)
    assert np.all(candidates.grasp_point[:, 2] > LYING_BOTTLE.center[2])
    assert 0.0 in set(np.round(candidates.tilt, 6))  # untilted, as the region reaches it


@pytest.mark.parametrize('handle', [SODA_CAN, LYING_BOTTLE], ids=['soda_can', 'lying_bottle'])
def test_the_fallbacks_give_a_reachable_collision_checked_pose(solvers, handle):
    q = np.clip(np.zeros(solvers.model.n_arm), solvers.model.arm_lower, solvers.model.arm_upper)
    if handle is SODA_CAN:
        # Without the object's span (no rim family) no palm pose reaches this can.
        with pytest.raises(UnreachableError):
            solvers.hand_target(replace(handle, object_span=None), q)
    answer = solvers.hand_target(handle, q)
    assert answer.reachable
    assert answer.reachable[0].score < -0.5 * fallback_prior_offset(CONFIG)
