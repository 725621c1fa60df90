"""A fake robot for testing code that drives the grasp sequence, with no simulator: it holds
its joints where the last motion ended, stops closing fingers short of their command as on an
object (or not), and records every call. Give it any cloud in base_link."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ar601m_grasp.pipeline.robot import Cloud, FingerState, MotionResult
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.robot.trajectory import Trajectory

# A finger commanded more than this past the open hand is closing on something [rad].
CLOSING_MARGIN = 0.3


@dataclass
class FakeRobot:
    """GraspRobot with no physics. Fingers commanded to close stop ``finger_block`` [rad]
    short of their command (as on an object) until ``drop_after`` motions have run, after
    which they reach it (the object fell out); ``fail_on`` names a call (e.g. 'execute:2')
    that fails."""

    model: RobotModel
    points: np.ndarray
    finger_block: float = 0.3
    drop_after: int | None = None
    fail_on: str = ''
    base_frame: str = 'base_link'
    calls: list[str] = field(default_factory=list)
    motions: list[Trajectory] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.q_arm = np.zeros(self.model.n_arm)
        self.q_arm = np.clip(self.q_arm, self.model.arm_lower, self.model.arm_upper)
        self.fingers = self.model.open_hand()
        self.finger_command = self.fingers.copy()

    def latest_cloud(self) -> Cloud:
        self.calls.append('latest_cloud')
        return Cloud(points=self.points, frame_id='base_link')

    def arm_positions(self) -> np.ndarray:
        self.calls.append('arm_positions')
        return self.q_arm.copy()

    def finger_state(self) -> FingerState:
        self.calls.append('finger_state')
        return FingerState(positions=self.fingers.copy())

    def execute(self, trajectory: Trajectory, *, progress=None, should_cancel=None
                ) -> MotionResult:
        self.calls.append('execute')
        self.motions.append(trajectory)
        if self.fail_on == f'execute:{len(self.motions)}':
            return MotionResult(False, 'collision', 'the forearm hit the object')
        if progress is not None:
            progress(0.5)
            progress(1.0)
        final = trajectory.positions[-1]
        names = trajectory.joint_names
        model = self.model
        for name, value in zip(names, final):
            if name in model.arm_joint_names:
                self.q_arm[model.arm_joint_names.index(name)] = value
            elif name in model.finger_active_names:
                k = model.finger_active_names.index(name)
                self.finger_command[k] = value
        dropped = self.drop_after is not None and len(self.motions) > self.drop_after
        closing = self.finger_command > self.model.open_hand() + CLOSING_MARGIN
        self.fingers = np.where(closing & ~dropped, self.finger_command - self.finger_block,
                                self.finger_command)
        return MotionResult(True, 'done', 'done', trajectory.duration)
