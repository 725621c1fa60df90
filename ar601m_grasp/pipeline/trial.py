"""run_trial: one grasp in simulation, from a fresh world to the lift check's verdict."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.grasp.fingers import FingerSolution
from ar601m_grasp.perception import Handle
from ar601m_grasp.pipeline.core import GraspPipeline
from ar601m_grasp.pipeline.poses import GraspableCheck
from ar601m_grasp.pipeline.selection import HandleSelection, StageError
from ar601m_grasp.sim.kinect import SimulatedKinect
from ar601m_grasp.sim.placement import TablePose
from ar601m_grasp.sim.world import SimWorld


@dataclass(frozen=True)
class TrialResult:
    """One simulated grasp trial.

    success: the lift check passed; failed_stage: the first stage that failed ('' on
    success); message: what happened; handle: the grasped handle (None before 'select');
    lift_height: lowest object rise over the hold [m] (NaN if never lifted); slip: largest
    object motion in the palm over the hold [m] (NaN if not reached); force_closure,
    epsilon: the finger solver's verdict (None before 'fingers'); stage_times: wall time per
    stage [s]; object_source, pose: what was grasped where; rejected_draws: random poses
    drawn before this one and turned down (no grasp pose there, pipeline.poses).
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
                'message': self.message, 'object': self.object_source, 'pose': pose,
                'handle': handle, 'lift_height': number(self.lift_height),
                'slip': number(self.slip), 'force_closure': self.force_closure,
                'epsilon': number(self.epsilon),
                'stage_times': {k: round(v, 4) for k, v in self.stage_times.items()}}


def run_trial(source: str, *, pose: TablePose | None = None, seed: int | None = None,
              pipeline: GraspPipeline | None = None,
              selection: HandleSelection | None = None, noise_seed: int = 0,
              record: dict | None = None, graspable: bool = True) -> TrialResult:
    """One grasp in simulation of ``source`` (a shipped name or an object URDF).

    Args:
        pose: a TablePose (x, y, yaw) in base_link; else ``seed``: a random reachable pose
            (with ``graspable``, one where a grasp pose exists: pipeline.poses); else the
            object's default pose.
        pipeline: the pipeline (default: a new one on the shipped robot).
        noise_seed: seed of the Kinect's noise.
        record: if given, filled for pictures: 'depth_before' and 'depth_after' (H, W) [m],
            'points_base' (N, 3) [m], and 'plan' (the GraspPlan, when one was made).
    Raises:
        InvalidInputError / ObjectUrdfError: a bad object or pose (nothing was tried).
    """
    from ar601m_grasp.sim.scene import SceneRequest, reset_scene

    if pose is not None and seed is not None:
        raise InvalidInputError('give a pose or a seed, not both')
    pipeline = pipeline or GraspPipeline()
    times: dict[str, float] = {}
    pose_check = GraspableCheck(pipeline, source) if graspable and seed is not None else None
    with SimWorld(pipeline.model) as world:
        placed = reset_scene(world, SceneRequest(source, pose=pose, seed=seed),
                             accept=pose_check)
        rejected = 0 if pose_check is None else pose_check.rejected
        begin = time.perf_counter()
        points_base = capture_cloud_base(world, np.random.default_rng(noise_seed))
        times['capture'] = time.perf_counter() - begin
        if record is not None:
            record['points_base'] = points_base
            record['depth_before'] = _depth(world)
        handle: Handle | None = None
        fingers: FingerSolution | None = None
        try:
            plan = pipeline.plan(points_base, world.arm_positions(), selection,
                                 stage_times=times)
            handle, fingers = plan.handle, plan.fingers
            if record is not None:
                record['plan'] = plan
            outcome = pipeline.execute_in_sim(world, plan, stage_times=times)
            if record is not None:
                record['depth_after'] = _depth(world)
        except StageError as exc:
            handle = exc.handle or handle
            fingers = exc.fingers or fingers
            return TrialResult(
                success=False, failed_stage=exc.stage, message=str(exc), handle=handle,
                lift_height=math.nan, slip=math.nan,
                force_closure=None if fingers is None else fingers.force_closure,
                epsilon=None if fingers is None else fingers.epsilon,
                stage_times=MappingProxyType(times), object_source=source, pose=placed.pose,
                rejected_draws=rejected)
        check = outcome.lift
        return TrialResult(
            success=check.success, failed_stage=outcome.failed_stage,
            message=outcome.message if check.success else
            f'{outcome.failed_stage}: {outcome.message}',
            handle=handle, lift_height=check.min_lift_height, slip=check.max_slip,
            force_closure=plan.fingers.force_closure, epsilon=plan.fingers.epsilon,
            stage_times=MappingProxyType(times), object_source=source, pose=placed.pose,
            rejected_draws=rejected)

def _depth(world: SimWorld) -> np.ndarray:
    """A noise-free depth image [m] of the head camera, for pictures."""
    from ar601m_grasp.sim.kinect import KinectConfig, render_depth

    return render_depth(world.client, world.camera_pose_world(), KinectConfig(noise=False))


def capture_cloud_base(world: SimWorld, rng: np.random.Generator | None,
                       kinect: SimulatedKinect | None = None) -> np.ndarray:
    """One simulated Kinect frame of ``world`` as points (H*W, 3) [m] in base_link (NaN where
    no return), from the head camera's pose in the world (noise on unless ``kinect`` says)."""
    from ar601m_grasp.robot.model import AR601M_CAMERA_FRAME

    kinect = kinect or SimulatedKinect()
    _, cloud_optical = kinect.capture(world.client, world.camera_pose_world(), rng)
    T_base_optical = world.link_pose(AR601M_CAMERA_FRAME)
    points = cloud_optical.reshape(-1, 3).astype(np.float64)
    return points @ T_base_optical[:3, :3].T + T_base_optical[:3, 3]
