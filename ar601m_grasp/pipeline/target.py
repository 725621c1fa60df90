"""The hand target as the pipeline and the hand_target node compute it: collision-checked,
with a narrower preshape tried when the first finds no pose."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from ar601m_grasp.errors import InvalidInputError, UnreachableError
from ar601m_grasp.grasp.config import FingerSolverConfig, HandTargetConfig
from ar601m_grasp.grasp.fingers import preshape
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.seeds import SeedTable
from ar601m_grasp.grasp.surfaces import HandleLike, surface_from_handle
from ar601m_grasp.grasp.target import (
    ArmValidity,
    HandTarget,
    IkMemo,
    arm_reach,
    compute_hand_target,
)
from ar601m_grasp.planning.config import CollisionTableConfig, SceneConfig
from ar601m_grasp.planning.geometry import scene_object_from_handle, table_top
from ar601m_grasp.planning.scene import CollisionMode, PlanningScene
from ar601m_grasp.robot.ik import IkConfig, IkSolver
from ar601m_grasp.scene import is_upright

# A lying round handle for which no config finds a pose is tried once more with each of them,
# with a lower tilt as well and its leaning palms also approached straight down
# (grasp.candidates): far out (the ladle's handle at x 0.40-0.50 m) only such poses reach.
# Not tilt 0 (the 'wrap', how the reachable region takes a lying handle): measured on tuning
# raw draws 201, 207, 209, 213 (the ladle, no pose without this), with tilt 0 allowed it was
# taken at 4 of 4, and at 2 the ladle rolled about its handle in the close (18-22 deg) and
# swung down in the hold (lifted 0.084 and 0.096 m for the palm's 0.13); with tilts down to
# 0.25, 4 of 4 lifted >= 0.133 m and held, slip 7-15 mm.
LYING_FALLBACK_TILTS = (1.0, 0.75, 0.5, 0.25)
# The last resort's table check keeps the hand's bounding spheres this far above the table
# [m]: the planner's table padding (planning SceneConfig.padding, 0.01 m) plus 1 mm, not the
# usual 5 mm more (pipeline.config.TARGET_TABLE_CLEARANCE_M). Measured on tuning raw draw 208
# (the ladle's handle centre at x 0.50 m): the only palms the arm reaches there lean 30 deg
# over the handle towards the body, as the region's own grasp, and their spheres come 11.8-14.6
# mm above the table; the spheres bound the hand's capsules, and the planner checks those.
LYING_FALLBACK_TABLE_CLEARANCE_M = 0.011


def checked_hand_target(hand: HandKinematics, handle: HandleLike, q_arm: np.ndarray, *,
                        configs: Sequence[HandTargetConfig], finger_config: FingerSolverConfig,
                        scene_for: Callable[[np.ndarray], PlanningScene],
                        fallback_pregrasp_distance: float | None = None,
                        lying_last_resort: bool = True) -> HandTarget:
    """compute_hand_target with the first of ``configs`` that finds a pose, its IK solutions
    checked in ``scene_for(preshape)`` (the planner's scene with the hand in that config's
    preshape (5,) [rad]) with the handle as the object.

    ``fallback_pregrasp_distance`` [m]: when no config finds a pose, each is tried again with
    its pre-grasp this far back along the approach (where that is shorter than its own). Measured
    on the soda can (raw draws 200 and 201): IK reached the palm targets but no pre-grasp
    0.12 m back (the wrist's yaw and the forearm's roll at their limits); 0.04-0.06 m back
    was reached, and with 0.05 m both trials lifted and held the can.

    ``lying_last_resort``: a lying round handle for which no config (nor shorter pre-grasp)
    finds a pose is tried again with each, tilts down to 0.25 (LYING_FALLBACK_TILTS), its
    leaning palms also approached straight down (``pregrasp_above``); where that finds nothing
    either, the same with the hand allowed nearer the table
    (LYING_FALLBACK_TABLE_CLEARANCE_M).

    Raises:
        UnreachableError: no config finds a pose (the message gives each one's reason).
        InvalidInputError: a bad handle (HandleTooLargeError / HandleTooSmallError too).
    """
    surface = surface_from_handle(handle, taper_threshold=finger_config.taper_threshold)
    failures = []
    # The configs' candidates are mostly the same palm poses from the same seed tables: a
    # descent made for one is not made again for the next (only its collision verdicts are).
    memos: dict[IkConfig, IkMemo] = {}
    # The shorter pre-grasp's and the last resort's tries repeat the configs' preshapes: one
    # scene and one set of remembered verdicts per preshape.
    validities: dict[tuple[float, ...], ArmValidity] = {}
    if fallback_pregrasp_distance is not None and not 0.0 <= fallback_pregrasp_distance:
        raise InvalidInputError(f'fallback_pregrasp_distance must be >= 0 m (or None: no '
                                f'second try), got {fallback_pregrasp_distance}')
    shorter = [] if fallback_pregrasp_distance is None else [
        replace(config, pregrasp_distance=fallback_pregrasp_distance) for config in configs
        if fallback_pregrasp_distance < config.pregrasp_distance]
    tries = [(config, False) for config in [*configs, *shorter]]
    lying = handle.kind == 'cylinder' and not is_upright(np.asarray(handle.axis))
    if lying_last_resort and lying:
        last = [replace(config, lying_tilt_fractions=LYING_FALLBACK_TILTS)
                for config in [*configs, *shorter]]
        # The hand nearer the table only where the last resort found nothing: allowed in the
        # last resort itself, it was taken at draws that had a pose without it and held the
        # ladle less well (graspable poses 0-9: 9 of 10 lifted before, 4 of 10 with).
        tries += [(config, True) for config in last] + [
            (replace(config, table_clearance=LYING_FALLBACK_TABLE_CLEARANCE_M), True)
            for config in last if LYING_FALLBACK_TABLE_CLEARANCE_M < config.table_clearance]
    for config, above in tries:
        shape = preshape(hand, surface.pinch_diameter, clearance=config.preshape_clearance,
                         config=finger_config)
        key = tuple(np.asarray(shape, dtype=float).tolist())
        if key not in validities:
            validities[key] = _scene_validity(handle, shape, scene_for)
        validity = validities[key]
        try:
            ik_config = config.ik_config()
            if ik_config not in memos:
                memos[ik_config] = IkMemo(IkSolver(hand.model, config=ik_config))
            memo = memos[ik_config]
            return compute_hand_target(hand, handle, q_arm, config=config,
                                       finger_config=finger_config, validity=validity,
                                       seeds=collision_free_seed_table(hand, config),
                                       ik=memo.ik, ik_memo=memo, pregrasp_above=above)
        except UnreachableError as exc:
            last_resort = (f', tilts down to {min(LYING_FALLBACK_TILTS)}, also from straight '
                           f'above, the hand {config.table_clearance} m above the table'
                           ) if above else ''
            failures.append(f'(preshape clearance {config.preshape_clearance} m, pre-grasp '
                            f'{config.pregrasp_distance} m back{last_resort}) {exc}')
    raise UnreachableError('; '.join(failures))


def _scene_validity(handle: HandleLike, shape: np.ndarray,
                    scene_for: Callable[[np.ndarray], PlanningScene]) -> ArmValidity:
    """The IK checks' collision tests in ``scene_for(shape)`` with the handle as the object,
    the scene built on the first test: where the reach test leaves no candidate (the ladle's
    wide preshape, every time) no scene, and no planner for that shape, is built (~3 ms).
    The pre-grasp test remembers its verdicts: it screens the seed-table samples, and
    neighbouring candidates share their nearest samples (the cup: ~140 tests a target).
    """
    tests: list[ArmValidity] = []
    verdicts: dict[tuple[float, ...], bool] = {}

    def pregrasp(q: Sequence[float]) -> bool:
        key = tuple(q)
        verdict = verdicts.get(key)
        if verdict is None:
            verdict = verdicts[key] = built().pregrasp(q)
        return verdict

    def built() -> ArmValidity:
        if not tests:
            scene = scene_for(shape)
            scene = scene.with_object(scene_object_from_handle(handle,
                                                               floor=table_top(scene.config)))
            tests.append(ArmValidity(grasp=scene.state_checker(CollisionMode.APPROACH),
                                     pregrasp=scene.state_checker(CollisionMode.TRANSIT)))
        return tests[0]

    return ArmValidity(grasp=lambda q: built().grasp(q), pregrasp=pregrasp)


def collision_free_seed_table(hand: HandKinematics, config: HandTargetConfig) -> SeedTable:
    """The IK seed table of ``config`` without the samples whose arm goes through the robot's
    own torso or head (the planner's geometry, open hand, no table), built once per hand.

    Near the body's midline most of a pose's nearest samples put the elbow into the torso, and
    a descent from them ends there: with the full table the cup at y > -0.07 m had no
    collision-free IK solution from its 4 nearest samples, while 64 found one (measured).
    """
    key = ('collision-free seeds', config.seed_samples, config.seed_rotation_scale,
           config.seed_rng)

    def build() -> SeedTable:
        scene = PlanningScene(hand.model, SceneConfig(table=CollisionTableConfig(enabled=False)))
        return SeedTable.build(hand.model, samples=config.seed_samples,
                               rotation_scale=config.seed_rotation_scale, seed=config.seed_rng,
                               keep=scene.state_checker(CollisionMode.TRANSIT))
    return hand.cached(key, build)


def prepare_hand_target(hand: HandKinematics, configs: Sequence[HandTargetConfig]) -> None:
    """Build the hand's per-hand constants of ``checked_hand_target`` now (the collision-free
    seed tables, ~0.5 s CPU, and the reach tests, ~20 ms), not on the first request: in a
    bench worker that first trial's 'target' took 750 ms of its 815 ms cloud to trajectory
    (raw draws, seed 200), the slowest of 45 planned trials."""
    for config in configs:
        collision_free_seed_table(hand, config)
    arm_reach(hand)
