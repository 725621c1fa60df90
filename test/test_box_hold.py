"""A heavy box is pinched through its centre: the gravity torque about the pinch line ranks
box candidates (grasp.candidates.box_gravity_torque), and the paper's light boxes keep their
ranking."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ar601m_grasp.grasp import candidates as candidates_module
from ar601m_grasp.grasp.candidates import (
    BOX_FILL_DENSITY,
    PINCH_TWIST_HOLD_NM,
    STANDARD_GRAVITY,
    box_gravity_torque,
    box_torque_penalty,
    candidate_orientations,
    hand_point,
)
from ar601m_grasp.grasp.config import FingerSolverConfig, HandTargetConfig
from ar601m_grasp.grasp.fingers import solve_pinch
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.surfaces import surface_from_handle
from ar601m_grasp.perception.handles import Handle
from ar601m_grasp.pipeline.config import pipeline_target_config
from ar601m_grasp.scene import TABLE_TOP_Z_M

FINGERS = FingerSolverConfig()


def upright_box(size: tuple[float, float, float], x: float = 0.40, y: float = -0.15,
                yaw: float = 0.5) -> Handle:
    """A box standing on the table: size (long horizontal, short horizontal, height) [m]."""
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Handle(kind='box', center=np.array([x, y, TABLE_TOP_Z_M + 0.5 * size[2]]),
                  axis=np.array([0.0, 0.0, 1.0]), radius=0.5 * size[1], extent=size[2],
                  score=1.0, shells=None, cluster_id=0, num_points=100,
                  box_size=np.array(size), box_rotation=rotation)


LARGE_CARTON = upright_box((0.090, 0.060, 0.195))       # 1 l, 1.04 kg (docs/objects.md)
PAPER_BOXES = {'vitamin_box': upright_box((0.060, 0.035, 0.110)),   # shared OBJECTS.md
               'juice_box': upright_box((0.063, 0.040, 0.105))}


@pytest.fixture(scope='module')
def hand(robot_model):
    return HandKinematics.from_model(robot_model)


def _candidates(hand, handle: Handle, config: HandTargetConfig | None = None):
    surface = surface_from_handle(handle, taper_threshold=FINGERS.taper_threshold)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=FINGERS)
    config = config or pipeline_target_config()
    made, _ = candidate_orientations(hand, surface, pinch, config=config,
                                     finger_config=FINGERS)
    return surface, pinch, config, made


def _torques(hand, surface, pinch, config, made) -> np.ndarray:
    R = made.T_base_palm[:, :3, :3]
    return box_gravity_torque(hand, surface, pinch, R, made.grasp_point[:, None, :],
                              config)[:, 0]


def test_the_torque_is_the_weight_times_the_centres_distance_from_the_pinch_line(hand):
    surface, pinch, config, made = _candidates(hand, LARGE_CARTON)
    assert len(made) > 0
    torque = _torques(hand, surface, pinch, config, made)
    weight = BOX_FILL_DENSITY * STANDARD_GRAVITY * 0.090 * 0.060 * 0.195
    mid_palm = 0.5 * (pinch.thumb_tip + pinch.index_tip) - hand_point(hand, pinch, config)
    for k in range(len(made)):
        R = made.T_base_palm[k, :3, :3]
        mid = made.grasp_point[k] + R @ mid_palm
        line = R @ pinch.line_palm
        # The distance of a point from a line, as |r x u|.
        expected = weight * np.linalg.norm(np.cross(surface.center - mid, line))
        assert torque[k] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    # Sliding the grasp along the pinch line leaves the torque; moving it off the line by
    # 10 mm (from a pinch through the centre) costs the weight times 10 mm.
    R = made.T_base_palm[:1, :3, :3]
    line = R[0] @ pinch.line_palm
    through = surface.center - R[0] @ mid_palm
    off = np.cross(line, [0.0, 0.0, 1.0])
    off /= np.linalg.norm(off)
    points = np.array([[through, through + 0.03 * line, through + 0.01 * off]])
    moved = box_gravity_torque(hand, surface, pinch, R, points, config)[0]
    assert moved[0] == pytest.approx(0.0, abs=1e-12)
    assert moved[1] == pytest.approx(0.0, abs=1e-12)
    assert moved[2] == pytest.approx(weight * 0.01, rel=1e-9)


def test_a_heavy_box_ranks_pinches_through_its_centre_first(hand, monkeypatch):
    surface, pinch, config, ranked = _candidates(hand, LARGE_CARTON)
    monkeypatch.setattr(candidates_module, 'WEIGHT_BOX_TORQUE', 0.0)
    _, _, _, unranked = _candidates(hand, LARGE_CARTON)
    assert len(ranked) == len(unranked) > 0
    torque = _torques(hand, surface, pinch, config, ranked)
    torque_before = _torques(hand, surface, pinch, config, unranked)
    # The same poses, each prior lowered by the penalty of its torque.
    monkeypatch.undo()
    before = {tuple(np.round(T, 9).ravel()): p for T, p in zip(unranked.T_base_palm,
                                                                unranked.prior)}
    for T, prior, t in zip(ranked.T_base_palm, ranked.prior, torque):
        assert prior == pytest.approx(before[tuple(np.round(T, 9).ravel())]
                                      - float(box_torque_penalty(np.array(t))))
    # The 1 l carton's best pose without the torque pinches high above its centre; with it,
    # the best lies within the torque a pinch holds, and none of the first ten is worse.
    assert torque_before[0] > PINCH_TWIST_HOLD_NM
    assert torque[0] <= PINCH_TWIST_HOLD_NM
    assert np.max(torque[:10]) < torque_before[0]


@pytest.mark.parametrize('name', sorted(PAPER_BOXES))
def test_the_paper_boxes_keep_their_ranking(hand, name):
    surface, pinch, config, made = _candidates(hand, PAPER_BOXES[name])
    assert len(made) > 0
    torque = _torques(hand, surface, pinch, config, made)
    assert np.max(torque) <= PINCH_TWIST_HOLD_NM
    assert np.all(box_torque_penalty(torque) == 0.0)


def test_the_penalty_grows_only_beyond_what_a_pinch_holds():
    torque = np.array([0.0, PINCH_TWIST_HOLD_NM, PINCH_TWIST_HOLD_NM + 0.1, np.nan])
    penalty = box_torque_penalty(torque)
    assert penalty[0] == penalty[1] == 0.0
    assert penalty[2] == pytest.approx(0.1 * candidates_module.WEIGHT_BOX_TORQUE)
    assert np.isnan(penalty[3])


def test_a_box_of_the_default_config_is_ranked_as_well(hand):
    # HandTargetConfig's own defaults (the hand_target node's), not only the pipeline's.
    surface, pinch, config, made = _candidates(hand, LARGE_CARTON,
                                               replace(HandTargetConfig(), table_height=-10.0))
    torque = _torques(hand, surface, pinch, config, made)
    assert torque[0] <= PINCH_TWIST_HOLD_NM
