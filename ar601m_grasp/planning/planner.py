"""The arm planner: IK goals, RRTConnect to the pre-grasp, straight approach, lift, timing.

A plan has up to three segments, each from rest to rest:
  1. transit: RRTConnect (OMPL) from the start to the arm at the pre-grasp pose, shortcut;
     the hand open, the object padded (CollisionMode.TRANSIT);
  2. approach: the palm straight from the pre-grasp to the grasp pose (CollisionMode.APPROACH:
     the fingers may touch the object, the palm may not);
  3. lift: the palm up by ``lift_height`` (CollisionMode.LIFT: the object is taken to
     move with the hand, so it is not checked; the table, torso and arm still are): straight
     up, else another shape (cartesian.lift_path: up and back, a joint-space lift).
The grasp pose's IK is solved from several seeds (the start first, then random ones); from
each solution, nearest to the start first, the approach is traced backwards to the pre-grasp
and the lift forwards; the pre-grasp ends of the feasible ones become RRTConnect's goals.
Each segment's polyline becomes a cubic spline, which is checked densely (limits and
collisions); where it strays, a shape-preserving PCHIP interpolant replaces it, densified
until it is valid; the result is timed by TOPP-RA.

The trajectory stops at the pre-grasp and at the grasp: a caller closing the fingers splits
it at the grasp (``PlanResult.goal_q``, the end of the 'approach' segment).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ar601m_grasp.errors import (
    InvalidInputError,
    PlanningError,
    UnreachableError,
    check_finite,
    check_rigid,
)
from ar601m_grasp.planning.cartesian import cartesian_path, lift_path
from ar601m_grasp.planning.config import PlannerConfig, SceneConfig
from ar601m_grasp.planning.geometry import SceneObject
from ar601m_grasp.planning.rrt import JointSpacePlanner, checked_via_points
from ar601m_grasp.planning.scene import CollisionMode, PlanningScene
from ar601m_grasp.planning.timing import (
    SmoothPath,
    SplineKind,
    TrajectoryTimer,
)
from ar601m_grasp.robot.hand_frame import palm_normal, pinch_point
from ar601m_grasp.robot.ik import IkConfig, IkSolver
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.robot.trajectory import Trajectory

# A smoothed segment in collision is densified (a midpoint in every piece) at most this many
# times, 16 times the waypoints: the spline then hugs the collision-checked polyline.
MAX_DENSIFY = 4
# RRTConnect and the shortcutting test their edges at this many times the collision resolution
# first, then the path found at the resolution itself (rrt.JointSpacePlanner, lazy_coarsening):
# chosen on bench/planning.py's problems (seed 0), see docs/speed.md, third pass.
LAZY_EDGE_COARSENING = 2
# Via points of the transit (rrt.JointSpacePlanner, via_points), tried in this order before
# RRTConnect: the AR-601M's arm starts hanging beside the table and its goals lie above it, and
# the shortcut RRTConnect paths between the two pass near a few configurations (the arm raised
# and turned out over the table's near edge). Learned on bench/planning.py's tuning problems
# (`bench/planning.py --learn-via-points 4,3 --seed 1,2 --problems 100`, 200 problems, none of
# the reported seed 0's): the first four each let the most problems left reach their goal by
# two free edges with a transit no slower than 1.03 times RRTConnect's (164 of 200), the last
# three by free edges alone (187 of 200). On seed 0's 100 problems 89 transits go through one;
# the others are searched as before. See docs/speed.md, fourth pass.
VIA_POINTS = (
    (-0.685, 0.936, -1.023, 0.991, -0.795, 0.51, -0.475),
    (-0.572, 1.379, -1.344, 1.234, -1.016, -0.749, -0.116),
    (-0.433, 1.083, -0.763, 0.371, -0.697, 0.593, -0.485),
    (-0.598, 0.639, -0.924, 0.799, -0.141, -0.143, -0.574),
    (-0.664, 1.059, -1.49, 1.053, -0.666, 0.461, -0.524),
    (-0.675, 1.01, -1.15, 0.348, 0.941, 0.407, 0.158),
    (-0.642, 1.361, -1.182, 1.01, -1.202, -0.569, 0.101),
)
# Planners kept per hand shape (each has its own scene, ~5 ms to build) by their users.
MAX_HAND_SHAPES = 8


@dataclass(frozen=True)
class Segment:
    """One part of a plan: its name, collision mode, checked joint polyline (N, n) [rad] and
    its first and last sample in the trajectory (inclusive; neighbours share a sample)."""

    name: str
    mode: CollisionMode
    waypoints: np.ndarray
    first_sample: int
    last_sample: int


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Outcome of ``ArmPlanner.plan_to_pose``.

    success/message: whether a trajectory was found, and what happened, in words.
    trajectory: the timed motion of ``joint_names`` (None on failure).
    path: all segments' joint waypoints (M, n) [rad] (None on failure).
    segments: the segments, in order.
    goal_q: the arm at the grasp pose (n,) [rad] (None on failure).
    planning_time: wall time of the whole call [s].
    timings: wall time per stage [s] ('ik', 'rrt', 'simplify', 'cartesian', 'smoothing').
    collision_checks: states checked in the call.
    """

    success: bool
    message: str
    joint_names: tuple[str, ...]
    trajectory: Trajectory | None = None
    path: np.ndarray | None = None
    segments: tuple[Segment, ...] = ()
    goal_q: np.ndarray | None = None
    planning_time: float = 0.0
    timings: Mapping[str, float] = field(default_factory=dict)
    collision_checks: int = 0


@dataclass(frozen=True)
class _Candidate:
    """A feasible goal: the arm at the pre-grasp, and the approach and lift from there."""

    q_pregrasp: np.ndarray
    approach: np.ndarray
    lift: np.ndarray


class ArmPlanner:
    """Plans collision-free, timed arm motions to palm poses (see the module docstring).

    Args:
        model: the robot.
        scene_config: table, paddings and hand hulls.
        planner_config: planner, approach, lift and timing parameters.
        ik_config: the IK solver's tolerances and budget.
        finger_active: the hand's active finger angles while the arm moves (5,) [rad]
            (its scene's hand hulls); default: the open hand.
        via_points: the transit's via points (K, n_arm) [rad] within the joint limits, tried
            in order before RRTConnect (see VIA_POINTS, the default for a 7-joint arm; an
            empty array: none, RRTConnect for every transit).
    """

    def __init__(self, model: RobotModel, scene_config: SceneConfig | None = None,
                 planner_config: PlannerConfig | None = None, *,
                 ik_config: IkConfig | None = None,
                 finger_active: np.ndarray | None = None,
                 via_points: np.ndarray | None = None) -> None:
        self.model = model
        self.config = planner_config or PlannerConfig()
        if len(self.config.acceleration_limits) != model.n_arm:
            raise InvalidInputError(
                f'acceleration_limits must have {model.n_arm} values (one per arm joint '
                f'{list(model.arm_joint_names)}), got {len(self.config.acceleration_limits)}')
        self.scene = PlanningScene(model, scene_config, finger_active=finger_active)
        self.ik = IkSolver(model, config=ik_config)
        if via_points is None:  # the AR-601M's, for an arm of its joint count
            via_points = np.array([q for q in VIA_POINTS if len(q) == model.n_arm])
        self.via_points = checked_via_points(via_points, model.arm_lower, model.arm_upper)
        self.palm_normal = palm_normal(model, self.scene.config.palm_hull_fingers)
        self.pinch_palm = pinch_point(model)
        self.timer = TrajectoryTimer(
            joint_names=model.arm_joint_names,
            velocity_limits=self.config.velocity_scale * model.arm_velocity_limit,
            acceleration_limits=np.array(self.config.acceleration_limits),
            sample_period=self.config.sample_period,
            grid_points=self.config.timing_grid_points)

    def plan_to_pose(self, start_q: np.ndarray, T_target: np.ndarray, *,
                     T_pregrasp: np.ndarray | None = None, lift_height: float = 0.0,
                     timeout: float | None = None,
                     target_object: SceneObject | None = None,
                     ik_seeds: Sequence[np.ndarray] = ()) -> PlanResult:
        """Plan from ``start_q`` to the palm at ``T_target`` (4x4, base_link), then lift.

        Args:
            start_q: the arm's start (n_arm,) [rad]; within ``start_tolerance`` of the limits
                it is clipped to them.
            T_target: the palm's grasp pose.
            T_pregrasp: the palm's pre-grasp pose; default: ``T_target`` backed off by
                ``approach_distance`` against the palm normal (``palm_normal``).
            lift_height: how far to lift the palm along base_link +z after the grasp [m];
                0: no lift.
            timeout: budget of the whole call [s] (default: the configured one). The search
                stops by it; smoothing a found path (a few ms) completes after it.
            target_object: the object to be grasped, as seen (padded in transit).
            ik_seeds: arm configurations (n_arm,) [rad] near a solution of the grasp pose
                (e.g. the hand target's collision-free one): the IK starts from them first,
                and their solutions' approaches and lifts are tried before any other.
        Returns:
            A PlanResult; success False with a message when no plan was found.
        Raises:
            InvalidInputError: a malformed argument (NaN, wrong shape, non-rigid pose, start
                out of limits, timeout <= 0, negative lift).
        """
        began = time.perf_counter()
        timeout = self.config.timeout if timeout is None else timeout
        if not np.isfinite(timeout) or timeout <= 0.0:
            raise InvalidInputError(f'timeout must be a finite number of seconds > 0, '
                                    f'got {timeout}')
        deadline = began + timeout
        start_q = self._check_start(start_q)
        T_target = _check_pose('T_target', T_target)
        if not np.isfinite(lift_height) or lift_height < 0.0:
            raise InvalidInputError(f'lift_height must be finite and >= 0 m, got {lift_height}')
        if T_pregrasp is None:
            T_pregrasp = T_target.copy()
            T_pregrasp[:3, 3] -= self.config.approach_distance * (T_target[:3, :3]
                                                                  @ self.palm_normal)
        T_pregrasp = _check_pose('T_pregrasp', T_pregrasp)
        scene = self.scene if target_object is None else self.scene.with_object(target_object)
        checks_before = scene.checks
        timings = {'ik': 0.0, 'rrt': 0.0, 'simplify': 0.0, 'cartesian': 0.0, 'smoothing': 0.0}

        def failure(message: str) -> PlanResult:
            return PlanResult(success=False, message=message,
                              joint_names=self.model.arm_joint_names,
                              planning_time=time.perf_counter() - began,
                              timings=MappingProxyType(timings),
                              collision_checks=scene.checks - checks_before)

        if not _valid(scene, start_q, CollisionMode.TRANSIT):
            return failure('start state in collision: '
                           f'{scene.describe_collision(start_q, CollisionMode.TRANSIT)}')
        try:
            seeds = [check_finite('ik_seeds', q, shape=(self.model.n_arm,)) for q in ik_seeds]
            candidates = self._candidates(scene, start_q, T_target, T_pregrasp, lift_height,
                                          deadline, timings, seeds)
            planner = JointSpacePlanner(
                self.model.arm_lower, self.model.arm_upper,
                scene.state_checker(CollisionMode.TRANSIT),
                resolution=self.config.collision_resolution,
                planner_range=self.config.planner_range,
                motion_valid=scene.batch_checker(CollisionMode.TRANSIT).all_free,
                lazy_coarsening=LAZY_EDGE_COARSENING, via_points=self.via_points)
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0:
                raise PlanningError(f'the timeout of {timeout:.3f} s passed before RRTConnect '
                                    'could start')
            transit = planner.plan(start_q, np.array([c.q_pregrasp for c in candidates]),
                                   timeout=remaining,
                                   simplify_time=min(self.config.simplify_time, remaining),
                                   shortcut_passes=self.config.shortcut_passes,
                                   seed=self.config.seed)
            timings['rrt'] = transit.planning_time
            timings['simplify'] = transit.simplify_time
            chosen = candidates[transit.goal_index]
            stage = time.perf_counter()
            parts = [('transit', CollisionMode.TRANSIT, transit.waypoints),
                     ('approach', CollisionMode.APPROACH, chosen.approach)]
            if lift_height > 0.0:
                parts.append(('lift', CollisionMode.LIFT, chosen.lift))
            trajectory, segments = self._timed(scene, parts)
            timings['smoothing'] = time.perf_counter() - stage
        except (PlanningError, UnreachableError) as exc:
            return failure(str(exc))
        path = np.vstack([transit.waypoints] + [w[1:] for _, _, w in parts[1:]])
        elapsed = time.perf_counter() - began
        return PlanResult(
            success=True,
            message=(f'planned in {elapsed * 1e3:.1f} ms: {len(candidates)} goal candidate(s), '
                     f'{len(transit.waypoints)} transit waypoints, trajectory '
                     f'{trajectory.duration:.2f} s'),
            joint_names=self.model.arm_joint_names, trajectory=trajectory, path=path,
            segments=segments, goal_q=chosen.approach[-1], planning_time=elapsed,
            timings=MappingProxyType(timings), collision_checks=scene.checks - checks_before)

    def nearest_object(self, objects: Sequence[SceneObject], T_target: np.ndarray, *,
                       max_distance: float) -> SceneObject | None:
        """Of ``objects``, the one whose centre lies nearest the open hand's pinch point with
        the palm at ``T_target`` (4x4), if within ``max_distance`` [m]; else None."""
        T_target = _check_pose('T_target', T_target)
        if not objects:
            return None
        pinch = T_target[:3, :3] @ self.pinch_palm + T_target[:3, 3]
        distances = [float(np.linalg.norm(obj.center - pinch)) for obj in objects]
        best = int(np.argmin(distances))
        return objects[best] if distances[best] <= max_distance else None

    # --- stages --------------------------------------------------------------------------
    def _candidates(self, scene: PlanningScene, start_q: np.ndarray, T_target: np.ndarray,
                    T_pregrasp: np.ndarray, lift_height: float, deadline: float,
                    timings: dict[str, float], ik_seeds: Sequence[np.ndarray] = ()
                    ) -> list[_Candidate]:
        """Feasible goals, nearest to the start first; raises when there are none.

        IK of the grasp pose (the tightest spot: hand at the object, near the table) from the
        given seeds, the start, then random seeds. The given seeds' solutions are tried first,
        by themselves; then each batch of ``ik_candidates`` distinct solutions valid for the
        approach is tried nearest to the start first: the approach traced backwards from the
        grasp to the pre-grasp (which must be valid in transit), then the lift. The search
        stops when ``goal_candidates`` are feasible or ``ik_attempts`` (plus one per given
        seed) solves are spent.
        """
        config = self.config
        rng = np.random.default_rng(config.seed)
        seen: list[np.ndarray] = []  # distinct IK solutions so far
        batch: list[np.ndarray] = []
        candidates: list[_Candidate] = []
        reasons: list[str] = []
        best_error = np.inf
        attempts = 0
        first_seeds = [*ik_seeds, start_q]
        for attempt in range(config.ik_attempts + len(ik_seeds)):
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0:
                break
            attempts += 1
            stage = time.perf_counter()
            seed = first_seeds[attempt] if attempt < len(first_seeds) \
                else self.model.random_arm_configuration(rng)
            result = self.ik.solve(T_target, seed=seed, rng=rng,
                                   time_budget=min(remaining, self.ik.config.time_budget))
            best_error = min(best_error, result.position_error)
            if result.success and all(np.linalg.norm(result.q - q) > config.goal_separation
                                      for q in seen):
                seen.append(result.q)
                if _valid(scene, result.q, CollisionMode.APPROACH):
                    batch.append(result.q)
                else:
                    reasons.append('grasp in ' + scene.describe_collision(
                        result.q, CollisionMode.APPROACH))
            timings['ik'] += time.perf_counter() - stage
            # The caller's seeds (a hand target's own solution) are tried on their own first:
            # when one gives a feasible approach and lift, no solve from scratch is made.
            seeded = attempt == len(ik_seeds) - 1 and bool(batch)
            if len(batch) < config.ik_candidates and not seeded and \
                    attempt < config.ik_attempts + len(ik_seeds) - 1:
                continue
            stage = time.perf_counter()
            for q in sorted(batch, key=lambda q: float(np.linalg.norm(q - start_q))):
                try:
                    approach = self._straight(scene, q, T_pregrasp, CollisionMode.APPROACH,
                                              deadline, rng,
                                              min_distance=config.min_approach_distance)[::-1]
                    if not _valid(scene, approach[0], CollisionMode.TRANSIT):
                        raise PlanningError('pre-grasp in '
                                            + scene.describe_collision(approach[0]))
                    lift = (self._lift(scene, q, lift_height, deadline, rng)
                            if lift_height > 0.0 else approach[-1:])
                except PlanningError as exc:
                    reasons.append(str(exc))
                    continue
                candidates.append(_Candidate(approach[0], approach, lift))
                if len(candidates) >= config.goal_candidates:
                    break
            batch = []
            timings['cartesian'] += time.perf_counter() - stage
            if len(candidates) >= config.goal_candidates:
                break
        if candidates:
            candidates.sort(key=lambda c: float(np.linalg.norm(c.q_pregrasp - start_q)))
            return candidates
        if time.perf_counter() >= deadline:
            raise PlanningError(
                f'the timeout passed while looking for goals ({attempts} IK attempts, '
                f'{len(seen)} solution(s)' + (': ' + '; '.join(dict.fromkeys(reasons))
                                              if reasons else '') + ')')
        if not seen:
            raise UnreachableError(
                f'grasp pose at {np.round(T_target[:3, 3], 3).tolist()} m is unreachable: '
                f'no IK solution in {attempts} attempts (best position error '
                f'{best_error * 1e3:.1f} mm)')
        raise PlanningError(f'none of the {len(seen)} IK solution(s) of the grasp pose gives a '
                            'feasible approach and lift: ' + '; '.join(dict.fromkeys(reasons)))

    def _straight(self, scene: PlanningScene, q_start: np.ndarray, T_to: np.ndarray,
                  mode: CollisionMode, deadline: float, rng: np.random.Generator,
                  min_distance: float | None = None) -> np.ndarray:
        config = self.config
        return cartesian_path(self.ik, scene, q_start, T_to, mode=mode, rng=rng,
                              min_distance=min_distance,
                              step=config.cartesian_step,
                              rotation_step=config.cartesian_rotation_step,
                              max_joint_jump=config.max_joint_jump,
                              resolution=config.collision_resolution, deadline=deadline)

    def _lift(self, scene: PlanningScene, q_grasp: np.ndarray, height: float, deadline: float,
              rng: np.random.Generator) -> np.ndarray:
        """The lift's waypoints: cartesian.lift_path (straight up, else other shapes)."""
        config = self.config
        return lift_path(self.ik, scene, q_grasp, height=height, mode=CollisionMode.LIFT,
                         rng=rng, step=config.cartesian_step,
                         rotation_step=config.cartesian_rotation_step,
                         max_joint_jump=config.max_joint_jump,
                         resolution=config.collision_resolution, deadline=deadline)[0]

    def _timed(self, scene: PlanningScene,
               parts: list[tuple[str, CollisionMode, np.ndarray]]
               ) -> tuple[Trajectory, tuple[Segment, ...]]:
        """The segments smoothed, verified, timed and joined."""
        trajectories, segments = [], []
        first = 0
        lower, upper = self.model.arm_lower, self.model.arm_upper
        for name, mode, waypoints in parts:
            smooth = self._verified_spline(scene, waypoints, mode, name)
            # The timer's grid: timing_grid_points uniform points and the spline's knots.
            timed = self.timer.time(smooth)
            if np.any(timed.positions < lower) or np.any(timed.positions > upper):
                # A cubic spline overshooting a limit between the verified samples (waypoints
                # on a limit, e.g. a start at rest on one): PCHIP cannot overshoot.
                smooth = self._verified_spline(scene, waypoints, mode, name, kind='pchip')
                timed = self.timer.time(smooth)
            trajectories.append(timed)
            last = first + len(timed.times) - 1
            segments.append(Segment(name, mode, waypoints, first, last))
            first = last
        return Trajectory.concatenate(trajectories), tuple(segments)

    def _verified_spline(self, scene: PlanningScene, waypoints: np.ndarray,
                         mode: CollisionMode, name: str, *,
                         kind: SplineKind = 'cubic') -> SmoothPath:
        """A path through ``waypoints`` that is within the limits and collision-free when
        sampled at ``verify_resolution`` (keeping ``verify_padding_scale`` of each padding):
        the cubic spline if it is, else the shape-preserving
        PCHIP interpolant (no overshoot), densified until it hugs the checked polyline."""
        resolution = self.config.verify_resolution
        scale = self.config.verify_padding_scale
        if kind == 'cubic':
            smooth = SmoothPath(waypoints, 'cubic')
            bad = scene.first_invalid_state(smooth.sample(resolution), mode,
                                            padding_scale=scale)
            if bad is None:
                return smooth
        for _ in range(MAX_DENSIFY + 1):
            smooth = SmoothPath(waypoints, 'pchip')
            bad = scene.first_invalid_state(smooth.sample(resolution), mode,
                                            padding_scale=scale)
            if bad is None:
                return smooth
            midpoints = 0.5 * (waypoints[1:] + waypoints[:-1])
            dense = np.empty((2 * len(waypoints) - 1, waypoints.shape[1]))
            dense[0::2], dense[1::2] = waypoints, midpoints
            waypoints = dense
        assert bad is not None  # the loop returns as soon as a path is valid
        raise PlanningError(
            f'{name}: the smoothed path stays invalid ({scene.describe_collision(bad, mode)}) '
            f'after densifying {MAX_DENSIFY} times; a smaller collision_resolution may help')

    def _check_start(self, start_q: np.ndarray) -> np.ndarray:
        model = self.model
        q = check_finite('start_q', start_q, shape=(model.n_arm,))
        tolerance = self.config.start_tolerance
        outside = [f'{name}={value:.4f} (limits [{lo}, {hi}])'
                   for name, value, lo, hi in zip(model.arm_joint_names, q, model.arm_lower,
                                                  model.arm_upper)
                   if value < lo - tolerance or value > hi + tolerance]
        if outside:
            raise InvalidInputError(f'start state outside the joint limits by more than '
                                    f'{tolerance} rad: ' + ', '.join(outside))
        return np.clip(q, model.arm_lower, model.arm_upper)


def _valid(scene: PlanningScene, q: np.ndarray, mode: CollisionMode) -> bool:
    """``scene.is_valid(q, mode)`` through the scene's batch checker: the same limits, pairs
    and paddings (the tests compare both), without a GeometryData of the mode's own, which
    costs ~0.3 ms to make for a plan's scene (its three states checked so cost ~1 ms)."""
    return scene.first_invalid_index(q[None, :], mode) is None


def _check_pose(name: str, T: np.ndarray) -> np.ndarray:
    """A copy of T, checked rigid (the caller's array may change after the call)."""
    return check_rigid(name, T).copy()

