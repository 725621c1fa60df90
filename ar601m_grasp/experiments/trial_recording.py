"""Recording an in-process trial (``ar601m-grasp trial --record``) as the ROS graph would.

A trial runs the grasp sequence on a SimRobot in this process: there is no ROS graph to
subscribe to. ``TrialRecorder`` writes the same topics the demo records from the graph, from
what the trial computes, all stamped (and logged) at the simulated time:
  - robot_description (the URDF) and tf_static (the fixed joints) once, at the start;
  - joint_states and tf (every moving joint, mimic joints included, from Pinocchio FK: the
    state_publisher's code) at ``rate`` [Hz] of simulated time, a step hook on the world;
  - each camera cloud the grasp takes (base_link, as the sequence sees it);
  - the grasp's handles and their markers (the detector's, at the cloud they came from),
    the planned arm trajectory (when 'plan' ended) and each stage as it began.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ar601m_grasp.pipeline.robot import (
    CancelCheck,
    Cloud,
    FingerState,
    MotionResult,
    ProgressCallback,
)
from ar601m_grasp.pipeline.sequence import GraspOutcome
from ar601m_grasp.robot.trajectory import Trajectory
from ar601m_grasp.ros.recording import (
    GRASP_STAGE_TOPIC,
    PLANNED_TRAJECTORY_TOPIC,
    GraspRecording,
    RecordingError,
    seconds_to_ns,
)
from ar601m_grasp.sim.world import SimWorld

# joint_states and tf per second of simulated time: smooth playback of a motion in Foxglove
# (the sim node publishes joint_states at 50 Hz of wall time).
TRIAL_RECORDING_RATE_HZ = 30.0


class TrialRecorder:
    """Writes a trial into a GraspRecording (see the module docstring).

    Use: ``robot = recorder.start(world, robot)`` before the sequence runs (the returned
    robot records the clouds the grasp takes), ``recorder.on_stage`` as (part of) the
    sequence's stage callback, ``recorder.finish(outcome)`` after it (also stops the hook).
    """

    def __init__(self, recording: GraspRecording, *,
                 rate: float = TRIAL_RECORDING_RATE_HZ) -> None:
        if not rate > 0.0:
            raise RecordingError(f'the recording rate must be > 0 Hz, got {rate}')
        self.recording, self.period = recording, 1.0 / rate
        self._world: SimWorld | None = None
        self._base_frame = ''
        self._cloud_topic = self._joint_states_topic = ''
        self._next_sample = 0.0
        self._stage = ''
        self._plan_ended: float | None = None  # simulated time [s] 'plan' last ended
        self._select_cloud: float | None = None  # stamp of the cloud 'select' last chose from
        self._last_cloud: float | None = None
        self._stopped = False

    # --- the start and the end ------------------------------------------------------------
    def start(self, world: SimWorld, robot: Any) -> Any:
        """Write robot_description, tf_static and the first joint state; hook the world's
        steps; return ``robot`` wrapped so that its clouds are recorded."""
        from std_msgs.msg import String

        from ar601m_grasp.robot.link_transforms import JointTransforms
        from ar601m_grasp.ros.state_publisher_node import (
            StatePublisherNodeConfig,
            transforms_to_msg,
        )
        from ar601m_grasp.ros.tf_buffer import TF_STATIC_TOPIC
        from ar601m_grasp.sim.config import SimNodeConfig

        sim = SimNodeConfig()  # the sim node's default topics (the graph's), absolute
        self._cloud_topic = '/' + sim.cloud_topic
        self._joint_states_topic = '/' + sim.joint_states_topic
        self._world, self._base_frame = world, robot.base_frame
        self._transforms = JointTransforms(world.model)
        self._independent = set(self._transforms.independent_joint_names)
        now = world.time
        topic = '/' + StatePublisherNodeConfig().robot_description_topic
        self.recording.write(topic, String(data=world.model.path.read_text()),
                             time_ns=seconds_to_ns(now))
        self.recording.write('/' + TF_STATIC_TOPIC, transforms_to_msg(
            self._transforms.fixed_transforms(), stamp=_stamp(now)),
            time_ns=seconds_to_ns(now))
        self._sample(world)
        world.hooks.append(self)
        return _RecordingRobot(robot, self)

    def finish(self, outcome: GraspOutcome | None) -> None:
        """Stop sampling; write the handles, markers and planned trajectory of ``outcome``
        (None: the sequence raised, nothing more to write)."""
        self._stopped = True
        if self._world is not None and self in self._world.hooks:
            self._world.hooks.remove(self)
        if outcome is None:
            return
        from std_msgs.msg import Header

        from ar601m_grasp.ros.conversions import seconds_to_time, trajectory_to_msg
        from ar601m_grasp.ros.handle_detector_node import HandleDetectorNodeConfig
        from ar601m_grasp.ros.handle_msgs import handles_to_markers, handles_to_msg

        frame = self._base_frame
        stamp = self._select_cloud if self._select_cloud is not None else self._last_cloud
        if stamp is not None:
            header = Header(frame_id=frame, stamp=seconds_to_time(stamp))
            detector = HandleDetectorNodeConfig()
            self.recording.write('/' + detector.handles_topic,
                                 handles_to_msg(outcome.handles, header),
                                 time_ns=seconds_to_ns(stamp))
            self.recording.write('/' + detector.markers_topic,
                                 handles_to_markers(outcome.handles, header),
                                 time_ns=seconds_to_ns(stamp))
        plan = outcome.plan
        if plan is not None and plan.trajectory is not None and self._plan_ended is not None:
            # Stamp 0 as the graph's planner sends it: 'start on receipt' to a controller.
            self.recording.write(PLANNED_TRAJECTORY_TOPIC,
                                 trajectory_to_msg(plan.trajectory, frame_id=frame),
                                 time_ns=seconds_to_ns(self._plan_ended))

    # --- what the sequence reports --------------------------------------------------------
    def on_stage(self, stage: str, detail: str, _fraction: float) -> None:
        """A stage callback (pipeline.sequence): records each stage as it begins."""
        from std_msgs.msg import String

        if stage == self._stage or self._world is None:  # feedback repeats during motions
            return
        now = self._world.time
        if self._stage == 'plan':
            self._plan_ended = now
        if stage == 'select':
            self._select_cloud = self._last_cloud
        self._stage = stage
        self.recording.write(GRASP_STAGE_TOPIC, String(data=f'{stage}: {detail}'),
                             time_ns=seconds_to_ns(now))

    def record_cloud(self, cloud: Cloud) -> None:
        """Write a cloud the grasp took, once per frame."""
        from ar601m_grasp.ros.conversions import cloud_to_msg

        if cloud.stamp == self._last_cloud:
            return
        self._last_cloud = cloud.stamp
        self.recording.write(self._cloud_topic,
                             cloud_to_msg(cloud.points, frame_id=cloud.frame_id,
                                          stamp=cloud.stamp),
                             time_ns=seconds_to_ns(cloud.stamp))

    # --- a StepHook: joint_states and tf at the recording rate ----------------------------
    def before_step(self, world: SimWorld) -> None:
        pass

    def after_step(self, world: SimWorld) -> bool:
        if world.time + 1e-9 >= self._next_sample:
            self._sample(world)
        return self._stopped

    def _sample(self, world: SimWorld) -> None:
        from ar601m_grasp.ros.conversions import arrays_to_joint_state
        from ar601m_grasp.ros.state_publisher_node import transforms_to_msg
        from ar601m_grasp.ros.tf_buffer import TF_TOPIC

        now = world.time
        names, positions, velocities, efforts = world.joint_state()
        time_ns = seconds_to_ns(now)
        self.recording.write(self._joint_states_topic, arrays_to_joint_state(
            names, positions, velocities=velocities, efforts=efforts, stamp=now),
            time_ns=time_ns)
        # As the state_publisher does: the URDF's independent joints; mimic ones follow.
        known = {name: float(value) for name, value in zip(names, positions)
                 if name in self._independent}
        moving = self._transforms.moving_transforms(known)
        self.recording.write('/' + TF_TOPIC, transforms_to_msg(moving, stamp=_stamp(now)),
                             time_ns=time_ns)
        self._next_sample = now + self.period


class _RecordingRobot:
    """A GraspRobot that passes everything to ``robot`` and records the clouds it gives."""

    def __init__(self, robot: Any, recorder: TrialRecorder) -> None:
        self._robot, self._recorder = robot, recorder
        self.base_frame = robot.base_frame

    def latest_cloud(self) -> Cloud:
        cloud = self._robot.latest_cloud()
        self._recorder.record_cloud(cloud)
        return cloud

    def arm_positions(self) -> np.ndarray:
        return self._robot.arm_positions()

    def finger_state(self) -> FingerState:
        return self._robot.finger_state()

    def execute(self, trajectory: Trajectory, *, progress: ProgressCallback | None = None,
                should_cancel: CancelCheck | None = None) -> MotionResult:
        return self._robot.execute(trajectory, progress=progress, should_cancel=should_cancel)


def _stamp(seconds: float):
    from ar601m_grasp.ros.conversions import seconds_to_time

    return seconds_to_time(seconds)
