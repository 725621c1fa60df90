"""Trajectory: the one joint trajectory type of the package (named joints, timed points).

The planner's timed arm motion, the grasp sequence's hand and arm commands, the simulator's
controllers and the ROS conversions all hand this type around; ``segment`` cuts a part of
it (the approach, the lift) with its times starting at 0.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from ar601m_grasp.errors import InvalidInputError, check_finite

# Consecutive parts of a trajectory meet within this [rad].
JOIN_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A joint trajectory: names (n), times (K,) [s] from its start, positions (K, n) [rad].

    velocities (K, n) [rad/s] are optional (with them the path is cubic Hermite, without it
    is linear between points); so are accelerations (K, n) [rad/s^2] (a planner's timing
    gives them).
    """

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None = field(default=None)
    accelerations: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        names = tuple(self.joint_names)
        if not names or not all(isinstance(n, str) and n for n in names):
            raise InvalidInputError(f'a trajectory needs joint names (non-empty strings), got '
                                    f'{list(names)}')
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise InvalidInputError(f'trajectory joint names repeat: {repeated}')
        times = check_finite('trajectory times', self.times, shape=(-1,))
        if times.size == 0:
            raise InvalidInputError('a trajectory needs at least one point, got none')
        if times[0] < 0.0:
            raise InvalidInputError(f'trajectory times must be >= 0 s, got {times[0]}')
        steps = np.diff(times)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0))
            raise InvalidInputError(
                f'trajectory times must increase strictly: point {k + 1} at {times[k + 1]} s '
                f'does not come after point {k} at {times[k]} s')
        shape = (times.size, len(names))
        positions = check_finite('trajectory positions', self.positions, shape=shape)
        velocities = None if self.velocities is None else check_finite(
            'trajectory velocities', self.velocities, shape=shape)
        accelerations = None if self.accelerations is None else check_finite(
            'trajectory accelerations', self.accelerations, shape=shape)
        object.__setattr__(self, 'joint_names', names)
        for name, value in (('times', times), ('positions', positions),
                            ('velocities', velocities), ('accelerations', accelerations)):
            if value is not None:
                value = value.copy()
                value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def duration(self) -> float:
        """Time of the last point [s]."""
        return float(self.times[-1])

    def segment(self, first: int, last: int) -> Trajectory:
        """Points ``first``..``last`` (inclusive) as a trajectory of their own, its times from
        0 [s]."""
        if not 0 <= first <= last < len(self.times):
            raise InvalidInputError(f"segment {first}..{last} is outside the trajectory's "
                                    f'points 0..{len(self.times) - 1}')
        rows = slice(first, last + 1)
        return Trajectory(self.joint_names, self.times[rows] - self.times[first],
                          self.positions[rows],
                          None if self.velocities is None else self.velocities[rows],
                          None if self.accelerations is None else self.accelerations[rows])

    @classmethod
    def at_rest(cls, joint_names: tuple[str, ...] | list[str],
                q: np.ndarray) -> Trajectory:
        """One sample at t = 0 holding ``q`` (n,) [rad], at rest."""
        q = np.asarray(q, dtype=float)[None]
        return cls(tuple(joint_names), np.zeros(1), q, np.zeros_like(q), np.zeros_like(q))

    @classmethod
    def concatenate(cls, parts: list[Trajectory]) -> Trajectory:
        """One trajectory playing ``parts`` (the same joints) in turn; each must start where
        the previous one ended (the shared sample appears once)."""
        if not parts:
            raise InvalidInputError('concatenate needs at least one trajectory')
        first = parts[0]
        columns: dict[str, list[np.ndarray]] = {
            name: [getattr(first, name)] for name in ('positions', 'velocities',
                                                      'accelerations')
            if all(getattr(p, name) is not None for p in parts)}
        times, offset = [first.times], first.duration
        for previous, part in itertools.pairwise(parts):
            if part.joint_names != first.joint_names:
                raise InvalidInputError(f'trajectory parts name other joints: '
                                        f'{list(part.joint_names)}')
            gap = float(np.abs(part.positions[0] - previous.positions[-1]).max())
            if gap > JOIN_TOLERANCE:
                raise InvalidInputError(f'trajectory parts do not meet: gap {gap:.3g} rad')
            times.append(part.times[1:] + offset)
            for name, rows in columns.items():
                rows.append(getattr(part, name)[1:])
            offset += part.duration
        stacked = {name: np.vstack(rows) for name, rows in columns.items()}
        return cls(first.joint_names, np.concatenate(times), stacked['positions'],
                   stacked.get('velocities'), stacked.get('accelerations'))

    def reversed(self) -> Trajectory:
        """The same path backwards in the same time (velocities negated): the way back."""
        flip = slice(None, None, -1)
        return Trajectory(self.joint_names, self.duration - self.times[flip],
                          self.positions[flip],
                          None if self.velocities is None else -self.velocities[flip],
                          None if self.accelerations is None else self.accelerations[flip])

    @classmethod
    def hold(cls, joint_names: tuple[str, ...] | list[str], positions: np.ndarray,
             seconds: float) -> Trajectory:
        """One point: ``positions`` (n,) [rad] reached (and held) at ``seconds`` [s]."""
        return cls(tuple(joint_names), np.array([float(seconds)]),
                   np.asarray(positions, dtype=float)[None, :])
