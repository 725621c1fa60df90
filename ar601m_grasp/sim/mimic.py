"""Mimic joints in PyBullet, which ignores the URDF's <mimic> tags.

ROBOT.md suggests JOINT_GEAR constraints. Measured here (PyBullet 3.2.7, multibody links):
the gear holds velocities together but not positions - relativePositionTarget and erp have
no visible effect, so followers keep whatever error a transient left (1-2 degrees after a
finger closes under gravity). We therefore drive each follower with its own position motor
towards ``multiplier * q_master + offset``, recomputed from the master's measured angle at
every simulation step; its force is the follower's effort limit, so a blocked follower
yields like a tendon would.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pybullet as pb

from ar601m_grasp.errors import SimulationError
from ar601m_grasp.robot.model import Mimic


def joint_indices(client: int, body: int) -> dict[str, int]:
    """PyBullet joint index of every joint of ``body``, by name."""
    return {pb.getJointInfo(body, i, physicsClientId=client)[1].decode(): i
            for i in range(pb.getNumJoints(body, physicsClientId=client))}


class MimicController:
    """Keeps a body's mimic joints on their masters; call ``update()`` before every step."""

    def __init__(self, client: int, body: int, mimic: Mapping[str, Mimic], *,
                 position_gain: float = 0.5) -> None:
        """
        Args:
            mimic: follower joint name -> Mimic (RobotModel.mimic).
            position_gain: PyBullet's positionGain of the follower motors [1].
        """
        index = joint_indices(client, body)
        for follower, rule in mimic.items():
            if follower not in index or rule.master not in index:
                raise SimulationError(f'mimic joint {follower!r} or its master {rule.master!r} '
                                      f'is not a joint of body {body}; joints: {sorted(index)}')
        self._client, self._body = client, body
        self.followers = list(mimic)
        self._follower_index = [index[f] for f in self.followers]
        self._master_index = [index[mimic[f].master] for f in self.followers]
        self._multiplier = np.array([mimic[f].multiplier for f in self.followers])
        self._offset = np.array([mimic[f].offset for f in self.followers])
        self._force = [pb.getJointInfo(body, i, physicsClientId=client)[10]
                       for i in self._follower_index]
        self._gain = [position_gain] * len(self.followers)

    def targets(self) -> np.ndarray:
        """Follower angles the masters' current angles call for [rad]."""
        masters = pb.getJointStates(self._body, self._master_index, physicsClientId=self._client)
        return self._multiplier * np.array([s[0] for s in masters]) + self._offset

    def update(self) -> None:
        """Command every follower towards its mimic target."""
        if not self.followers:
            return
        pb.setJointMotorControlArray(self._body, self._follower_index, pb.POSITION_CONTROL,
                                     targetPositions=self.targets().tolist(),
                                     forces=self._force, positionGains=self._gain,
                                     physicsClientId=self._client)

    def errors(self) -> np.ndarray:
        """Follower angle minus its mimic target, per follower [rad]."""
        states = pb.getJointStates(self._body, self._follower_index, physicsClientId=self._client)
        return np.array([s[0] for s in states]) - self.targets()
