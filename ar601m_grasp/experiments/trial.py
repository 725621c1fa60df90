"""run_trial: one grasp in simulation, scored by the simulator's ground truth.

The grasp is the product's sequence (pipeline.sequence) on a SimRobot with the in-process
solvers; it judges itself by what the robot senses. This harness watches the world as well
and scores the trial by OBJECTS.md's criterion (lifted 0.10 m, held 2 s, slip under 0.02 m in
the palm), from the object's true pose: ``success`` is that score, ``robot_verdict`` the
sequence's own, and the bench counts where they disagree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.experiments.poses import GraspableCheck, ViewCheck, camera_view
from ar601m_grasp.perception import Handle
from ar601m_grasp.pipeline.config import PipelineConfig
from ar601m_grasp.pipeline.selection import HandleSelection
from ar601m_grasp.pipeline.sequence import GraspOutcome, GraspSequence, StageCallback
from ar601m_grasp.pipeline.solvers import LocalSolvers
from ar601m_grasp.sim.config import LiftCriterion
from ar601m_grasp.sim.lift import ground_truth
from ar601m_grasp.sim.placement import TablePose
from ar601m_grasp.sim.robot import SimRobot
from ar601m_grasp.sim.world import SimWorld

if TYPE_CHECKING:  # the recorder pulls in the ROS messages: only a recorded trial needs them
    from ar601m_grasp.experiments.trial_recording import TrialRecorder

# A failed grasp whose object had moved more than this when the hand arrived is blamed on
# the approach [m].
PUSH_TOLERANCE_M = 0.01


@dataclass(frozen=True)
class TrialResult:
    """One simulated grasp trial.

    success: the ground-truth lift check passed; failed_stage: the stage to blame ('' on
    success); message: what happened; robot_verdict: the sequence's own verdict (from the
    robot's senses); handle: the grasped handle (None before 'select'); lift_height: lowest
    object rise over the hold [m] (NaN if never lifted); slip: largest object motion in the
    palm over the hold [m] (NaN if not reached); force_closure, epsilon: the finger solver's
    verdict (None before 'fingers'); stage_times: wall time per stage [s]; object_source,
    pose: what was grasped where; rejected_draws: random poses drawn before this one and
    turned down (out of the camera's view, or with ``graspable`` no grasp pose there:
    experiments.poses); attempts: grasps tried in motion (approaches made: 1 + the regrasps).
    """

    success: bool
    failed_stage: str
    message: str
    handle: Handle | None
    lift_height: float
    slip: float
    force_closure: bool | None
    epsilon: float | None
    stage_times: Mapping[str, float]
    object_source: str = ''
    pose: TablePose | None = None
    rejected_draws: int = 0
    robot_verdict: bool = False
    attempts: int = 0

    @property
    def verdicts_disagree(self) -> bool:
        """The robot's own verdict differs from the ground truth's."""
        return self.robot_verdict != self.success

    def to_dict(self) -> dict:
        """A JSON-ready summary (numbers rounded)."""
        handle = None if self.handle is None else {
            'kind': self.handle.kind, 'center': np.round(self.handle.center, 4).tolist(),
            'axis': np.round(self.handle.axis, 4).tolist(),
            'radius': round(float(self.handle.radius), 5),
            'extent': round(float(self.handle.extent), 4)}

        def number(value: float | None) -> float | None:
            return None if value is None or not np.isfinite(value) else round(float(value), 5)

        pose = None if self.pose is None else {'x': self.pose.x, 'y': self.pose.y,
                                               'yaw': self.pose.yaw}
        return {'success': self.success, 'failed_stage': self.failed_stage or None,
                'message': self.message, 'robot_verdict': self.robot_verdict,
                'object': self.object_source, 'pose': pose,
                'handle': handle, 'lift_height': number(self.lift_height),
                'slip': number(self.slip), 'force_closure': self.force_closure,
                'epsilon': number(self.epsilon), 'attempts': self.attempts,
                'stage_times': {k: round(v, 4) for k, v in self.stage_times.items()}}


class _GroundTruthWatch:
    """Reads the world's ground truth at the stage boundaries the sequence reports, and over
    the hold (a step hook), for scoring."""

    def __init__(self, world: SimWorld, criterion: LiftCriterion) -> None:
        self.world, self.criterion = world, criterion
        self.pushed = 0.0
        self.attempt_start: np.ndarray | None = None  # the object's pose when perceived (4, 4)
        self.in_hand: bool | None = None
        self.palm_before_lift = math.nan
        self.palm_rise = math.nan
        self.object_rise = math.nan
        self.hold: list[tuple[float, float]] = []  # (lift height, slip) per step
        self._watching = False
        self._seen_stages: set[str] = set()

    def on_stage(self, stage: str, _detail: str, _fraction: float) -> None:
        world = self.world
        if stage == 'perceive' and self._seen(stage):  # a new attempt after a regrasp
            self.stop()
            self.__init__(world, self.criterion)  # type: ignore[misc]
            self._seen(stage)
        if stage == 'perceive' and self.attempt_start is None and world.object_body is not None:
            # The push is the approach's own: from where this attempt saw the object, not from
            # where the scene placed it (a first attempt that dropped the saucepan left it 0.24
            # m away, and the second attempt's slip was blamed on a push of 0.24 m).
            self.attempt_start = world.object_pose()
        if stage == 'close' and not self._seen(stage):
            rest = world.T_base_object_rest if self.attempt_start is None else \
                self.attempt_start
            now = world.object_pose()
            self.pushed = 0.0 if rest is None else float(np.linalg.norm(now[:3, 3]
                                                                        - rest[:3, 3]))
        elif stage == 'lift' and not self._seen(stage):
            self.in_hand = ground_truth(world).in_hand
            self.palm_before_lift = float(world.palm_pose()[2, 3])
        elif stage == 'hold' and not self._seen(stage):
            truth = ground_truth(world)
            self.object_rise = truth.lift_height
            self.palm_rise = float(truth.T_base_palm[2, 3] - self.palm_before_lift)
            if world.T_palm_object_grasp is None:
                world.mark_grasp()  # slip from here when no grasp closed on the object
            self.hold.append((truth.lift_height, truth.slip))
            self._watching = True
            world.hooks.append(self)

    def _seen(self, stage: str) -> bool:
        """Whether ``stage`` was reported before (feedback repeats during motions)."""
        seen = stage in self._seen_stages
        self._seen_stages.add(stage)
        return seen

    # A StepHook over the hold: the ground truth after every step.
    def before_step(self, world: SimWorld) -> None:
        pass

    def after_step(self, world: SimWorld) -> bool:
        truth = ground_truth(world)
        self.hold.append((truth.lift_height, truth.slip))
        return not self._watching

    def stop(self) -> None:
        self._watching = False
        if self in self.world.hooks:
            self.world.hooks.remove(self)

    def verdict(self) -> tuple[bool, str, float, float]:
        """(held, why, lowest rise [m], largest slip [m]) over the hold, OBJECTS.md's rule."""
        criterion = self.criterion
        if not self.hold:
            return False, 'the hold was not reached', math.nan, math.nan
        held_time = (len(self.hold) - 1) * self.world.time_step
        lowest = min(h for h, _ in self.hold)
        worst = max(s for _, s in self.hold)
        if lowest < criterion.min_lift:
            return False, (f'ground truth: lift height {lowest:.3f} m < {criterion.min_lift} m '
                           'during the hold'), lowest, worst
        if worst > criterion.max_slip:
            return False, (f'ground truth: slip {worst:.3f} m > {criterion.max_slip} m relative '
                           'to the palm'), lowest, worst
        if held_time + 1e-9 < criterion.hold_time:
            return False, (f'ground truth: held only {held_time:.2f} s '
                           f'(< {criterion.hold_time} s)'), lowest, worst
        return True, (f'ground truth: lifted >= {lowest:.3f} m for {held_time:.2f} s, slip '
                      f'{worst:.4f} m'), lowest, worst


def score(outcome: GraspOutcome, watch: _GroundTruthWatch, push_tolerance: float
          ) -> tuple[bool, str, str]:
    """(success, stage to blame, message) of a finished sequence by the ground truth."""
    held, why, _, _ = watch.verdict()
    robot = 'robot: ' + outcome.message
    if held:
        return True, '', f'{why}; {robot}'
    motion_failure = outcome.failed_stage in ('perceive', 'select', 'target', 'fingers',
                                              'plan') or (
        outcome.failed_stage in ('approach', 'lift') and not outcome.success)
    if motion_failure:
        return False, outcome.failed_stage, outcome.message
    if watch.pushed > push_tolerance:
        return False, 'approach', (f'the approach pushed the object {watch.pushed:.3f} m (> '
                                   f'{push_tolerance} m) before the fingers closed; {why}; '
                                   f'{robot}')
    if watch.in_hand is False or outcome.failed_stage == 'close':
        return False, 'close', f'the closed hand does not touch the object; {why}; {robot}'
    if outcome.failed_stage == 'hold' and not watch.hold:
        return False, 'hold', outcome.message
    if watch.object_rise < watch.criterion.min_lift:
        return False, 'lift', (f'the object rose {watch.object_rise:.3f} m while the palm rose '
                               f'{watch.palm_rise:.3f} m; {why}; {robot}')
    return False, 'hold', f'{why}; {robot}'


def run_trial(source: str, *, pose: TablePose | None = None, seed: int | None = None,
              solvers: LocalSolvers | None = None, config: PipelineConfig | None = None,
              selection: HandleSelection | None = None, noise_seed: int = 0,
              record: dict | None = None, graspable: bool = False,
              recorder: TrialRecorder | None = None) -> TrialResult:
    """One grasp in simulation of ``source`` (a shipped name or an object URDF).

    Args:
        pose: a TablePose (x, y, yaw) in base_link; else ``seed``: a random pose from the
            object's reachable region, drawn again until the object is wholly in the
            camera's view (experiments.poses.ViewCheck; with ``graspable``, until our own
            grasp search finds a grasp there: GraspableCheck); else the object's default
            pose.
        solvers: the in-process stages (default: new ones on the shipped robot).
        config: the sequence's parameters.
        noise_seed: seed of the Kinect's noise.
        record: if given, filled for pictures: 'depth_before' and 'depth_after' (H, W) [m],
            'points_base' (N, 3) [m], and 'outcome' (the GraspOutcome).
        recorder: if given, the grasp is written into its MCAP recording as the ROS graph
            would publish it (experiments.trial_recording), from the placed scene on.
    Raises:
        InvalidInputError / ObjectUrdfError: a bad object or pose (nothing was tried).
    """
    from ar601m_grasp.sim.scene import SceneRequest, reset_scene

    if pose is not None and seed is not None:
        raise InvalidInputError('give a pose or a seed, not both')
    solvers = solvers or LocalSolvers()
    config = config or PipelineConfig()
    criterion = LiftCriterion(hold_time=config.hold_time)
    sequence = GraspSequence(solvers.model, solvers, config)
    with SimWorld(solvers.model) as world:
        pose_check: GraspableCheck | ViewCheck | None = None
        if seed is not None:
            pose_check = GraspableCheck(solvers, source) if graspable else \
                ViewCheck(camera_view(world), source, world.scene.table)
        placed = reset_scene(world, SceneRequest(source, pose=pose, seed=seed),
                             accept=pose_check)
        rejected = 0 if pose_check is None else pose_check.rejected
        robot = SimRobot(world, np.random.default_rng(noise_seed))
        robot.latest_cloud()  # the frame the grasp sees, taken (and timed) before it starts
        times = {'capture': robot.capture_seconds}
        if record is not None:
            record['points_base'] = robot.latest_cloud().points
            record['depth_before'] = _depth(world)
        watch = _GroundTruthWatch(world, criterion)
        on_stage: StageCallback = watch.on_stage
        if recorder is not None:
            robot = recorder.start(world, robot)
            on_stage = _both(watch.on_stage, recorder.on_stage)
        outcome = None
        try:
            outcome = sequence.run(robot, selection, on_stage=on_stage)
        finally:
            watch.stop()
            if recorder is not None:
                recorder.finish(outcome)
        times.update(outcome.stage_times)
        if record is not None:
            record['outcome'] = outcome
            record['depth_after'] = _depth(world)
    success, stage, message = score(outcome, watch, PUSH_TOLERANCE_M)
    _, _, lowest, worst = watch.verdict()
    fingers = outcome.fingers
    return TrialResult(
        success=success, failed_stage=stage, message=message, handle=outcome.handle,
        lift_height=lowest, slip=worst,
        force_closure=None if fingers is None else bool(fingers.force_closure),
        epsilon=None if fingers is None else float(fingers.epsilon),
        stage_times=MappingProxyType(times), object_source=source, pose=placed.pose,
        rejected_draws=rejected, robot_verdict=outcome.success,
        attempts=sum(r.stage == 'approach' for r in outcome.records))


def _both(first: StageCallback, second: StageCallback) -> StageCallback:
    """A stage callback that calls ``first``, then ``second``."""
    def on_stage(stage: str, detail: str, fraction: float) -> None:
        first(stage, detail, fraction)
        second(stage, detail, fraction)
    return on_stage


def _depth(world: SimWorld) -> np.ndarray:
    """A noise-free depth image [m] of the head camera, for pictures."""
    from ar601m_grasp.sim.kinect import KinectConfig, render_depth

    return render_depth(world.client, world.camera_pose_world(), KinectConfig(noise=False))

