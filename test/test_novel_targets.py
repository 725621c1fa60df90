"""Palm poses for the novel objects whose 'target' failed on tuning raw draws (issue 16): the
jar's shallow rim grasp (grasp.candidates RIM_SHALLOW_DEPTHS).

The handles are the detector's at tuning raw draws (bench seeds 200-209).
"""

import numpy as np
import pytest

from ar601m_grasp.errors import UnreachableError
from ar601m_grasp.grasp import candidates
from ar601m_grasp.grasp.candidates import RIM_SHALLOW_DEPTHS, fallback_prior_offset
from ar601m_grasp.perception.handles import Handle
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
