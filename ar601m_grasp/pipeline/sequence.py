"""The grasp sequence, once: perceive, select, target, fingers, plan, approach, close, lift,
hold, on any GraspRobot with any GraspSolvers.

perceive: the robot's latest cloud -> handles; select: the goal's handle (HandleSelection);
target: palm candidates and the hand's approach shape; fingers: the finger solution at the
best candidate; plan: the reachable candidates in turn, best first, until one plans within
``max_trajectory_duration`` (then the fingers again at the candidate that planned); approach:
the hand to its approach shape, the arm to the grasp; close: the fingers to the solution's
angles plus the squeeze, held there for ``settle_time`` (the object settles in the grasp),
then the robot's own check that they stopped on something; lift: the
plan's lift; hold: the arm held still for ``hold_time`` (the robot's time), then the robot's
own verdict: some finger still stopped short of its command (an object between them), none
that held the object closed most of its shortfall (slip_fraction), and no fingertip that
pressed on it moved more than ``slip_tip_travel`` in the hand since the close (the object
took it along).

The verdict uses only what the robot senses. A simulator's ground truth (did the object
really rise, did it slip) is the experiment harness's business, outside the sequence.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from ar601m_grasp.errors import GraspError, InvalidInputError, check_finite
from ar601m_grasp.grasp.hand import HandKinematics
from ar601m_grasp.perception import Handle
from ar601m_grasp.pipeline.config import PipelineConfig
from ar601m_grasp.pipeline.robot import FingerState, GraspRobot, MotionResult
from ar601m_grasp.pipeline.selection import (
    STAGES,
    HandleSelection,
    StageError,
    across_the_other_side,
)
from ar601m_grasp.pipeline.slip_view import (
    ObjectView,
    ViewSlip,
    floor_plane,
    object_view,
    view_slip,
)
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

# A motion's progress counts up to this share of its stage, so the grasp's fraction is 1
# only when it has ended.
MAX_MOTION_SHARE = 0.99
# The fingers the squeeze presses further: the pinch.
PINCH_FINGERS = ('thumb', 'index')
MM = 1e3  # metres to millimetres, for messages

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


def closing(names: tuple[str, ...], command: np.ndarray, close_time: float,
            settle_time: float) -> Trajectory:
    """The close as one hand trajectory: the fingers ``names`` reach ``command`` (n,) [rad] at
    ``close_time`` [s] and are held there for ``settle_time`` [s] more. The held last point is
    the settle: a FollowJointTrajectory goal ends once its last point's time has passed and
    the fingers have stopped, so without it the close ended as soon as the fingers stopped on
    the object, while the object was still settling in the grasp (vitamin box seed 17 then
    left the hand in the hold)."""
    if settle_time <= 0.0:
        return Trajectory.hold(names, command, close_time)
    return Trajectory(tuple(names), np.array([close_time, close_time + settle_time]),
                      np.vstack([command, command]).astype(float))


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
    of its command [rad] after closing and after the hold, how far each fingertip moved in the
    palm frame between the two [m] (hand kinematics of the measured angles), and the verdict
    drawn from them."""

    short_after_close: tuple[float, ...]
    short_after_hold: tuple[float, ...]
    holding: bool
    tip_travel: tuple[float, ...] = ()
    view: ViewSlip | None = None


@dataclass(frozen=True)
class Attempt:
    """A grasp attempt that failed and was followed by another: its number (1 = the first),
    the stage that failed, why, and the index of its handle among those detected."""

    number: int
    stage: str
    reason: str
    handle_index: int


@dataclass(frozen=True, eq=False)
class GraspOutcome:
    """What one run of the sequence did.

    success: the robot's own verdict (every stage passed); failed_stage: '' on success;
    canceled: the caller stopped it; handles, handle, target, candidate, fingers, plan,
    close_active: what each stage chose (None where it did not get that far); records: each
    stage run, in order (a fallback or a regrasp runs stages again); stage_times: wall time
    per stage [s], summed over the runs; hold: the robot's hold evidence (None before
    'close' ended); attempts: each failure that was followed by another try (another handle
    before motion, another palm pose after backing out), in order.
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
    attempts: tuple[Attempt, ...] = ()


class _RegraspError(StageError):
    """The robot's own senses say the grasp failed in motion: back out and try again."""

    def __init__(self, stage: str, reason: str, T_base_palm: np.ndarray,
                 handle_index: int) -> None:
        super().__init__(stage, reason)
        self.T_base_palm, self.handle_index = T_base_palm, handle_index


# The handle kinds the camera's slip sense judges: it measures the move of the handle's
# centre, the mass centre of a box (a carton of liquid) but not of a handle beside a body (a
# ladle's, 5 cm from it: a ladle that held, its handle centre seen to move 27 mm, was
# regrasped and lost; tuned bench seed 5).
SLIP_VIEW_KINDS = ('box',)

# A retreat whose first point lies farther than this from the arm [rad] is delayed so that
# the arm first moves there at 1 / RETREAT_LEAD_FACTOR of its speed limits.
START_MATCH_RAD = 0.01
RETREAT_LEAD_FACTOR = 2.0

# Two palm poses closer than this are the same one, for not trying it again [m, rad].
SAME_POSE_DISTANCE_M = 0.01
SAME_POSE_ANGLE_RAD = 0.2


def _same_pose(T_a: np.ndarray, T_b: np.ndarray) -> bool:
    """Whether two palm poses (4, 4) are within SAME_POSE_DISTANCE_M and SAME_POSE_ANGLE_RAD."""
    if np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) > SAME_POSE_DISTANCE_M:
        return False
    cosine = (np.trace(T_a[:3, :3].T @ T_b[:3, :3]) - 1.0) / 2.0
    return float(np.arccos(np.clip(cosine, -1.0, 1.0))) <= SAME_POSE_ANGLE_RAD


@dataclass(frozen=True, eq=False)
class _View:
    """One camera view of the grasped object for the slip sense: its points in the palm frame,
    the handle's centre and the table's plane there (those of the view after the close), and
    the frame's stamp [s, the robot's clock]."""

    view: ObjectView
    centre_palm: np.ndarray
    floor_palm: tuple[np.ndarray, float]
    stamp: float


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
        self.hand = HandKinematics.from_model(model)  # fingertips for the slip sense (~2 ms)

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
        self.current_stage = ''
        self.feedback_lock = threading.Lock()
        self.attempts: list[Attempt] = []  # what failed before the final try

    @contextmanager
    def stage(self, name: str, detail: str) -> Iterator[dict[str, str]]:
        """Time a stage, report it, record how it ended, and turn a GraspError inside it into
        StageError."""
        if self.should_cancel():
            raise _CanceledError(name)
        if self.deadline is not None and time.monotonic() > self.deadline:
            reason = 'the grasp ran out of time before this stage began'
            self.records.append(StageRecord(name, False, reason, 0.0))
            raise StageError(name, reason)
        with self.feedback_lock:
            self.current_stage = name
            if name in STAGES:  # a retreat keeps the fraction where the failure left it
                self.fraction = max(self.fraction, STAGES.index(name) / len(STAGES))
            if self.on_stage is not None:
                self.on_stage(name, detail, self.fraction)
        note = {'message': ''}
        begin = time.perf_counter()

        def record(success: bool, message: str) -> None:
            seconds = time.perf_counter() - begin
            self.times[name] = self.times.get(name, 0.0) + seconds
            self.records.append(StageRecord(name, success, message, seconds))

        try:
            yield note
        except _CanceledError:
            record(False, 'canceled')
            raise
        except StageError as exc:
            record(False, exc.reason)
            raise
        except GraspError as exc:  # a bad cloud, a handle the hand cannot take, no answer
            if self.should_cancel():  # a wait that ended because of the cancel
                record(False, 'canceled')
                raise _CanceledError(name) from exc
            record(False, str(exc))
            raise StageError(name, str(exc)) from exc
        record(True, note['message'])

    def execute(self) -> GraspOutcome:
        try:
            self._stages()
        except _CanceledError as exc:
            if not self.records or self.records[-1].stage != exc.stage:
                self.records.append(StageRecord(exc.stage, False, 'canceled', 0.0))
            return self._outcome(False, exc.stage, f'{exc.stage}: canceled', canceled=True)
        except StageError as exc:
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
            hold=c.get('hold'), attempts=tuple(self.attempts))

    # --- the stages -----------------------------------------------------------------------
    def _stages(self) -> None:
        """Attempts until one holds: each perceives anew, plans (falling back over handles and
        palm candidates) and moves; a grasp that closes on nothing or loses the object is
        backed out of and tried again with another palm pose, up to max_attempts."""
        config, c = self.config, self.chosen
        excluded: list[np.ndarray] = []  # palm poses that closed on nothing or lost the object
        for attempt in range(1, config.max_attempts + 1):
            c['attempt'] = attempt
            try:
                self._attempt(excluded)
                return
            except _RegraspError as failure:
                self.attempts.append(Attempt(attempt, failure.stage, failure.reason,
                                             failure.handle_index))
                excluded.append(failure.T_base_palm)
                if attempt == config.max_attempts:
                    raise StageError(failure.stage, f'{failure.reason} (attempt {attempt} of '
                                                    f'{config.max_attempts})') from failure
                self._retreat(failure.stage)

    def _attempt(self, excluded: list[np.ndarray]) -> None:
        config, c = self.config, self.chosen
        with self.stage('perceive', "detecting handles in the robot's latest cloud") as note:
            cloud = self.robot.latest_cloud()
            c['cloud_stamp'] = cloud.stamp
            c['handles'] = list(self.solvers.detect(cloud))
            note['message'] = f"{len(c['handles'])} handle(s)"
        with self.stage('select', f"{len(c['handles'])} handle(s)") as note:
            order = self.selection.candidates(c['handles'])
            if not config.try_other_handles:
                order = order[:1]
            note['message'] = (f'{len(order)} handle(s) to try, first a {order[0].kind} at '
                               f'{np.round(order[0].center, 3).tolist()} m')
        # Each handle as detected, best first; then, with the fallback, each box across its
        # other side (selection.across_the_other_side): tried only where all else failed.
        tries = [(h, _index_of(c['handles'], h)) for h in order]
        if config.try_other_handles:
            tries += [(turned, index) for h, index in tries
                      if (turned := across_the_other_side(h)) is not None]
        began = time.monotonic()
        for k, (handle, index) in enumerate(tries):
            try:
                self._prepare(handle, excluded)
                c['handle_index'] = index
                break
            except StageError as failure:
                self.attempts.append(Attempt(c['attempt'], failure.stage, failure.reason,
                                             index))
                spent = time.monotonic() - began
                last = k == len(tries) - 1
                if last or spent > config.fallback_budget:
                    if k > 0:
                        why = 'no other handle' if last else (
                            f'the fallback budget of {config.fallback_budget} s is spent')
                        raise StageError(failure.stage, f'{failure.reason} ({k + 1} handles '
                                                        f'tried; {why})') from failure
                    raise
        self._move_and_judge(c['handle'])

    def _prepare(self, handle: Handle, excluded: list[np.ndarray]) -> None:
        """target, fingers and plan for ``handle``; StageError when one fails."""
        config, model, c = self.config, self.model, self.chosen
        c['handle'] = handle
        for key in ('target', 'fingers', 'plan', 'candidate'):
            c.pop(key, None)
        with self.stage('target', 'computing the palm target') as note:
            q_arm = check_finite('arm joints', self.robot.arm_positions(),
                                 shape=(model.n_arm,))
            target = c['target'] = self.solvers.hand_target(handle, q_arm)
            reachable = tuple(p for p in target.reachable
                              if not any(_same_pose(p.T_base_palm, T) for T in excluded))
            if not reachable:
                tried = f' ({len(excluded)} tried before)' if excluded else ''
                raise StageError('target', f'no reachable palm pose{tried}: {target.message}')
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

    def _move_and_judge(self, handle: Handle) -> None:
        config, model, c = self.config, self.model, self.chosen
        plan, target, candidate = c['plan'], c['target'], c['candidate']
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
            self._move('close', closing(hand, close, config.close_time, config.settle_time))
            closed = self.robot.finger_state()
            short_close = self._short_of(close, closed)
            c['hold'] = HoldSense(short_close, (), False)
            if config.check_contact and not self._touching(short_close):
                raise _RegraspError('close', f'the fingers closed on nothing: they stopped '
                                             f'{_rad(short_close)} short of their command '
                                             f'(none by {config.contact_margin} rad or more)',
                                    candidate.T_base_palm, c.get('handle_index', 0))
            note['message'] = f'fingers closed, stopped {_rad(short_close)} short'
            view_before = self._view(handle, closed) if config.slip_view and \
                handle.kind in SLIP_VIEW_KINDS else None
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
            held = self.robot.finger_state()
            short_hold = self._short_of(close, held)
            travel = self._tip_travel(closed, held)
            slipped = self._slipped(short_close, short_hold)
            moved = self._moved(short_close, travel)
            touching = self._touching(short_hold)
            view = None
            if view_before is not None and touching:
                after = self._view(handle, held, view_before)
                if after is not None:
                    view = view_slip(view_before.view, after.view, view_before.centre_palm)
            seen = view is not None and view.known and view.distance > config.slip_view_distance
            holding = touching and not slipped and not moved and not seen
            c['hold'] = HoldSense(short_close, short_hold, holding, travel, view)
            if not holding:
                why = ('the object left the hand' if not touching else
                       f'{slipped} closed further during the hold: the object moved in the hand'
                       if slipped else
                       f'the tip of {moved} moved {_mm(travel)} in the hand during the lift and '
                       f'the hold (slip_tip_travel {config.slip_tip_travel * MM:.0f} mm): the '
                       'object moved in the hand' if moved else
                       f'the camera saw the object move {view.distance * MM:.0f} mm in the hand '
                       f'during the lift and the hold (slip_view_distance '
                       f'{config.slip_view_distance * MM:.0f} mm)' if view is not None else '')
                raise _RegraspError('hold', f'{why}: after the hold the fingers stopped '
                                            f'{_rad(short_hold)} short of their command (after '
                                            f'the close {_rad(short_close)})',
                                    candidate.T_base_palm, c.get('handle_index', 0))
            seen_note = '' if view is None else (
                f', the camera saw it move {view.distance * MM:.1f} mm' if view.known else
                f', the camera could not tell ({view.message})')
            note['message'] = c['verdict'] = (
                f'held {config.hold_time:.1f} s: the fingers stay {_rad(short_hold)} short of '
                f'their command, their tips moved {_mm(travel)}{seen_note}')
        if c['attempt'] > 1:
            c['verdict'] += f' (attempt {c["attempt"]})'

    def _view(self, handle: Handle, fingers: FingerState,
              reference: _View | None = None) -> _View | None:
        """The object as the camera sees it now in the palm frame (slip_view), or None when
        the robot's latest frame is no newer than the one before (the perceived one, or
        ``reference``'s: it cannot show what the motion since did) or carries no points (a
        robot whose detector reads the camera itself, ros.graph_robot). With ``reference``
        (the view after the close) its handle centre and table plane are used."""
        cloud = self.robot.latest_cloud()
        points = np.asarray(cloud.points, dtype=float)
        last = self.chosen.get('cloud_stamp', 0.0) if reference is None else reference.stamp
        if points.size == 0 or not cloud.stamp > last:
            return None
        q_arm = check_finite('arm joints', self.robot.arm_positions(),
                             shape=(self.model.n_arm,))
        T_base_palm = self.model.forward_kinematics(q_arm)
        if reference is None:
            R, t = T_base_palm[:3, :3], T_base_palm[:3, 3]
            centre = R.T @ (np.asarray(handle.center, dtype=float) - t)
            floor = floor_plane(handle, T_base_palm)
        else:
            centre, floor = reference.centre_palm, reference.floor_palm
        view = object_view(points, T_base_palm, fingers.positions, hand=self.sequence.hand,
                           handle=handle, centre_palm=centre, floor_palm=floor)
        return _View(view, centre, floor, float(cloud.stamp))

    def _retreat(self, failed_stage: str) -> None:
        """Back out the way the grasp came, so that the next attempt starts from where this
        began: after a failed hold the lift reversed with the hand still closed (the object
        is set down where it stood), then the hand opened to its approach shape and the
        approach reversed. Opening first let go of a lifted box 0.13 m above the table; it
        fell over and the next attempt found no palm pose for it (vitamin box seeds 202 and
        207 of the raw draws). Where the robot's sense says the object already left the
        hand, the hand opens first: the closed hand would come down on it."""
        c, hand = self.chosen, self.model.finger_active_names
        plan, target = c['plan'], c['target']
        with self.stage('retreat', f'{failed_stage} failed: opening the hand, backing out') \
                as note:
            missed = []

            def back(motion: Trajectory) -> None:
                # Backing out only has to get clear: an arm that ends near, not within its
                # goal tolerance (it rubbed the object on the way) is where the next attempt
                # plans from (a cup's retreat once ended 0.047 rad off, which ended the grasp
                # instead of its next attempt).
                miss = self._move('retreat', self._from_here(motion.reversed()),
                                  accept_goal_miss=True)
                if miss:
                    missed.append(miss)

            # Opening moves the fingers as far as closing did: in close_time, not in the
            # preshape's (0.5 s from closed asked 3 rad/s of the fingers and was refused).
            opening = Trajectory.hold(hand, target.preshape_active, self.config.close_time)
            hold = c.get('hold')
            # An object that left the hand fell back below it: the lift reversed with the hand
            # closed drove the fist onto it (mug draw 208: the thumb on its rim with 87 N, the
            # wrist 0.15 rad behind: the retreat blocked and ended the grasp). Open first.
            dropped = failed_stage == 'hold' and hold is not None and \
                not self._touching(hold.short_after_hold)
            if dropped:
                self._move('retreat', opening)
            if failed_stage == 'hold' and plan.lift is not None:
                back(plan.lift)
            if not dropped:
                self._move('retreat', opening)
            back(plan.approach)
            note['message'] = 'backed out to the start; perceiving again' + (
                f' (ended near its goal: {"; ".join(missed)})' if missed else '')

    def _from_here(self, motion: Trajectory) -> Trajectory:
        """An arm ``motion`` started from where the arm is: when its first point lies more
        than START_MATCH_RAD away (the arm sagged under the load in the hold: the large
        carton's wrist lay 0.08-0.09 rad from the lift's end, and a first point at t = 0 that
        far is rejected), its points are delayed so that the robot first moves there, at
        1 / RETREAT_LEAD_FACTOR of the joints' speed limits (a later first point is approached
        from the current state, as joint_trajectory_controller does)."""
        model = self.model
        if tuple(motion.joint_names) != tuple(model.arm_joint_names):
            return motion
        current = check_finite('arm joints', self.robot.arm_positions(), shape=(model.n_arm,))
        jump = np.abs(motion.positions[0] - current)
        if jump.max() <= START_MATCH_RAD:
            return motion
        lead = RETREAT_LEAD_FACTOR * float(np.max(jump / model.arm_velocity_limit))
        return Trajectory(motion.joint_names, motion.times + lead, motion.positions,
                          motion.velocities, motion.accelerations)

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

    def _move(self, stage: str, trajectory: Trajectory, *, accept_goal_miss: bool = False) -> str:
        """Run ``trajectory`` on the robot; StageError when it fails, except (with
        ``accept_goal_miss``) a motion that ran to its end and missed only its goal tolerance
        (outcome 'goal'), whose message is returned ('' otherwise)."""
        on_stage = self.on_stage

        def progress(fraction: float) -> None:
            # Called from the robot's threads (a ROS action's feedback): under the lock, and
            # only while this motion's stage is the current one, so the feedback keeps its
            # order; the grasp's fraction never goes back and reaches 1 only at the end.
            if on_stage is None:
                return
            with self.feedback_lock:
                if stage != self.current_stage:
                    return
                if stage in STAGES:
                    done = (STAGES.index(stage) + float(np.clip(fraction, 0.0, MAX_MOTION_SHARE))
                            ) / len(STAGES)
                    self.fraction = max(self.fraction, done)
                on_stage(stage, f'{fraction:.0%} of the motion done', self.fraction)

        result: MotionResult = self.robot.execute(trajectory, progress=progress,
                                                  should_cancel=self.should_cancel)
        if not result.success:
            if result.outcome == 'cancelled' and self.should_cancel():
                raise _CanceledError(stage)
            if accept_goal_miss and result.outcome == 'goal':
                return result.message
            raise StageError(stage, f'{result.outcome}: {result.message}')
        return ''

    def _short_of(self, command: np.ndarray, state: FingerState) -> tuple[float, ...]:
        """How far each finger stopped short of ``command`` (n,) [rad], in model order."""
        names = self.model.finger_names
        positions = check_finite('finger positions', state.positions, shape=(len(names),))
        return tuple(float(command[i] - positions[i]) for i in range(len(names)))

    def _slipped(self, short_close: tuple[float, ...], short_hold: tuple[float, ...]) -> str:
        """The fingers (names, '' if none) that the object held after the close and that lost
        more than ``slip_fraction`` of that shortfall by the end of the hold: the object moved
        between them (a cup turning in the pinch let the thumb close from 0.48 to 0.00 rad
        short, 99.8 % of it, while the index still touched, and slipped 33 mm). Only fingers
        held firmly (slip_min_shortfall) count: on the ladle a middle finger 0.044 rad short
        after the close reached its command in a hold that held (11 mm slip), and on another a
        ring
        finger lost 51 % of its 0.16 rad in a hold that held: so more than 80 % by default."""
        config = self.config
        firm = max(config.contact_margin, config.slip_min_shortfall)
        moved = [name for name, c, h in zip(self.model.finger_names, short_close, short_hold)
                 if c >= firm and h < (1.0 - config.slip_fraction) * c]
        return ', '.join(moved)

    def _tip_travel(self, before: FingerState, after: FingerState) -> tuple[float, ...]:
        """How far each fingertip (model order) moved in the palm frame between two finger
        states [m]: the hand's kinematics of the measured active angles."""
        names = self.model.finger_names
        a = check_finite('finger positions', before.positions, shape=(len(names),))
        b = check_finite('finger positions', after.positions, shape=(len(names),))
        return tuple(float(np.linalg.norm(np.diff(finger.tip_points(np.array([a[i], b[i]])),
                                                  axis=0)))
                     for i, finger in enumerate(self.sequence.hand.fingers))

    def _moved(self, short_close: tuple[float, ...], travel: tuple[float, ...]) -> str:
        """The fingers (names, '' if none) that the object held firmly after the close (as in
        ``_slipped``) and whose tips then moved more than ``slip_tip_travel`` in the hand: the
        object moved and took them along. A box turning or sliding in the pinch leaves the
        fingers' shortfall nearly as it was (the large carton: the thumb pushed 0.08 rad open,
        the index 0.19 rad further closed, their tips 9 and 27 mm, while the carton slipped 29
        mm). Measured on the tuned bench (seeds 0-19, 99 holds that held): tips moved 1.6 mm
        at the median, at most 9.9 mm; a middle finger grazing at 0.07 rad short that then
        reached its command moved 11 mm in a hold that held, hence firm fingers only."""
        config = self.config
        firm = max(config.contact_margin, config.slip_min_shortfall)
        moved = [name for name, c, t in zip(self.model.finger_names, short_close, travel)
                 if c >= firm and t > config.slip_tip_travel]
        return ', '.join(moved)

    def _touching(self, short: tuple[float, ...]) -> bool:
        """Some finger stopped at least contact_margin short of its command: the object holds
        it (a finger that closes on nothing reaches its command). On a thin-walled cup the
        index reached its command at the rim while the thumb stopped 0.44-0.47 rad short, so
        one finger is evidence enough."""
        return bool(short) and max(short) >= self.config.contact_margin


def _index_of(handles: list[Handle], handle: Handle) -> int:
    """The position of ``handle`` (the same object) among the detected ``handles``."""
    return next(i for i, h in enumerate(handles) if h is handle)


def _rad(values: tuple[float, ...]) -> str:
    return '(' + ', '.join(f'{v:.3f}' for v in values) + ') rad'


def _mm(values: tuple[float, ...]) -> str:
    return '(' + ', '.join(f'{v * MM:.1f}' for v in values) + ') mm'
