"""GraspPipeline: plan a grasp from a cloud, and execute it in simulation (see the package
docstring for the stages)."""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from ar601m_grasp.errors import GraspError, InvalidInputError, check_finite
from ar601m_grasp.grasp.candidates import TargetCandidate
from ar601m_grasp.grasp.config import FingerSolverConfig, HandTargetConfig
from ar601m_grasp.grasp.fingers import (
    FingerSolution,
    HandleTooLargeError,
    HandleTooSmallError,
    solve_fingers,
)
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.grasp.surfaces import finger_surface
from ar601m_grasp.grasp.target import HandTarget
from ar601m_grasp.perception import Handle, HandleDetectorConfig, detect_handles
from ar601m_grasp.pipeline.config import (
    PRESHAPE_CLEARANCES_M,
    PipelineConfig,
    pipeline_target_config,
)
from ar601m_grasp.pipeline.selection import HandleSelection, StageError
from ar601m_grasp.pipeline.target import checked_hand_target
from ar601m_grasp.planning import ArmPlanner
from ar601m_grasp.planning.config import PlannerConfig
from ar601m_grasp.planning.config import SceneConfig as PlanningSceneConfig
from ar601m_grasp.planning.geometry import scene_object_from_handle, table_top
from ar601m_grasp.planning.planner import MAX_HAND_SHAPES, PlanResult
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.scene import is_upright

if TYPE_CHECKING:  # the simulator is imported only where a plan is executed
    from ar601m_grasp.sim.lift import LiftResult
    from ar601m_grasp.sim.world import SimWorld

@dataclass(frozen=True, eq=False)
class GraspPlan:
    """Everything ``GraspPipeline.plan`` decided, ready for execution.

    handles: detected, best first; handle: the chosen one; target: the hand target;
    candidate: the palm pose that planned; fingers: the finger solution there;
    preshape_active (5,) and close_active (5,) [rad]: the hand's approach shape and the
    commanded closing angles (the solver's plus the squeeze); arm: the arm plan (transit,
    approach, lift); stage_times: wall time per stage [s].
    """

    handles: tuple[Handle, ...]
    handle: Handle
    target: HandTarget
    candidate: TargetCandidate
    fingers: FingerSolution
    preshape_active: np.ndarray
    close_active: np.ndarray
    arm: PlanResult
    stage_times: Mapping[str, float]


# The fingers the squeeze presses further: the pinch.
PINCH_FINGERS = ('thumb', 'index')


def squeezed(model: RobotModel, active: np.ndarray, squeeze: float,
             wrap_squeeze: float = 0.0) -> np.ndarray:
    """The closing command (n_fingers,) [rad]: the finger solver's active angles, the pinch
    pressed further by ``squeeze`` and the other fingers by ``wrap_squeeze`` [rad] (a
    position servo presses only as far as its target lies past the contact), inside the
    limits."""
    command = np.array(active, dtype=float)
    for index, name in enumerate(model.finger_names):
        command[index] += squeeze if name in PINCH_FINGERS else wrap_squeeze
    return np.clip(command, model.finger_lower, model.finger_upper)


def wrap_squeeze_for(kind: str, axis: np.ndarray, wrap_squeeze: float) -> float:
    """The wrapping fingers' squeeze for a handle of ``kind`` ('cylinder' or 'box') along
    ``axis`` (3,): ``wrap_squeeze`` on an upright round handle, else none (see
    PipelineConfig.wrap_squeeze for what was measured)."""
    return wrap_squeeze if kind == 'cylinder' and is_upright(axis) else 0.0


class _Stopwatch:
    """Stage wall times [s] into a dict; a GraspError inside a stage becomes StageError."""

    def __init__(self, times: dict[str, float]) -> None:
        self.times = times

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        begin = time.perf_counter()
        try:
            yield
        except StageError:
            raise
        except InvalidInputError as exc:  # a bad argument of ours, not a failed stage
            if stage == 'perceive':
                raise StageError(stage, str(exc)) from exc
            raise
        except GraspError as exc:
            raise StageError(stage, str(exc)) from exc
        finally:
            self.times[stage] = self.times.get(stage, 0.0) + time.perf_counter() - begin


class GraspPipeline:
    """The grasp, stage by stage (see the module docstring).

    Args:
        model: the robot (default: the shipped AR-601M right arm).
        detector, target, fingers, scene, planner, pipeline: the stages' configurations.
    """

    def __init__(self, model: RobotModel | None = None, *,
                 detector: HandleDetectorConfig | None = None,
                 target: HandTargetConfig | None = None,
                 fingers: FingerSolverConfig | None = None,
                 scene: PlanningSceneConfig | None = None,
                 planner: PlannerConfig | None = None,
                 pipeline: PipelineConfig | None = None) -> None:
        self.model = model or RobotModel()
        self.detector_config = detector or HandleDetectorConfig()
        # The hand target is tried with each configuration in turn until one finds a pose.
        self.target_configs = (target,) if target is not None else tuple(
            pipeline_target_config(c) for c in PRESHAPE_CLEARANCES_M)
        self.target_config = self.target_configs[0]
        self.finger_config = fingers or FingerSolverConfig()
        self.config = pipeline or PipelineConfig()
        self.hand = HandKinematics.from_model(self.model)
        self.scene_config = scene or PlanningSceneConfig()
        self.planner_config = planner or PlannerConfig()
        self._planners: OrderedDict[tuple[float, ...], ArmPlanner] = OrderedDict()

    def planner_for(self, finger_active: np.ndarray) -> ArmPlanner:
        """An ArmPlanner whose hand is shaped by ``finger_active`` (5,) [rad].

        The hand moves in its preshape, not open: the open thumb's hull hit the table under
        the ladle's handle. The preshape follows each handle's diameter, so the planners of
        the last MAX_HAND_SHAPES shapes are kept (a long-running server sees many).
        """
        key = tuple(np.round(np.asarray(finger_active, dtype=float), 6).tolist())
        if key in self._planners:
            self._planners.move_to_end(key)
        else:
            self._planners[key] = ArmPlanner(self.model, self.scene_config, self.planner_config,
                                             finger_active=np.array(key))
            while len(self._planners) > MAX_HAND_SHAPES:
                self._planners.popitem(last=False)
        return self._planners[key]

    def plan(self, points_base, q_arm: np.ndarray, selection: HandleSelection | None = None,
             *, rng: np.random.Generator | None = None,
             stage_times: dict[str, float] | None = None) -> GraspPlan:
        """Perceive, select, target, fingers and plan.

        Args:
            points_base: cloud (N, 3) or (H, W, 3) [m] in base_link (NaN = no return).
            q_arm: the arm's current configuration (7,) [rad].
            selection: which handle (default: the best).
            rng: the detector's random source (default: seeded from its config).
            stage_times: filled with each stage's wall time [s] as it runs (also on failure).
        Raises:
            StageError: a stage failed (its name and why).
            InvalidInputError: a malformed q_arm or selection.
        """
        model = self.model
        q_arm = check_finite('q_arm', q_arm, shape=(model.n_arm,))
        selection = selection or HandleSelection()
        times = {} if stage_times is None else stage_times
        progress: dict[str, object] = {}
        try:
            return self._plan(points_base, q_arm, selection, rng, times, progress)
        except StageError as exc:
            exc.handle = progress.get('handle')  # type: ignore[assignment]
            exc.fingers = progress.get('fingers')  # type: ignore[assignment]
            raise

    def _plan(self, points_base, q_arm: np.ndarray, selection: HandleSelection,
              rng: np.random.Generator | None, times: dict[str, float],
              progress: dict[str, object]) -> GraspPlan:
        clock = _Stopwatch(times)
        with clock('perceive'):
            handles = detect_handles(points_base, self.detector_config, rng=rng)
        with clock('select'):
            handle = selection.choose(handles)
        progress['handle'] = handle
        with clock('target'):
            target = self._hand_target(handle, q_arm)
        reachable = [c for c in target.candidates if c.reachable]
        with clock('fingers'):
            fingers = target.fingers if target.fingers is not None else self._fingers(
                handle, reachable[0])
            progress['fingers'] = fingers
            if self.config.require_force_closure and not fingers.force_closure:
                raise StageError('fingers', f'no force closure at the best palm pose: '
                                            f'{fingers.message}')
        close_active = self._close_angles(fingers, handle)
        with clock('plan'):
            arm, candidate = self._plan_arm(q_arm, handle, reachable,
                                            np.asarray(target.preshape_active))
        if candidate is not reachable[0]:
            with clock('fingers'):
                fingers = self._fingers(handle, candidate)
            close_active = self._close_angles(fingers, handle)
        return GraspPlan(handles=tuple(handles), handle=handle, target=target,
                         candidate=candidate, fingers=fingers,
                         preshape_active=np.array(target.preshape_active),
                         close_active=close_active, arm=arm,
                         stage_times=MappingProxyType(dict(times)))

    def _hand_target(self, handle: Handle, q_arm: np.ndarray) -> HandTarget:
        """The collision-checked hand target (pipeline.target), each of target_configs in
        turn, in this pipeline's planner scenes."""
        try:
            return checked_hand_target(self.hand, handle, q_arm, configs=self.target_configs,
                                       finger_config=self.finger_config,
                                       scene_for=lambda shape: self.planner_for(shape).scene)
        except (HandleTooLargeError, HandleTooSmallError) as exc:
            # A seen handle the hand cannot take fails the stage; it is not a bad argument of
            # the caller's (measured: the detector, now and then, reports a box edge as a
            # 3 mm handle).
            raise StageError('target', str(exc)) from exc

    def _fingers(self, handle: Handle, candidate: TargetCandidate) -> FingerSolution:
        surface = finger_surface(handle, taper_threshold=self.finger_config.taper_threshold,
                                 floor=self.target_config.table_height)
        return solve_fingers(self.hand, surface, np.asarray(candidate.T_base_palm),
                             config=self.finger_config)

    def _close_angles(self, fingers: FingerSolution, handle: Handle) -> np.ndarray:
        """The solver's active angles, thumb and index pushed further by the squeeze, the
        other fingers by the wrap squeeze where the handle takes one."""
        return squeezed(self.model, fingers.active, self.config.squeeze,
                        wrap_squeeze_for(handle.kind, handle.axis, self.config.wrap_squeeze))

    def _plan_arm(self, q_arm: np.ndarray, handle: Handle, reachable: list[TargetCandidate],
                  preshape_active: np.ndarray) -> tuple[PlanResult, TargetCandidate]:
        planner = self.planner_for(preshape_active)
        obstacle = scene_object_from_handle(handle, floor=table_top(planner.scene.config))
        reasons = []
        for candidate in reachable[:self.config.max_plan_candidates]:
            result = planner.plan_to_pose(
                q_arm, np.asarray(candidate.T_base_palm),
                T_pregrasp=np.asarray(candidate.T_base_pregrasp),
                lift_height=self.config.lift_height, timeout=self.config.plan_timeout,
                target_object=obstacle,
                ik_seeds=() if candidate.q_target is None else (candidate.q_target,))
            if result.success and result.trajectory is not None and \
                    result.trajectory.duration > self.config.max_trajectory_duration:
                reasons.append(f'the timed trajectory lasts {result.trajectory.duration:.1f} s '
                               f'(> max_trajectory_duration '
                               f'{self.config.max_trajectory_duration} s)')
                continue
            if result.success:
                return result, candidate
            reasons.append(result.message)
        raise StageError('plan', f'no arm plan for {len(reasons)} palm candidate(s): '
                                 + '; '.join(reasons))

    def execute_in_sim(self, world: SimWorld, plan: GraspPlan,
                       stage_times: dict[str, float] | None = None) -> SimExecution:
        """Run a plan in a SimWorld: preshape + transit + approach, close, lift, lift check.

        Returns the lift check and, when it fails, the stage to blame (see SimExecution);
        raises StageError when a motion itself fails ('approach', 'close', 'lift').
        """
        from ar601m_grasp.sim.config import LiftCriterion
        from ar601m_grasp.sim.execution import Trajectory, TrajectoryFollower, execute
        from ar601m_grasp.sim.lift import ground_truth, lift_check

        model = self.model
        criterion = LiftCriterion()
        times = {} if stage_times is None else stage_times
        clock = _Stopwatch(times)
        trajectory = plan.arm.trajectory
        if trajectory is None:
            raise InvalidInputError('the plan has no arm trajectory (its planning failed)')
        segments = {s.name: s for s in plan.arm.segments}
        hand_names = model.finger_active_names

        def arm_part(first: int, last: int) -> Trajectory:
            t = trajectory.times[first:last + 1]
            return Trajectory(model.arm_joint_names, t - t[0],
                              trajectory.positions[first:last + 1],
                              trajectory.velocities[first:last + 1])

        def run(stage: str, motion: Trajectory) -> None:
            deadline = time.perf_counter() + self.config.motion_wall_timeout

            def watchdog(follower: TrajectoryFollower) -> None:
                if time.perf_counter() > deadline:
                    follower.cancel(f'the simulation of this motion took more than '
                                    f'{self.config.motion_wall_timeout} s of wall time '
                                    f'({follower.elapsed:.1f} of {follower.duration:.1f} s '
                                    'simulated)')

            result = execute(world, motion, feedback=watchdog)
            if not result.success:
                raise StageError(stage, f'{result.outcome}: {result.message}')

        with clock('approach'):
            run('approach', Trajectory(hand_names, np.array([self.config.preshape_time]),
                                       plan.preshape_active[None, :]))
            run('approach', arm_part(0, segments['approach'].last_sample))
            rest = world.T_base_object_rest
            now = world.object_pose()
            pushed = 0.0 if rest is None else float(np.linalg.norm(now[:3, 3] - rest[:3, 3]))
        with clock('close'):
            run('close', Trajectory(hand_names, np.array([self.config.close_time]),
                                    plan.close_active[None, :]))
            in_hand = ground_truth(world).in_hand
        with clock('lift'):
            palm_before = world.palm_pose()[2, 3]
            if 'lift' in segments:
                lift = segments['lift']
                run('lift', arm_part(lift.first_sample, lift.last_sample))
            after_lift = ground_truth(world)
            palm_rise = float(after_lift.T_base_palm[2, 3] - palm_before)
        with clock('hold'):
            check = lift_check(world, criterion)
        stage, message = '', check.message
        if not check.success:
            if pushed > self.config.push_tolerance:
                stage = 'approach'
                message = (f'the approach pushed the object {pushed:.3f} m (> '
                           f'{self.config.push_tolerance} m) before the fingers closed; then '
                           f'{check.message}')
            elif not in_hand:
                stage, message = 'close', f'the closed hand does not touch the object; ' \
                                          f'{check.message}'
            elif after_lift.lift_height < criterion.min_lift or not after_lift.lifted:
                stage = 'lift'
                message = (f'the object rose {after_lift.lift_height:.3f} m while the palm '
                           f'rose {palm_rise:.3f} m (slip {after_lift.slip:.3f} m); '
                           f'{check.message}')
            else:
                stage = 'hold'
        return SimExecution(lift=check, pushed=pushed, in_hand=in_hand,
                            object_rise=after_lift.lift_height, palm_rise=palm_rise,
                            failed_stage=stage, message=message)


@dataclass(frozen=True)
class SimExecution:
    """How a plan went in simulation.

    lift: the lift check (OBJECTS.md's verdict); pushed: how far the object had moved from
    rest when the hand arrived [m]; in_hand: the closed hand touched it; object_rise,
    palm_rise: how far each rose during the lift [m]; failed_stage: '' on success, else the
    stage to blame: 'approach' (the object was pushed), 'close' (the hand closed on nothing),
    'lift' (the object did not come up with the palm) or 'hold' (it came up, then fell or
    slipped); message: why.
    """

    lift: LiftResult
    pushed: float
    in_hand: bool
    object_rise: float
    palm_rise: float
    failed_stage: str
    message: str

    @property
    def success(self) -> bool:
        return self.lift.success
