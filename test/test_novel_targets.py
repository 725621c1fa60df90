"""Palm poses for the novel objects whose 'target' failed on tuning raw draws (issue 16): the
jar's shallow rim grasp (grasp.candidates RIM_SHALLOW_DEPTHS), and the rim grasps kept off the
wire-handle tin's wire (its object part).

The handles are the detector's at tuning raw draws (bench seeds 200-209).
"""

from dataclasses import replace

import numpy as np
import pytest

from ar601m_grasp.errors import UnreachableError
from ar601m_grasp.grasp import candidates
from ar601m_grasp.grasp.candidates import RIM_SHALLOW_DEPTHS, fallback_prior_offset
from ar601m_grasp.grasp.fingers import preshape, solve_pinch
from ar601m_grasp.grasp.surfaces import surface_from_handle
from ar601m_grasp.perception.handles import Handle, ObjectPart
from ar601m_grasp.pipeline.config import pipeline_target_config
from ar601m_grasp.pipeline.solvers import LocalSolvers

CONFIG = pipeline_target_config()


def cylinder(center, axis, radius, extent, span) -> Handle:
    return Handle(kind='cylinder', center=np.asarray(center, float),
                  axis=np.asarray(axis, float), radius=radius, extent=extent, score=1.0,
                  shells=None, cluster_id=0, num_points=100, object_span=span)


# The jar (106 mm tall) at raw draw 202: its handle 37 mm long below the middle of its body.
JAR = cylinder((0.285, -0.055, -0.073), (-0.0104, 0.0001, 0.9999), 0.038, 0.037,
               (-0.0453, 0.0533))


# The wire-handle tin at raw draw 200: its body's handle, and the box around the wire's upper
# part (a part of the object beyond the handle), 22 mm off the tin's wall.
WIRE_PART = ObjectPart(center=np.array([0.3739, -0.3238, -0.0484]),
                       rotation=np.array([[-0.0209, 0.9998, 0.0], [0.0161, 0.0003, 0.9999],
                                          [0.9997, 0.0209, -0.0161]]),
                       size=np.array([0.0383, 0.0102, 0.0155]))
WIRE_TIN = replace(cylinder((0.3475, -0.3738, -0.0922), (-0.0209, 0.0161, 0.9997), 0.03756,
                            0.0470, (-0.0258, 0.0760)), object_parts=(WIRE_PART,))


@pytest.fixture(scope='module')
def solvers(robot_model):
    return LocalSolvers(robot_model)


def _q(solvers):
    model = solvers.model
    return np.clip(np.zeros(model.n_arm), model.arm_lower, model.arm_upper)


def test_the_jar_is_reached_only_by_the_shallow_rim_grasp(solvers, monkeypatch):
    # Without the shallow depth (B 25 and 35 mm below the top) the little finger is in the
    # table at every rotation: no palm pose.
    with monkeypatch.context() as patch:
        patch.setattr(candidates, 'RIM_SHALLOW_DEPTHS', ())
        with pytest.raises(UnreachableError):
            solvers.hand_target(JAR, _q(solvers))
    answer = solvers.hand_target(JAR, _q(solvers))
    assert answer.reachable
    best = answer.detail.best
    top = JAR.center[2] + JAR.object_span[1]
    # B on the jar's axis, 15 mm below its top, the hand coming straight down onto it.
    assert top - best.grasp_point[2] == pytest.approx(RIM_SHALLOW_DEPTHS[0], abs=1e-3)
    np.testing.assert_allclose(best.approach, [0.0, 0.0, -1.0], atol=1e-9)
    # Ranked after the deeper rim grasps: twice the fallback offset below the usual priors.
    assert best.prior < -1.5 * fallback_prior_offset(CONFIG)


def _candidates(solvers, handle):
    hand, fingers = solvers.hand, solvers.finger_config
    surface = surface_from_handle(handle, taper_threshold=fingers.taper_threshold)
    shape = preshape(hand, surface.pinch_diameter, clearance=CONFIG.preshape_clearance,
                     config=fingers)
    made = candidates.candidate_orientations(
        hand, surface, solve_pinch(hand, surface.pinch_diameter, config=fingers), config=CONFIG,
        finger_config=fingers, approach_shape=shape, object_span=handle.object_span,
        object_parts=handle.object_parts)[0]
    return made, shape


def test_the_rim_grasps_keep_the_hand_off_the_objects_parts(solvers):
    kept, shape = _candidates(solvers, WIRE_TIN)
    unchecked, _ = _candidates(solvers, replace(WIRE_TIN, object_parts=()))
    rim = -0.5 * fallback_prior_offset(CONFIG)
    assert np.count_nonzero(kept.prior < rim) < np.count_nonzero(unchecked.prior < rim)
    # Every kept pose, the rim grasps included, has the hand (open, half and fully closed)
    # clear of the wire's box; some rim grasps without the check did not.
    def touching(made):
        return candidates._fingers_reach_parts(
            solvers.hand, shape, made.T_base_palm[:, :3, :3], made.T_base_palm[:, None, :3, 3],
            np.ones((len(made), 1), dtype=bool), (WIRE_PART,))
    assert not touching(kept).any()
    assert touching(unchecked)[unchecked.prior < rim].any()
