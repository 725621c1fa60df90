"""The hand target's search: the reach test before IK, the memory of descents, and that neither
changes the answer."""

from dataclasses import replace

import numpy as np
import pytest

from ar601m_grasp.grasp.config import FingerSolverConfig, HandTargetConfig
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.reach import ArmReach
from ar601m_grasp.grasp.target import IkMemo, arm_reach, compute_hand_target
from ar601m_grasp.perception.handles import Handle
from ar601m_grasp.pipeline.config import TARGET_SEED_NEIGHBOURS
from ar601m_grasp.robot.ik import IkConfig, IkSolver
from ar601m_grasp.robot.workspace import BatchedForwardKinematics
from ar601m_grasp.scene import TABLE_TOP_Z_M

FINGERS = FingerSolverConfig()


def cylinder(center, axis, diameter, extent) -> Handle:
    return Handle(kind='cylinder', center=np.asarray(center, float),
                  axis=np.asarray(axis, float), radius=diameter / 2.0, extent=extent,
                  score=1.0, shells=None, cluster_id=0, num_points=100)


LADLE = cylinder((0.40, -0.25, TABLE_TOP_Z_M + 0.04), (0, 1, 0), 0.018, 0.20)
# On a shelf, as in test_hand_target (upright handles are reached ~0.13 m above the table).
SHELF_BOTTLE = cylinder((0.30, -0.30, 0.0), (0, 0, 1), 0.065, 0.14)


@pytest.fixture(scope='module')
def hand(robot_model):
    return HandKinematics.from_model(robot_model)


@pytest.fixture(scope='module')
def reach(robot_model):
    test = ArmReach.from_model(robot_model)
    assert test is not None, 'the shipped arm has a spherical shoulder and wrist'
    return test


def _poses(model, q):
    position, rotation = BatchedForwardKinematics(model)(q)
    T = np.tile(np.eye(4), (len(q), 1, 1))
    T[:, :3, :3], T[:, :3, 3] = rotation, position
    return T


def test_every_pose_the_arm_takes_passes(robot_model, reach):
    rng = np.random.default_rng(3)
    q = rng.uniform(robot_model.arm_lower, robot_model.arm_upper, size=(2000, robot_model.n_arm))
    assert reach.possible(_poses(robot_model, q)).all()


def _turned_at_random(T: np.ndarray, rng: np.random.Generator, *, min_angle: float
                      ) -> np.ndarray:
    """The poses T (N, 4, 4) each turned about a random axis by min_angle..pi [rad], in place
    (their positions kept)."""
    from scipy.spatial.transform import Rotation
    axes = rng.normal(size=(len(T), 3))
    angles = rng.uniform(min_angle, np.pi, size=len(T))
    T[:, :3, :3] = Rotation.from_rotvec(
        axes / np.linalg.norm(axes, axis=1, keepdims=True) * angles[:, None]).as_matrix() \
        @ T[:, :3, :3]
    return T


def test_poses_it_rejects_have_no_ik_solution(robot_model, reach):
    # Reachable positions with random orientations: the test rejects some, and IK with
    # restarts finds none of those.
    rng = np.random.default_rng(5)
    q = rng.uniform(robot_model.arm_lower, robot_model.arm_upper, size=(400, robot_model.n_arm))
    T = _turned_at_random(_poses(robot_model, q), rng, min_angle=0.5)
    possible = reach.possible(T)
    rejected = np.flatnonzero(~possible)
    assert 0.1 * len(T) < len(rejected) < len(T)
    ik = IkSolver(robot_model, config=IkConfig(max_attempts=30, time_budget=10.0))
    for i in rejected[:15]:
        assert not ik.solve(T[i], rng=np.random.default_rng(int(i))).success
    far = np.eye(4)
    far[:3, 3] = (1.5, -0.2, 0.0)
    assert not reach.possible(far[None])[0]


def test_the_swivel_test_passes_every_pose_the_arm_takes(robot_model, reach):
    # Within the joint limits, also moved by the IK's tolerances (0.1 mm, 1e-3 rad).
    assert reach.swivel is not None, 'the shipped arm has the frames the swivel test needs'
    rng = np.random.default_rng(11)
    q = rng.uniform(robot_model.arm_lower, robot_model.arm_upper, size=(600, robot_model.n_arm))
    T = _poses(robot_model, q)
    from scipy.spatial.transform import Rotation
    axes = rng.normal(size=(len(T), 3))
    turn = Rotation.from_rotvec(1e-3 * axes / np.linalg.norm(axes, axis=1, keepdims=True))
    moved = T.copy()
    moved[:, :3, :3] = turn.as_matrix() @ T[:, :3, :3]
    moved[:, :3, 3] += 1e-4 * rng.normal(size=(len(T), 3)) / np.sqrt(3.0)
    assert all(reach.swivel.possible(pose) for pose in T)
    assert all(reach.swivel.possible(pose) for pose in moved)


def test_the_swivel_test_rejects_poses_the_first_test_passes_and_ik_cannot_reach(
        robot_model, reach):
    # Reachable positions with random orientations that pass ArmReach.possible: the swivel
    # test rejects a good share of them, and IK with restarts reaches none of those.
    rng = np.random.default_rng(7)
    q = rng.uniform(robot_model.arm_lower, robot_model.arm_upper, size=(300, robot_model.n_arm))
    T = _turned_at_random(_poses(robot_model, q), rng, min_angle=0.3)
    first = np.flatnonzero(reach.possible(T))
    rejected = [i for i in first if not reach.swivel.possible(T[i])]
    assert 0.05 * len(first) < len(rejected) < len(first)
    ik = IkSolver(robot_model, config=IkConfig(max_attempts=30, time_budget=10.0))
    for i in rejected[:12]:
        assert not ik.solve(T[i], rng=np.random.default_rng(int(i))).success


def _arcs_hypot_on_every_row(threshold, grid, coefficients):
    """SwivelReach._arcs with hypot on every grid row (no screen before it)."""
    from ar601m_grasp.grasp.reach import _arc_samples

    a, b, c = (grid @ coefficients).T
    rho = np.hypot(b - a, c)
    near = np.flatnonzero(a + rho >= threshold)
    if not len(near):
        return None
    return _arc_samples(a[near], b[near], c[near], rho[near], threshold)


def test_the_swivel_arcs_screen_keeps_the_arcs(robot_model, reach, monkeypatch):
    # _arcs drops rows by a bound before hypot: every call's arcs must be those of hypot on
    # every row, on reachable poses and on turned ones (some rejected).
    from ar601m_grasp.grasp.reach import SwivelReach

    rng = np.random.default_rng(13)
    q = rng.uniform(robot_model.arm_lower, robot_model.arm_upper, size=(150, robot_model.n_arm))
    T = _poses(robot_model, q)
    T = np.concatenate([T, _turned_at_random(T, rng, min_angle=0.3)])
    inner = SwivelReach._arcs
    outcomes = []

    def compared(self, grid, coefficients):
        arcs = inner(self, grid, coefficients)
        expected = _arcs_hypot_on_every_row(self.threshold, grid, coefficients)
        assert (arcs is None) == (expected is None)
        if arcs is not None:
            np.testing.assert_array_equal(arcs, expected)
        outcomes.append(arcs is None)
        return arcs
    monkeypatch.setattr(SwivelReach, '_arcs', compared)
    for pose in T:
        reach.swivel.possible(pose)
    assert any(outcomes) and not all(outcomes)  # both kinds of answers compared


def test_the_memory_descends_each_pair_once(robot_model):
    ik = IkSolver(robot_model)
    memo = IkMemo(ik)
    rng = np.random.default_rng(1)
    q = rng.uniform(robot_model.arm_lower, robot_model.arm_upper)
    T = _poses(robot_model, q[None])[0]
    seed = np.clip(q + 0.2, robot_model.arm_lower, robot_model.arm_upper)
    first = memo.descend(T, seed)
    again = memo.descend(T.copy(), seed.copy())
    assert memo.descents == 1 and again is first
    direct = ik.descend(T, seed)
    assert direct.success == first.success
    assert np.array_equal(direct.q, first.q)
    memo.descend(T, seed + 0.01)
    assert memo.descents == 2


@pytest.mark.parametrize('handle', [LADLE, SHELF_BOTTLE], ids=['ladle', 'bottle'])
def test_the_reach_test_and_the_memory_keep_the_answer(hand, handle, monkeypatch):
    # The pipeline's seeds, every candidate near a sampled pose checked (no stop at the first
    # few reachable ones), so that the reach test's drops would show.
    config = replace(HandTargetConfig(), seed_neighbours=TARGET_SEED_NEIGHBOURS,
                     max_reachable=0, max_ik_checks=0, check_fingers=False)
    q = np.clip(np.array([0.6, 0.0, 0.0, 1.2, 0.0, 0.0, 0.0]), hand.model.arm_lower,
                hand.model.arm_upper)
    memo = IkMemo(IkSolver(hand.model, config=config.ik_config()))
    fast = compute_hand_target(hand, handle, q, config=config, finger_config=FINGERS,
                               ik_memo=memo)
    made = memo.descents
    # The same call again descends nothing new, and gives the same candidates.
    again = compute_hand_target(hand, handle, q, config=config, finger_config=FINGERS,
                                ik_memo=memo)
    assert memo.descents == made
    assert [c.reachable for c in again.candidates] == [c.reachable for c in fast.candidates]
    # Without the reach test (a model without the structure) and without memory: the same
    # reachable candidates in the same order, with the same solutions.
    assert arm_reach(hand) is not None
    monkeypatch.setattr('ar601m_grasp.grasp.target.arm_reach', lambda hand: None)
    slow = compute_hand_target(hand, handle, q, config=config, finger_config=FINGERS)
    reachable_fast = [c for c in fast.candidates if c.reachable]
    reachable_slow = [c for c in slow.candidates if c.reachable]
    assert reachable_fast, 'the case must have reachable candidates'
    assert len(reachable_fast) == len(reachable_slow)
    for a, b in zip(reachable_fast, reachable_slow):
        assert np.array_equal(a.T_base_palm, b.T_base_palm)
        assert np.array_equal(a.q_target, b.q_target)
    assert len(fast.candidates) < len(slow.candidates)


# A soda can's handle as detected at raw draw 200 (0.347, -0.313): a short upright cylinder.
SODA_CAN = Handle(kind='cylinder', center=np.array([0.347, -0.313, -0.060]),
                  axis=np.array([0.0, 0.0, 1.0]), radius=0.0333, extent=0.033, score=1.0,
                  shells=None, cluster_id=0, num_points=485, object_span=(-0.0586, 0.0488))


@pytest.fixture(scope='module')
def solvers():
    from ar601m_grasp.pipeline.solvers import LocalSolvers

    return LocalSolvers()


def test_a_shorter_pregrasp_is_tried_when_no_pose_reaches_the_full_one(solvers):
    from ar601m_grasp.errors import InvalidInputError, UnreachableError
    from ar601m_grasp.pipeline.config import PREGRASP_DISTANCE_M
    from ar601m_grasp.pipeline.target import checked_hand_target

    q = np.zeros(solvers.model.n_arm)
    kwargs = dict(configs=solvers.target_configs, finger_config=solvers.finger_config,
                  scene_for=lambda shape: solvers.planner_for(shape).scene)
    # Without the object's span, so without the rim grasps (grasp.candidates.rim_family: with
    # them this can has a pose with the full pre-grasp, its pre-grasp straight above).
    can = replace(SODA_CAN, object_span=None)
    with pytest.raises(UnreachableError, match=f'pre-grasp {PREGRASP_DISTANCE_M} m back'):
        checked_hand_target(solvers.hand, can, q, **kwargs)
    assert checked_hand_target(solvers.hand, SODA_CAN, q, **kwargs).best.reachable
    short = 0.05
    target = checked_hand_target(solvers.hand, can, q, fallback_pregrasp_distance=short, **kwargs)
    best = target.best
    assert best.reachable
    back = np.asarray(best.T_base_palm)[:3, 3] - np.asarray(best.T_base_pregrasp)[:3, 3]
    assert np.isclose(np.linalg.norm(back), short)
    with pytest.raises(InvalidInputError, match='fallback_pregrasp_distance'):
        checked_hand_target(solvers.hand, can, q, fallback_pregrasp_distance=-0.01, **kwargs)


# The ladle's handle as detected at tuning raw draw 201 (the ladle at (0.316, -0.105), yaw
# 303 deg): lying, its centre at x 0.40 m, 0.20 m of the 0.26 m handle seen.
FAR_LADLE = Handle(kind='cylinder', center=np.array([0.404, -0.242, -0.090]),
                   axis=np.array([0.54, -0.84, -0.04]) / np.linalg.norm([0.54, -0.84, -0.04]),
                   radius=0.0096, extent=0.201, score=1.0, shells=None, cluster_id=0,
                   num_points=400, object_span=(-0.203, 0.129))


def test_a_far_lying_handle_is_reached_by_the_wrap_from_above_as_a_last_resort(solvers):
    from ar601m_grasp.errors import UnreachableError
    from ar601m_grasp.pipeline.config import FALLBACK_PREGRASP_DISTANCE_M
    from ar601m_grasp.pipeline.target import LYING_FALLBACK_TILTS, checked_hand_target

    q = np.zeros(solvers.model.n_arm)
    kwargs = dict(configs=solvers.target_configs, finger_config=solvers.finger_config,
                  scene_for=lambda shape: solvers.planner_for(shape).scene,
                  fallback_pregrasp_distance=FALLBACK_PREGRASP_DISTANCE_M)
    # The usual tries (tilts 1-0.5, pre-grasps back along the palm normal) reach no pose...
    with pytest.raises(UnreachableError, match='no palm orientation reaches'):
        checked_hand_target(solvers.hand, FAR_LADLE, q, lying_last_resort=False, **kwargs)
    # ... the last resort does, with what it adds: a lower tilt or the hand coming straight
    # down.
    target = checked_hand_target(solvers.hand, FAR_LADLE, q, **kwargs)
    best = target.best
    assert best.reachable
    assert best.tilt < min(solvers.target_configs[0].lying_tilt_fractions) or \
        np.allclose(best.approach, [0.0, 0.0, -1.0])
    assert best.tilt in LYING_FALLBACK_TILTS
    # B on the handle's axis, within the handle.
    offset = np.asarray(best.grasp_point) - FAR_LADLE.center
    along = float(offset @ FAR_LADLE.axis)
    assert np.linalg.norm(offset - along * FAR_LADLE.axis) < 1e-9
    assert abs(along) <= 0.5 * FAR_LADLE.extent

