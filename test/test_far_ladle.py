"""The ladle far out: the last resort lets the hand nearer the table, where the only palms the
arm reaches lean over the handle (pipeline.target.LYING_FALLBACK_TABLE_CLEARANCE_M)."""

from __future__ import annotations

import numpy as np
import pytest

from ar601m_grasp.errors import UnreachableError
from ar601m_grasp.perception.handles import Handle, ObjectPart
from ar601m_grasp.pipeline import target as target_module
from ar601m_grasp.pipeline.config import FALLBACK_PREGRASP_DISTANCE_M
from ar601m_grasp.pipeline.solvers import LocalSolvers
from ar601m_grasp.pipeline.target import LYING_FALLBACK_TABLE_CLEARANCE_M, checked_hand_target

# The ladle's handle as detected at tuning raw draw 208 (the ladle at (0.500, -0.324), yaw
# 91 deg): lying along -y, its centre at x 0.50 m, 0.20 m of the 0.26 m handle seen; and the
# box around its bowl.
AXIS = np.array([0.023220, -0.998647, 0.046535])
BOWL = ObjectPart(center=np.array([0.499915, -0.323688, -0.103592]),
                  rotation=np.array([[0.023220, 0.999730, -0.001082],
                                     [-0.998647, 0.023245, 0.046522],
                                     [0.046535, 0.0, 0.998917]]),
                  size=np.array([0.076622, 0.084073, 0.033918]))
FARTHEST_LADLE = Handle(kind='cylinder', center=np.array([0.496171, -0.163173, -0.089390]),
                        axis=AXIS / np.linalg.norm(AXIS), radius=0.009506, extent=0.199176,
                        score=1.0, shells=None, cluster_id=0, num_points=400,
                        object_span=(-0.133969, 0.200523), object_parts=(BOWL,))


@pytest.fixture(scope='module')
def solvers(robot_model):
    return LocalSolvers(robot_model)


def _target(solvers: LocalSolvers):
    model = solvers.model
    q_home = np.clip(np.zeros(model.n_arm), model.arm_lower, model.arm_upper)  # sim.world's
    return checked_hand_target(solvers.hand, FARTHEST_LADLE, q_home,
                               configs=solvers.target_configs,
                               finger_config=solvers.finger_config,
                               scene_for=lambda shape: solvers.planner_for(shape).scene,
                               fallback_pregrasp_distance=FALLBACK_PREGRASP_DISTANCE_M)


def test_the_farthest_ladle_is_reached_only_with_the_hand_nearer_the_table(solvers,
                                                                           monkeypatch):
    usual = solvers.target_configs[0].table_clearance
    assert LYING_FALLBACK_TABLE_CLEARANCE_M < usual
    # With the usual clearance even the last resort finds no pose there ...
    monkeypatch.setattr(target_module, 'LYING_FALLBACK_TABLE_CLEARANCE_M', usual)
    with pytest.raises(UnreachableError, match='also from straight above'):
        _target(solvers)
    monkeypatch.undo()
    # ... with the last resort's own it does: a reachable pose whose preshaped hand keeps its
    # bounding spheres at least that far above the table, at the target and the pre-grasp.
    target = _target(solvers)
    best = target.best
    assert best.reachable
    points, radii = solvers.hand.hull(np.asarray(target.preshape_active))
    table = solvers.target_configs[0].table_height
    for T in (np.asarray(best.T_base_palm), np.asarray(best.T_base_pregrasp)):
        lowest = float(np.min((points @ T[:3, :3].T)[:, 2] + T[2, 3] - radii))
        assert lowest >= table + LYING_FALLBACK_TABLE_CLEARANCE_M - 1e-9
    # B on the handle's axis, within the handle.
    offset = np.asarray(best.grasp_point) - FARTHEST_LADLE.center
    axis = FARTHEST_LADLE.axis
    along = float(offset @ axis)
    assert np.linalg.norm(offset - along * axis) < 1e-9
    assert abs(along) <= 0.5 * FARTHEST_LADLE.extent
