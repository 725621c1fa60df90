"""GraspRobot: what the grasp sequence needs from a robot, and the values it hands back.

The sequence (``pipeline.sequence``) drives a robot only through this interface, so the same
sequence runs on the in-process PyBullet sim (``sim.robot.SimRobot``), on the ROS 2 graph
(``ros.graph_robot.RosGraphRobot``: the sim node or a real driver behind topics and actions),
or on a real AR-601M or Gazebo through an implementation of their own. It names no simulator
and no middleware. Every pose and cloud is in the robot's base frame (base_link).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ar601m_grasp.errors import GraspError
from ar601m_grasp.robot.trajectory import Trajectory


class RobotError(GraspError):
    """The robot could not give what the sequence asked (no frame, no joint state)."""


@dataclass(frozen=True, eq=False)
class Cloud:
    """One depth frame: points (N, 3) or organised (H, W, 3) [m] in ``frame_id`` (NaN: no
    return), taken at ``stamp`` [s, the robot's clock]. ``source`` may carry the robot's own
    form of it (e.g. the PointCloud2 message) so that a remote detector gets it unconverted."""

    points: np.ndarray
    frame_id: str
    stamp: float = 0.0
    source: Any = None


@dataclass(frozen=True)
class MotionResult:
    """How a commanded motion ended: success, a short outcome word ('done', 'blocked',
    'collision', 'goal', 'cancelled', 'rejected', 'timeout'), why, and how long it ran [s]."""

    success: bool
    outcome: str
    message: str
    duration: float = 0.0


@dataclass(frozen=True)
class FingerState:
    """The hand's active joints as the robot senses them: positions (n,) [rad] and, where the
    robot measures them, efforts (n,) [N m] (None otherwise), in the model's finger order."""

    positions: np.ndarray
    efforts: np.ndarray | None = None


# progress(fraction done 0..1) during a motion; should_cancel() -> True stops it.
ProgressCallback = Callable[[float], None]
CancelCheck = Callable[[], bool]


@runtime_checkable
class GraspRobot(Protocol):
    """The robot as the grasp sequence drives it (see the module docstring).

    Implementations block in ``execute`` until the motion has ended (done, failed or
    cancelled), call ``progress`` at least a few times a second while it runs, and stop the
    motion (holding where the joints are) when ``should_cancel`` returns True.
    """

    base_frame: str

    def latest_cloud(self) -> Cloud:
        """The newest depth frame (raises RobotError when the robot has none)."""
        ...

    def arm_positions(self) -> np.ndarray:
        """The arm's joints now (n_arm,) [rad], in the model's order."""
        ...

    def finger_state(self) -> FingerState:
        """The hand's active finger joints now (see FingerState)."""
        ...

    def execute(self, trajectory: Trajectory, *, progress: ProgressCallback | None = None,
                should_cancel: CancelCheck | None = None) -> MotionResult:
        """Follow a trajectory of arm and/or active finger joints to its end."""
        ...
