"""The hand target: where the palm goes so that the open hand's thumb-index midpoint B lands
on the handle's centre A, and the pre-grasp pose before it, IK-checked and ranked.

The paper (Khusnutdinov et al., 2019) translates the hand: C, D = the open thumb and index
tips, B = their midpoint, displacement = A - B, target = current hand position + displacement.
``paper_displacement`` computes exactly that. The orientations and grasp points we add are
in ``ar601m_grasp.grasp.candidates``; here they are checked with IK for the target and the
pre-grasp (backed off along the approach) until enough are reachable, in the order of their
distance to the nearest sampled arm pose of the seed table (which also gives the IK its
start, with the current configuration as the second) less a weight times the prior; those
far from every sample are not tried. The reachable ones are ranked by prior plus joint-limit
margin, and (``check_fingers``) the first whose fingers close in force closure goes first:
the issue's "ranked by reachability and by expected quality".
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ar601m_grasp.arrays import frozen_array as _frozen
from ar601m_grasp.errors import UnreachableError, check_finite
from ar601m_grasp.grasp.candidates import (
    CandidateSet,
    TargetCandidate,
    balance_shift,
    candidate_orientations,
)
from ar601m_grasp.grasp.config import FingerSolverConfig, HandTargetConfig
from ar601m_grasp.grasp.fingers import FingerSolution, preshape, solve_fingers, solve_pinch
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.reach import ArmReach, SwivelReach
from ar601m_grasp.grasp.seeds import SeedTable
from ar601m_grasp.grasp.surfaces import HandleLike, Surface, standing_on, surface_from_handle
from ar601m_grasp.robot.ik import IkResult, IkSolver
from ar601m_grasp.robot.model import RobotModel

_MAX_MARGIN = 0.5  # a joint in the middle of its range is half its range from either limit
# The swivel test of a target and pre-grasp costs about two failed descents (~1.2 ms against
# ~0.5 ms each): it is run only where at least this many descents are still to come.
_SWIVEL_WORTH_DESCENTS = 2


@dataclass(frozen=True)
class ArmValidity:
    """Collision tests of arm configurations (n_arm,) [rad] for the target's IK checks (from
    the planning scene; grasp knows no geometry of its own): ``grasp`` at the palm target
    (the fingers may touch the object) and ``pregrasp`` at the pre-grasp (nothing may)."""

    grasp: Callable[[Sequence[float]], bool]
    pregrasp: Callable[[Sequence[float]], bool]


@dataclass(frozen=True, eq=False)
class HandTarget:
    """The hand target for one handle.

    Attributes:
        best: the best reachable candidate; candidates: the IK-checked ones, best first.
        A: (3,) handle centre [m]; B_current: (3,) midpoint of the open thumb and index tips
            at the current arm configuration [m]; displacement: (3,) A - B_current [m].
        T_base_paper: (4, 4) the paper's target: the current palm pose moved by the
            displacement (orientation unchanged).
        preshape_active: (n_fingers,) active finger angles to approach with [rad].
        fingers: the finger solution at the best pose (None unless config.check_fingers).
        considered: candidate orientations generated; dropped: how many the direction and
            table filters removed; message: a summary.
    """

    best: TargetCandidate
    candidates: tuple[TargetCandidate, ...]
    A: np.ndarray
    B_current: np.ndarray
    displacement: np.ndarray
    T_base_paper: np.ndarray
    preshape_active: np.ndarray
    fingers: FingerSolution | None
    considered: int
    dropped: int
    message: str


def paper_displacement(hand: HandKinematics, q_arm: np.ndarray, A: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's step: (displacement A - B (3,), B (3,), target (4, 4)) at arm config q_arm.

    B is the midpoint of the thumb and index tips with the hand open (by FK); the target is
    the current palm pose translated by the displacement.
    """
    T_current = hand.model.forward_kinematics(q_arm)
    B = T_current[:3, :3] @ hand.B_palm + T_current[:3, 3]
    displacement = check_finite('A', A, shape=(3,)) - B
    T_paper = T_current.copy()
    T_paper[:3, 3] += displacement
    return displacement, B, T_paper


def compute_hand_target(hand: HandKinematics, handle: HandleLike, q_current: np.ndarray, *,
                        config: HandTargetConfig, finger_config: FingerSolverConfig,
                        ik: IkSolver | None = None, seeds: SeedTable | None = None,
                        validity: ArmValidity | None = None,
                        ik_memo: IkMemo | None = None,
                        pregrasp_above: bool = False) -> HandTarget:
    """Candidate palm poses for a handle, IK-checked and ranked; the best one first.

    Args:
        hand: the hand's kinematics; handle: the handle in the base frame.
        q_current: (n_arm,) current arm configuration [rad] (the paper's "current hand
            position").
        config, finger_config: parameters (the pinch at S = d sets the orientation).
        ik: an IK solver for the palm frame (default: one with config.ik_config()).
        seeds: the IK seed table (default: ``seed_table(hand, config)``, cached on the hand).
        validity: if given, a candidate is reachable only with collision-free IK solutions
            of its target and pre-grasp (each seed is tried until one is); else IK alone.
        ik_memo: descents already made, with its solver (then ``ik`` is not used): shared by
            calls for one handle with the same IK settings (another preshape's candidates
            are the same palm poses, their descents from the same seeds the same; only the
            collision verdicts differ).
        pregrasp_above: a lying round handle's leaning palms are also approached straight
            down (``candidate_orientations``).
    Raises:
        InvalidInputError: a bad handle or configuration (HandleTooLargeError /
            HandleTooSmallError if the pinch cannot take the diameter).
        UnreachableError: the handle lies beyond the arm's reach, every orientation is
            filtered out, or no candidate is reachable (the message says which).
    """
    model = hand.model
    q = check_finite('q_current', q_current, shape=(model.n_arm,))
    surface = surface_from_handle(handle, taper_threshold=finger_config.taper_threshold)
    A = surface.center
    distance = float(np.linalg.norm(A - hand.shoulder_base))
    if distance > hand.reach + config.workspace_margin:
        raise UnreachableError(
            f'handle centre {np.round(A, 3).tolist()} is {distance:.3f} m from the shoulder '
            f'{np.round(hand.shoulder_base, 3).tolist()}: outside the workspace, the arm '
            f'reaches at most {hand.reach:.3f} m')
    pinch = solve_pinch(hand, surface.pinch_diameter, config=finger_config)
    displacement, B, T_paper = paper_displacement(hand, q, A)
    shape = preshape(hand, surface.pinch_diameter, clearance=config.preshape_clearance,
                     config=finger_config)
    candidates, considered = candidate_orientations(hand, surface, pinch, config=config,
                                                    finger_config=finger_config,
                                                    approach_shape=shape,
                                                    axial_centre=balance_shift(handle, config),
                                                    object_span=getattr(handle, 'object_span',
                                                                        None),
                                                    pregrasp_above=pregrasp_above,
                                                    object_parts=getattr(handle, 'object_parts',
                                                                         ()))
    if not candidates:
        raise UnreachableError(
            f'all {considered} palm orientations for the handle at {np.round(A, 3).tolist()} '
            'approach from below, from beyond the object or put the hand into the table '
            f'(table top z = {config.table_height} m)')
    table = seeds or seed_table(hand, config)
    # Poses no arm configuration reaches are dropped before IK (about half of those IK used
    # to fail on, each after one to five descents) and before the seed query; the test never
    # drops a reachable one. A candidate is reachable only with its pre-grasp too, so that is
    # tested as well (on the juice box of bench seed 2, 44 of 154 unreachable candidates, 353
    # of 997 descents).
    reach = arm_reach(hand)
    possible = (np.arange(len(candidates)) if reach is None
                else np.flatnonzero(reach.possible(candidates.T_base_palm)
                                    & reach.possible(candidates.pregrasp_poses())))
    seed_distance = np.full(len(candidates), np.inf)
    seeds_q = np.zeros((len(candidates), config.seed_neighbours, model.n_arm))
    if len(possible):
        seed_distance[possible], seeds_q[possible] = table.nearest_many(
            candidates.T_base_palm[possible], k=config.seed_neighbours)
    near = np.flatnonzero(seed_distance <= config.seed_gate)
    memo = ik_memo if ik_memo is not None else IkMemo(
        ik or IkSolver(model, config=config.ik_config()))
    order = near[np.argsort(seed_distance[near]
                            - config.seed_prior_weight * candidates.prior[near], kind='stable')]
    swivel = None if reach is None else reach.swivel
    checked, reachable = _check_candidates(candidates, order, seeds_q, q, memo, config, model,
                                           validity, swivel)
    if not reachable and config.retry_seed_neighbours > config.seed_neighbours and len(order):
        # The second pass: the further samples only (and no current configuration again);
        # queried only now, for the candidates of the first: the first pass mostly succeeds,
        # and the wider query costs ~5 ms more for 400 candidates.
        further = np.zeros((len(candidates), config.retry_seed_neighbours - config.seed_neighbours,
                            model.n_arm))
        further[order] = table.nearest_many(candidates.T_base_palm[order],
                                            k=config.retry_seed_neighbours)[1][
                                                :, config.seed_neighbours:]
        checked, reachable = _check_candidates(candidates, order, further, None, memo, config,
                                               model, validity, swivel)
    checked.sort(key=lambda c: (not c.reachable, -c.score))
    summary = (f'{reachable} of {len(checked)} IK-checked candidates reachable '
               f'({considered} orientations, {considered - len(candidates)} filtered out by '
               f'direction, table or fit, {len(candidates) - len(possible)} beyond the '
               f'reach of the arm, {len(possible) - len(near)} far from every sampled arm pose)')
    if not reachable:
        raise UnreachableError(f'no palm orientation reaches the handle at '
                               f'{np.round(A, 3).tolist()}: {summary}')
    fingers = None
    if config.check_fingers:
        whole = standing_on(surface, config.table_height, getattr(handle, 'object_span', None))
        checked, fingers = _rank_by_fingers(hand, whole, checked, finger_config)
    best = checked[0]
    verdict = '' if fingers is None else (
        f', fingers {"" if fingers.force_closure else "NOT "}force closure (epsilon '
        f'{fingers.epsilon:.3g})')
    return HandTarget(best=best, candidates=tuple(checked), A=_frozen(A), B_current=_frozen(B),
                      displacement=_frozen(displacement), T_base_paper=_frozen(T_paper),
                      preshape_active=_frozen(shape), fingers=fingers, considered=considered,
                      dropped=considered - len(candidates),
                      message=f'best: tilt {best.tilt:.2f}, approach '
                              f'{np.round(best.approach, 3).tolist()}, shift '
                              f'{best.axial_shift:.3f} m, score {best.score:.3f}{verdict}; '
                              f'{summary}')


def _check_candidates(candidates: CandidateSet, order: np.ndarray, seeds_q: np.ndarray,
                      q_current: np.ndarray | None, ik: IkMemo, config: HandTargetConfig,
                      model: RobotModel, validity: ArmValidity | None,
                      swivel: SwivelReach | None = None
                      ) -> tuple[list[TargetCandidate], int]:
    """IK-check candidates in ``order`` from their seeds (N, k, n_arm) [rad] and then
    q_current (if given), until config.max_reachable are reachable or config.max_ik_checks
    were checked (``swivel``: see _check_ik). Returns the checked ones and how many are
    reachable."""
    checked: list[TargetCandidate] = []
    reachable = 0
    for i in order:
        if config.max_ik_checks and len(checked) >= config.max_ik_checks:
            break
        checked.append(_check_ik(candidates[int(i)], ik, seeds_q[i], q_current, config, model,
                                 validity, swivel))
        reachable += checked[-1].reachable
        if config.max_reachable and reachable >= config.max_reachable:
            break
    return checked, reachable


def _rank_by_fingers(hand: HandKinematics, surface: Surface,
                     checked: list[TargetCandidate], finger_config: FingerSolverConfig
                     ) -> tuple[list[TargetCandidate], FingerSolution | None]:
    """Close the fingers at the reachable candidates, best score first, until one grasp is
    force closure; that one goes first. Returns the candidates and the best's solution."""
    first: FingerSolution | None = None
    for index, candidate in enumerate(checked):
        if not candidate.reachable:
            break
        solution = solve_fingers(hand, surface, np.asarray(candidate.T_base_palm),
                                 config=finger_config)
        checked[index] = replace(candidate, force_closure=solution.force_closure,
                                 epsilon=solution.epsilon)
        first = first or solution
        if solution.force_closure:
            checked.insert(0, checked.pop(index))
            return checked, solution
    return checked, first


def default_palm_pose(hand: HandKinematics, handle: HandleLike | Surface, *,
                      config: HandTargetConfig, finger_config: FingerSolverConfig
                      ) -> np.ndarray:
    """(4, 4) the best-prior palm pose for a handle, without IK (for the finger solver when
    no target is given). Raises UnreachableError if every orientation is filtered out."""
    surface = handle if isinstance(handle, Surface) else surface_from_handle(
        handle, taper_threshold=finger_config.taper_threshold)
    pinch = solve_pinch(hand, surface.pinch_diameter, config=finger_config)
    candidates, considered = candidate_orientations(hand, surface, pinch, config=config,
                                                    finger_config=finger_config)
    if not candidates:
        raise UnreachableError(f'all {considered} palm orientations for the handle are '
                               'filtered out (from below, beyond the object or into the table)')
    return np.array(candidates[0].T_base_palm)


class IkMemo:
    """Bounded IK descents (``IkSolver.descend``) remembered by target pose and seed: a
    descent is a function of the two (no time budget, no randomness), so the same pair gives
    the same answer and need not be descended again."""

    def __init__(self, ik: IkSolver) -> None:
        self.ik = ik
        self.descents = 0
        self.swivel_tests = 0
        self._results: dict[tuple[bytes, bytes], IkResult] = {}
        self._impossible: dict[tuple[bytes, bytes], bool] = {}
        self._pose_possible: dict[bytes, bool] = {}

    def impossible(self, swivel: SwivelReach, T_target: np.ndarray, T_pregrasp: np.ndarray,
                   *, known_only: bool = False) -> bool:
        """True if the swivel test rejects the target or the pre-grasp (4, 4), remembered
        by the pair; ``known_only``: False unless that pair's verdict is remembered.

        Each pose's own verdict is remembered too: the shorter pre-grasp's try (and the last
        resort's) pairs the same palm targets with other pre-grasps, and on the ladle (bench
        seeds 1-3) their targets' tests were a third of the swivel time of a call."""
        key = (np.ascontiguousarray(T_target, dtype=np.float64).tobytes(),
               np.ascontiguousarray(T_pregrasp, dtype=np.float64).tobytes())
        verdict = self._impossible.get(key)
        if verdict is None:
            if known_only:
                return False
            verdict = self._impossible[key] = not (self._possible(swivel, key[0], T_target)
                                                   and self._possible(swivel, key[1],
                                                                      T_pregrasp))
        return verdict

    def _possible(self, swivel: SwivelReach, key: bytes, T: np.ndarray) -> bool:
        """``swivel.possible(T)``, remembered by the pose (its bytes, ``key``)."""
        verdict = self._pose_possible.get(key)
        if verdict is None:
            self.swivel_tests += 1
            verdict = self._pose_possible[key] = swivel.possible(T)
        return verdict

    def descend(self, T_target: np.ndarray, seed: np.ndarray) -> IkResult:
        """``ik.descend(T_target, seed)``, from memory when that pair was descended before."""
        key = (np.ascontiguousarray(T_target, dtype=np.float64).tobytes(),
               np.ascontiguousarray(seed, dtype=np.float64).tobytes())
        result = self._results.get(key)
        if result is None:
            result = self._results[key] = self.ik.descend(T_target, seed)
            self.descents += 1
        return result


def arm_reach(hand: HandKinematics) -> ArmReach | None:
    """The hand's arm reach test (``grasp.reach``), built once and cached on the hand."""
    return hand.cached('arm reach', lambda: ArmReach.from_model(hand.model))


def seed_table(hand: HandKinematics, config: HandTargetConfig) -> SeedTable:
    """The hand's IK seed table for these settings, built once and cached on the hand."""
    key = ('seeds', config.seed_samples, config.seed_rotation_scale, config.seed_rng)
    return hand.cached(key, lambda: SeedTable.build(
        hand.model, samples=config.seed_samples, rotation_scale=config.seed_rotation_scale,
        seed=config.seed_rng))


def _check_ik(candidate: TargetCandidate, ik: IkMemo, table_seeds: np.ndarray,
              q_current: np.ndarray | None, config: HandTargetConfig, model: RobotModel,
              validity: ArmValidity | None, swivel: SwivelReach | None = None
              ) -> TargetCandidate:
    """The candidate with its IK verdict: one bounded descent to the target from each of the
    seed table's samples (k, n_arm) in turn and then from q_current (if given), then one
    to the pre-grasp from the target's solution, until both solve (and, with ``validity``,
    are collision-free).

    Bounded by iterations, not by time, so the answer does not depend on the machine's load:
    IkSolver.solve restarts from random seeds until a time budget runs out, and a loaded
    machine made reachable poses fail there. From the seed table's nearest sample or the
    current configuration, one descent each found every pose that 50 ms of restarts found
    (86 of 86 on 30 random handles, measured), at ~0.3 ms (success) to ~0.7 ms (failure).

    ``swivel``: where a descent to the target fails, the swivel test of its target and
    pre-grasp (~0.6 ms each, remembered by ``ik``) says whether any descent can succeed;
    where none can, the rest are not made (the same verdict: no solution). Tested only after
    a failure and where _SWIVEL_WORTH_DESCENTS more are to come, so that candidates reached
    at once pay nothing for it. Measured on the bench's
    paper objects: it rejects 60 of the 80 unreachable juice-box candidates (seed 2) that IK
    with 40 restarts finds no solution for, 62 of 64 for the ladle (seed 2).
    """
    T_target = np.asarray(candidate.T_base_palm)
    T_pregrasp = np.asarray(candidate.T_base_pregrasp)
    if swivel is not None and ik.impossible(swivel, T_target, T_pregrasp, known_only=True):
        return replace(candidate, ik_checked=True)
    # A seed-table sample in collision mostly descends to a solution in collision: skip it (a
    # check costs ~20 us, a descent ~1 ms); the current configuration is always tried.
    seeds = [seed for seed in table_seeds
             if validity is None or validity.pregrasp(seed.tolist())]
    if q_current is not None:
        seeds.append(q_current)
    for index, seed in enumerate(seeds):
        target = ik.descend(T_target, seed)
        if not target.success and swivel is not None \
                and len(seeds) - index - 1 >= _SWIVEL_WORTH_DESCENTS \
                and ik.impossible(swivel, T_target, T_pregrasp):
            break
        if not target.success or (validity is not None and not validity.grasp(target.q.tolist())):
            continue
        pregrasp = ik.descend(T_pregrasp, target.q)
        if not pregrasp.success or (validity is not None
                                    and not validity.pregrasp(pregrasp.q.tolist())):
            continue
        q_target, q_pregrasp = target.q, pregrasp.q
        span = model.arm_upper - model.arm_lower
        margin = min(float(np.min(np.minimum(q - model.arm_lower, model.arm_upper - q) / span))
                     for q in (q_target, q_pregrasp))
        return replace(candidate, ik_checked=True, reachable=True, q_target=_frozen(q_target),
                       q_pregrasp=_frozen(q_pregrasp), joint_margin=margin,
                       score=candidate.prior + config.weight_margin * margin / _MAX_MARGIN)
    return replace(candidate, ik_checked=True)

