"""The grasp sequence, once: perceive, select, target, fingers, plan, approach, close, lift,
hold, on any GraspRobot with any GraspSolvers.

perceive: the robot's latest cloud -> handles; select: the goal's handle (HandleSelection);
target: palm candidates and the hand's approach shape; fingers: the finger solution at the
best candidate; plan: the reachable candidates in turn, best first, until one plans within
``max_trajectory_duration`` (then the fingers again at the candidate that planned); approach:
the hand to its approach shape, the arm to the grasp; close: the fingers to the solution's
angles plus the squeeze, then the robot's own check that they stopped on something; lift: the
plan's lift; hold: the arm held still for ``hold_time`` (the robot's time), then the robot's
own verdict: the pinch fingers still stopped short of their command (an object between them).

The verdict uses only what the robot senses. A simulator's ground truth (did the object
really rise, did it slip) is the experiment harness's business, outside the sequence.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from ar601m_grasp.errors import GraspError, InvalidInputError, check_finite
from ar601m_grasp.perception import Handle
from ar601m_grasp.pipeline.config import PipelineConfig
from ar601m_grasp.pipeline.robot import FingerState, GraspRobot, MotionResult
from ar601m_grasp.pipeline.selection import STAGES, HandleSelection, StageError
from ar601m_grasp.pipeline.solvers import (
    ArmPlan,
    FingerAnswer,
    GraspSolvers,
    PalmCandidate,
    TargetAnswer,
)
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.robot.trajectory import Trajectory
from ar601m_grasp.scene import is_upright

# The fingers the squeeze presses further: the pinch.
PINCH_FINGERS = ('thumb', 'index')

# on_stage(stage, detail, fraction of the grasp done 0..1): feedback as the sequence runs.
StageCallback = Callable[[str, str, float], None]


def squeezed(model: RobotModel, active: np.ndarray, squeeze: float,
             wrap_squeeze: float = 0.0) -> np.ndarray:
    """The closing command (n_fingers,) [rad]: the finger solver's active angles, the pinch
    pressed further by ``squeeze`` and the other fingers by ``wrap_squeeze`` [rad] (a
    position servo presses only as far as its target lies past the contact), inside the
    limits."""
    command = np.array(active, dtype=float)
    if command.shape != (len(model.finger_names),):
        raise InvalidInputError(f'the finger solution has {command.size} active angles; '
                                f'{len(model.finger_names)} are needed')
    for index, name in enumerate(model.finger_names):
        command[index] += squeeze if name in PINCH_FINGERS else wrap_squeeze
    return np.clip(command, model.finger_lower, model.finger_upper)


def wrap_squeeze_for(kind: str, axis: np.ndarray, wrap_squeeze: float) -> float:
    """The wrapping fingers' squeeze for a handle of ``kind`` ('cylinder' or 'box') along
    ``axis`` (3,): ``wrap_squeeze`` on an upright round handle, else none (see
    PipelineConfig.wrap_squeeze for what was measured)."""
    return wrap_squeeze if kind == 'cylinder' and is_upright(axis) else 0.0


@dataclass(frozen=True)
class StageRecord:
    """One stage as it ran: name, success, what happened, wall time [s]."""

    stage: str
    success: bool
    message: str
    seconds: float


@dataclass(frozen=True)
class HoldSense:
    """The robot's own evidence for the hold: how far each finger (model order) stopped short
    of its command [rad] after closing and after the hold, and the verdict drawn from them."""

    short_after_close: tuple[float, ...]
    short_after_hold: tuple[float, ...]
    holding: bool


@dataclass(frozen=True, eq=False)
class GraspOutcome:
    """What one run of the sequence did.

    success: the robot's own verdict (every stage passed); failed_stage: '' on success;
    canceled: the caller stopped it; handles, handle, target, candidate, fingers, plan,
    close_active: what each stage chose (None where it did not get that far); records: each
    stage run, in order; stage_times: wall time per stage [s]; hold: the robot's hold
    evidence (None before 'close' ended).
    """

    success: bool
    failed_stage: str
    message: str
    canceled: bool = False
    handles: tuple[Handle, ...] = ()
    handle: Handle | None = None
    target: TargetAnswer | None = None
    candidate: PalmCandidate | None = None
    fingers: FingerAnswer | None = None
    plan: ArmPlan | None = None
    close_active: np.ndarray | None = None
    records: tuple[StageRecord, ...] = ()
    stage_times: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))
    hold: HoldSense | None = None


class _CanceledError(GraspError):
    def __init__(self, stage: str) -> None:
        super().__init__(f'{stage}: canceled')
        self.stage = stage


class GraspSequence:
    """Runs the grasp on a robot (see the module docstring).

    Args:
        model: the robot's model (joint names, finger order and limits).
        solvers: the computing stages (LocalSolvers, RemoteSolvers, ...).
        config: the sequence's own parameters.
    """

    def __init__(self, model: RobotModel, solvers: GraspSolvers,
                 config: PipelineConfig | None = None) -> None:
        self.model = model
        self.solvers = solvers
        self.config = config or PipelineConfig()

    def run(self, robot: GraspRobot, selection: HandleSelection | None = None, *,
            lift: bool = True, on_stage: StageCallback | None = None,
            should_cancel: Callable[[], bool] | None = None,
            deadline: float | None = None) -> GraspOutcome:
        """One grasp. Stage failures, cancels and a passed ``deadline`` (time.monotonic())
        end it with an outcome saying why; it raises only for a bad argument."""
        run = _Run(self, robot, selection or HandleSelection(), lift=lift, on_stage=on_stage,
                   should_cancel=should_cancel or (lambda: False), deadline=deadline)
        return run.execute()


class _Run:
    """One run's state: what each stage chose, timings, records."""

    def __init__(self, sequence: GraspSequence, robot: GraspRobot,
                 selection: HandleSelection, *, lift: bool,
                 on_stage: StageCallback | None, should_cancel: Callable[[], bool],
                 deadline: float | None) -> None:
        self.sequence, self.robot, self.selection = sequence, robot, selection
        self.model, self.solvers, self.config = sequence.model, sequence.solvers, \
            sequence.config
        self.lift, self.on_stage, self.should_cancel = lift, on_stage, should_cancel
        self.deadline = deadline
        self.chosen: dict[str, Any] = {}
        self.records: list[StageRecord] = []
        self.times: dict[str, float] = {}
        self.fraction = 0.0  # of the whole grasp, reported in the feedback

    @contextmanager
    def stage(self, name: str, detail: str) -> Iterator[dict[str, str]]:
        """Time a stage, report it, and turn a GraspError inside it into StageError."""
        if self.should_cancel():
            raise _CanceledError(name)
        if self.deadline is not None and time.monotonic() > self.deadline:
            raise StageError(name, 'the grasp ran out of time before this stage began')
        self.fraction = max(self.fraction, STAGES.index(name) / len(STAGES))
        if self.on_stage is not None:
            self.on_stage(name, detail, self.fraction)
        note = {'message': ''}
        begin = time.perf_counter()
        try:
            yield note
        except (StageError, _CanceledError):
            raise
        except GraspError as exc:  # a bad cloud, a handle the hand cannot take, no answer
            if self.should_cancel():  # a wait that ended because of the cancel
                raise _CanceledError(name) from exc
            raise StageError(name, str(exc)) from exc
        finally:
            seconds = time.perf_counter() - begin
            self.times[name] = self.times.get(name, 0.0) + seconds
        self.records.append(StageRecord(name, True, note['message'], seconds))

    def execute(self) -> GraspOutcome:
        try:
            self._stages()
        except _CanceledError as exc:
            self.records.append(StageRecord(exc.stage, False, 'canceled', 0.0))
            return self._outcome(False, exc.stage, f'{exc.stage}: canceled', canceled=True)
        except StageError as exc:
            self.records.append(StageRecord(exc.stage, False, exc.reason, 0.0))
            return self._outcome(False, exc.stage, str(exc))
        return self._outcome(True, '', self.chosen.get('verdict', 'grasped'))

    def _outcome(self, success: bool, failed_stage: str, message: str, *,
                 canceled: bool = False) -> GraspOutcome:
        c = self.chosen
        return GraspOutcome(
            success=success, failed_stage=failed_stage, message=message, canceled=canceled,
            handles=tuple(c.get('handles', ())), handle=c.get('handle'),
            target=c.get('target'), candidate=c.get('candidate'), fingers=c.get('fingers'),
            plan=c.get('plan'), close_active=c.get('close_active'),
            records=tuple(self.records), stage_times=MappingProxyType(dict(self.times)),
            hold=c.get('hold'))

    # --- the stages -----------------------------------------------------------------------
    def _stages(self) -> None:
        config, model, c = self.config, self.model, self.chosen
        with self.stage('perceive', "detecting handles in the robot's latest cloud") as note:
            cloud = self.robot.latest_cloud()
            c['handles'] = list(self.solvers.detect(cloud))
            note['message'] = f"{len(c['handles'])} handle(s)"
        with self.stage('select', f"{len(c['handles'])} handle(s)") as note:
            handle = c['handle'] = self.selection.choose(c['handles'])
            note['message'] = (f'{handle.kind} handle at '
                               f'{np.round(handle.center, 3).tolist()} m')
        with self.stage('target', 'computing the palm target') as note:
            q_arm = check_finite('arm joints', self.robot.arm_positions(),
                                 shape=(model.n_arm,))
            target = c['target'] = self.solvers.hand_target(handle, q_arm)
            reachable = target.reachable
            if not reachable:
                raise StageError('target', f'no reachable palm pose: {target.message}')
            note['message'] = target.message
        with self.stage('fingers', 'solving the fingers at the best palm pose') as note:
            fingers = c['fingers'] = self._fingers_at(handle, target, reachable[0])
            if config.require_force_closure and not fingers.force_closure:
                raise StageError('fingers', f'no force closure at the best palm pose: '
                                            f'{fingers.message}')
            note['message'] = fingers.message
        with self.stage('plan', f'planning the arm to {len(reachable)} palm candidate(s)') \
                as note:
            plan, candidate, failed = self._plan(q_arm, handle, reachable,
                                                 target.preshape_active)
            c['plan'], c['candidate'] = plan, candidate
            if candidate is not reachable[0]:
                c['fingers'] = self.solvers.solve_fingers(handle, candidate.T_base_palm)
            earlier = f' after {len(failed)} failed candidate(s)' if failed else ''
            note['message'] = f'{plan.message} ({plan.planning_time:.2f} s){earlier}'
        close = c['close_active'] = squeezed(
            model, c['fingers'].active, config.squeeze,
            wrap_squeeze_for(handle.kind, handle.axis, config.wrap_squeeze))
        hand = model.finger_active_names
        with self.stage('approach', 'shaping the hand, moving the arm to the grasp') as note:
            self._move('approach', Trajectory.hold(hand, target.preshape_active,
                                                   config.preshape_time))
            approach = plan.approach
            self._move('approach', approach)
            note['message'] = f'arm at the grasp after {approach.duration:.2f} s'
        with self.stage('close', 'closing the fingers') as note:
            self._move('close', Trajectory.hold(hand, close, config.close_time))
            short_close = self._short_of(close, self.robot.finger_state())
            c['hold'] = HoldSense(short_close, (), False)
            if config.check_contact and not self._touching(short_close):
                raise StageError('close', f'the fingers closed on nothing: they stopped '
                                          f'{_rad(short_close)} short of their command (none '
                                          f'by {config.contact_margin} rad or more)')
            note['message'] = f'fingers closed, stopped {_rad(short_close)} short'
        if not self.lift:
            c['verdict'] = 'grasped (no lift asked)'
            return
        with self.stage('lift', 'lifting') as note:
            lift = plan.lift
            if lift is None:
                raise StageError('lift', 'the plan has no lift segment after the grasp')
            self._move('lift', lift)
            note['message'] = f'lifted in {lift.duration:.2f} s'
        with self.stage('hold', f'holding {config.hold_time:.1f} s') as note:
            if config.hold_time > 0.0:
                self._move('hold', Trajectory.hold(model.arm_joint_names, lift.positions[-1],
                                                   config.hold_time))
            short_hold = self._short_of(close, self.robot.finger_state())
            holding = self._touching(short_hold)
            c['hold'] = HoldSense(short_close, short_hold, holding)
            if not holding:
                raise StageError('hold', f'the object left the hand: after the hold the fingers '
                                         f'stopped only {_rad(short_hold)} short of their '
                                         f'command (needs {config.contact_margin} rad)')
            note['message'] = c['verdict'] = (
                f'held {config.hold_time:.1f} s: the fingers stay {_rad(short_hold)} short of '
                'their command')

    def _fingers_at(self, handle: Handle, target: TargetAnswer,
                    candidate: PalmCandidate) -> FingerAnswer:
        detail = target.detail
        if detail is not None and detail.fingers is not None:
            return detail.fingers  # the target already solved them at its best pose
        return self.solvers.solve_fingers(handle, candidate.T_base_palm)

    def _plan(self, q_arm: np.ndarray, handle: Handle, reachable: tuple[PalmCandidate, ...],
              preshape: np.ndarray) -> tuple[ArmPlan, PalmCandidate, list[str]]:
        config, reasons = self.config, []
        for k, candidate in enumerate(reachable[:config.max_plan_candidates]):
            if self.should_cancel():
                raise _CanceledError('plan')
            plan = self.solvers.plan_arm(
                q_arm, handle, candidate, preshape,
                lift_height=config.lift_height if self.lift else 0.0,
                timeout=config.plan_timeout)
            if not plan.success or plan.trajectory is None:
                reasons.append(f'candidate {k}: {plan.message}')
                continue
            if plan.trajectory.duration > config.max_trajectory_duration:
                reasons.append(f'candidate {k}: the timed trajectory lasts '
                               f'{plan.trajectory.duration:.1f} s (> max_trajectory_duration '
                               f'{config.max_trajectory_duration} s)')
                continue
            return plan, candidate, reasons
        raise StageError('plan', f'no arm plan for {len(reasons)} palm candidate(s): '
                                 + '; '.join(reasons))

    def _move(self, stage: str, trajectory: Trajectory) -> None:
        on_stage = self.on_stage

        def progress(fraction: float) -> None:
            if on_stage is None:
                return
            done = (STAGES.index(stage) + float(np.clip(fraction, 0.0, 1.0))) / len(STAGES)
            # A stage of two motions (the hand, then the arm) reports its progress once more
            # from the start of the second: the grasp's fraction never goes back.
            self.fraction = max(self.fraction, done)
            on_stage(stage, f'{fraction:.0%} of the motion done', self.fraction)

        result: MotionResult = self.robot.execute(trajectory, progress=progress,
                                                  should_cancel=self.should_cancel)
        if not result.success:
            if result.outcome == 'cancelled' and self.should_cancel():
                raise _CanceledError(stage)
            raise StageError(stage, f'{result.outcome}: {result.message}')

    def _short_of(self, command: np.ndarray, state: FingerState) -> tuple[float, ...]:
        """How far each finger stopped short of ``command`` (n,) [rad], in model order."""
        names = self.model.finger_names
        positions = check_finite('finger positions', state.positions, shape=(len(names),))
        return tuple(float(command[i] - positions[i]) for i in range(len(names)))

    def _touching(self, short: tuple[float, ...]) -> bool:
        """Some finger stopped at least contact_margin short of its command: the object holds
        it (a finger that closes on nothing reaches its command). On a thin-walled cup the
        index reached its command at the rim while the thumb stopped 0.44-0.47 rad short, so
        one finger is evidence enough."""
        return bool(short) and max(short) >= self.config.contact_margin


def _rad(values: tuple[float, ...]) -> str:
    return '(' + ', '.join(f'{v:.3f}' for v in values) + ') rad'
