"""SimRobot: the in-process PyBullet world as a GraspRobot (pipeline.robot).

The grasp sequence sees what a real robot would give it: a Kinect frame in base_link, the
joints, and motions that end done, blocked, in collision or cancelled. The world's ground
truth (object poses, contacts) is not part of that interface; the experiment harness reads it
from the world directly.
"""

from __future__ import annotations

import time

import numpy as np

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.pipeline.robot import (
    CancelCheck,
    Cloud,
    FingerState,
    MotionResult,
    ProgressCallback,
)
from ar601m_grasp.robot.model import AR601M_CAMERA_FRAME
from ar601m_grasp.robot.trajectory import Trajectory
from ar601m_grasp.sim.config import ExecutionConfig
from ar601m_grasp.sim.execution import TrajectoryFollower, start_following
from ar601m_grasp.sim.kinect import SimulatedKinect
from ar601m_grasp.sim.world import SimWorld

# Progress is reported every this much simulated time [s] (a few times a second even when
# the simulation runs at real time).
PROGRESS_PERIOD_S = 0.1
# A motion whose simulation takes longer than this much wall time is cancelled [s].
MOTION_WALL_TIMEOUT_S = 30.0


def capture_cloud_base(world: SimWorld, rng: np.random.Generator | None,
                       kinect: SimulatedKinect | None = None) -> np.ndarray:
    """One simulated Kinect frame of ``world`` as points (H*W, 3) [m] in base_link (NaN where
    no return), from the head camera's pose in the world (noise on unless ``kinect`` says)."""
    kinect = kinect or SimulatedKinect()
    _, cloud_optical = kinect.capture(world.client, world.camera_pose_world(), rng)
    T_base_optical = world.link_pose(AR601M_CAMERA_FRAME)
    points = cloud_optical.reshape(-1, 3).astype(np.float64)
    return points @ T_base_optical[:3, :3].T + T_base_optical[:3, 3]


class SimRobot:
    """A SimWorld behind the GraspRobot interface.

    Args:
        world: the simulated world (robot, table, object).
        rng: the Kinect's noise source (None: a noise-free ``kinect`` is needed).
        kinect: the simulated camera (default: the Kinect v1 model, noise on).
        execution: the trajectory followers' tolerances.
        motion_wall_timeout: wall time after which a motion is cancelled [s].
    """

    base_frame = 'base_link'

    def __init__(self, world: SimWorld, rng: np.random.Generator | None, *,
                 kinect: SimulatedKinect | None = None,
                 execution: ExecutionConfig | None = None,
                 motion_wall_timeout: float = MOTION_WALL_TIMEOUT_S) -> None:
        self.world = world
        self.rng = rng
        self.kinect = kinect or SimulatedKinect()
        self.execution = execution
        self.motion_wall_timeout = motion_wall_timeout
        self._cloud: Cloud | None = None
        self._cloud_time = -1.0
        self.capture_seconds = 0.0  # wall time of the last camera frame

    def latest_cloud(self) -> Cloud:
        """A new frame when the world has moved since the last one, else the last one."""
        if self._cloud is None or self._cloud_time != self.world.time:
            begin = time.perf_counter()
            points = capture_cloud_base(self.world, self.rng, self.kinect)
            self.capture_seconds = time.perf_counter() - begin
            self._cloud = Cloud(points=points, frame_id=self.base_frame,
                                stamp=self.world.time)
            self._cloud_time = self.world.time
        return self._cloud

    def arm_positions(self) -> np.ndarray:
        return self.world.arm_positions()

    def finger_state(self) -> FingerState:
        positions, _speeds = self.world.finger_active_states()
        return FingerState(positions=positions)

    def execute(self, trajectory: Trajectory, *, progress: ProgressCallback | None = None,
                should_cancel: CancelCheck | None = None) -> MotionResult:
        try:
            follower = TrajectoryFollower(self.world, trajectory, self.execution)
            start_following(self.world, follower)
        except InvalidInputError as exc:
            return MotionResult(False, 'rejected', str(exc))
        deadline = time.perf_counter() + self.motion_wall_timeout
        report_every = max(1, int(round(PROGRESS_PERIOD_S / self.world.time_step)))
        steps = 0
        while follower.result is None:
            self.world.step()
            steps += 1
            if should_cancel is not None and should_cancel():
                follower.cancel('cancelled by the caller')
            elif time.perf_counter() > deadline:
                follower.cancel(f'the simulation of this motion took more than '
                                f'{self.motion_wall_timeout} s of wall time '
                                f'({follower.elapsed:.1f} of {follower.duration:.1f} s '
                                'simulated)')
            if progress is not None and steps % report_every == 0:
                progress(follower.progress)
        result = follower.result
        return MotionResult(result.success, result.outcome, result.message, result.duration)
