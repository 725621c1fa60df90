"""Smooth, time-parameterised joint trajectories: a spline through the waypoints (cubic, or
shape-preserving PCHIP), timed by TOPP-RA (the ``toppra`` library) within joint velocity and
acceleration limits.

TOPP-RA enforces the limits at its grid points only; between them a spline's accelerations
can exceed them by a few per cent. So where any returned sample exceeds a limit, time is
stretched uniformly (velocities scale by 1/r, accelerations by 1/r^2) and the motion
resampled, until every sample is within the limits: the limits hold at every returned sample.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint
import toppra.interpolator
from scipy.interpolate import PchipInterpolator

from ar601m_grasp.errors import InvalidInputError, PlanningError, check_finite

# Consecutive waypoints closer than this are one waypoint (a zero-length spline piece has no
# tangent) [rad].
DUPLICATE_TOLERANCE = 1e-9
# Stretching aims this far inside the limits, so that resampled points stay inside too.
STRETCH_MARGIN = 1e-3
MAX_STRETCHES = 8
# SmoothPath.sample evaluates the path this many times finer than the resolution asked.
FINE_SAMPLING = 4
DEFAULT_GRID_POINTS = 40
SplineKind = Literal['cubic', 'pchip']
SPLINE_BOUNDARY = 'clamped'  # zero tangent at both ends: the motion starts and ends at rest


def _frozen(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    array = check_finite(name, value, shape=shape).copy()
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class TimedTrajectory:
    """Joint trajectory samples: times (K,) [s] from 0, strictly increasing; positions,
    velocities, accelerations (K, n) [rad, rad/s, rad/s^2]."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    def __post_init__(self) -> None:
        times = _frozen('times', self.times, (-1,))
        if times.size == 0 or times[0] != 0.0 or np.any(np.diff(times) <= 0.0):
            raise InvalidInputError('times must start at 0 s and increase strictly')
        shape = (times.size, np.asarray(self.positions).shape[-1])
        object.__setattr__(self, 'times', times)
        for name in ('positions', 'velocities', 'accelerations'):
            object.__setattr__(self, name, _frozen(name, getattr(self, name), shape))

    @property
    def duration(self) -> float:
        """Time of the last sample [s]."""
        return float(self.times[-1])

    @classmethod
    def at_rest(cls, q: np.ndarray) -> TimedTrajectory:
        """A one-sample trajectory holding ``q`` (n,) [rad]."""
        q = np.asarray(q, dtype=float)[None]
        return cls(np.zeros(1), q, np.zeros_like(q), np.zeros_like(q))

    @classmethod
    def concatenate(cls, parts: list[TimedTrajectory]) -> TimedTrajectory:
        """One trajectory playing ``parts`` in turn; each must start where the previous one
        ended (the shared sample appears once)."""
        if not parts:
            raise InvalidInputError('concatenate needs at least one trajectory')
        times, positions, velocities, accelerations = [parts[0].times], [parts[0].positions], \
            [parts[0].velocities], [parts[0].accelerations]
        offset = parts[0].duration
        for previous, part in itertools.pairwise(parts):
            gap = float(np.abs(part.positions[0] - previous.positions[-1]).max())
            if gap > 1e-6:
                raise InvalidInputError(f'trajectory parts do not meet: gap {gap:.3g} rad')
            times.append(part.times[1:] + offset)
            positions.append(part.positions[1:])
            velocities.append(part.velocities[1:])
            accelerations.append(part.accelerations[1:])
            offset += part.duration
        return cls(np.concatenate(times), np.vstack(positions), np.vstack(velocities),
                   np.vstack(accelerations))


class _PchipPath(toppra.interpolator.AbstractGeometricPath):
    """toppra's view of a scipy PCHIP interpolant: per joint monotone between waypoints."""

    def __init__(self, s: np.ndarray, waypoints: np.ndarray) -> None:
        self._s = s
        self._pchip = PchipInterpolator(s, waypoints, axis=0)
        self._derivatives = (self._pchip, self._pchip.derivative(1), self._pchip.derivative(2))
        self._dof = waypoints.shape[1]

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        return self._derivatives[order](path_positions)

    @property
    def dof(self) -> int:
        return self._dof

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self._s[0], self._s[-1]])


class SmoothPath:
    """A smooth interpolant of joint waypoints (N, n) [rad], parameterised by chord length
    s [rad] (the L2 distance along the polyline).

    kind 'cubic': a C2 cubic spline with zero tangents at both ends (the smoothest; it may
    overshoot the waypoints between them). kind 'pchip': piecewise cubic Hermite (C1) that is
    monotone per joint between waypoints, so it never leaves the joints' range of two
    neighbouring waypoints: no overshoot through a joint limit the waypoints touch, and it
    stays closer to the collision-checked polyline.
    """

    def __init__(self, waypoints: np.ndarray, kind: SplineKind = 'cubic') -> None:
        waypoints = check_finite('waypoints', waypoints, shape=(-1, -1))
        if len(waypoints) == 0:
            raise InvalidInputError('a path needs at least one waypoint')
        if kind not in ('cubic', 'pchip'):
            raise InvalidInputError(f"kind must be 'cubic' or 'pchip', got {kind!r}")
        keep = [0] + [k for k in range(1, len(waypoints))
                      if np.abs(waypoints[k] - waypoints[k - 1]).max() > DUPLICATE_TOLERANCE]
        self.kind = kind
        self.waypoints = waypoints[keep]
        chords = np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(chords)])
        self.length = float(self.s[-1])
        self._spline: toppra.interpolator.AbstractGeometricPath | None = None
        if len(self.waypoints) > 1 and kind == 'cubic':
            self._spline = toppra.SplineInterpolator(self.s, self.waypoints,
                                                     bc_type=SPLINE_BOUNDARY)
        elif len(self.waypoints) > 1:
            self._spline = _PchipPath(self.s, self.waypoints)

    @property
    def is_point(self) -> bool:
        """True when all waypoints coincide: there is no motion."""
        return self._spline is None

    def sample(self, resolution: float) -> np.ndarray:
        """Positions (M, n) along the whole path, no joint moving more than ``resolution``
        [rad] between consecutive rows; the first and last waypoints included.

        The path is evaluated finely (steps of at most ``resolution / 4``), and rows are kept
        every ``3/4 resolution`` of accumulated largest-joint motion, so that few rows are
        needed and none is farther than ``resolution`` from the next.
        """
        if resolution <= 0.0:
            raise InvalidInputError(f'resolution must be > 0 rad, got {resolution}')
        if self._spline is None:
            return self.waypoints[:1].copy()
        fine_step = resolution / FINE_SAMPLING
        count = max(2, int(np.ceil(self.length / fine_step)) + 1)
        while True:
            fine = self._spline(np.linspace(0.0, self.length, count))
            steps = np.abs(np.diff(fine, axis=0)).max(axis=1)
            if steps.max() <= fine_step:
                break
            count *= 2
        travel = np.concatenate([[0.0], np.cumsum(steps)])
        # Kept rows lie at most 3/4 resolution of travel apart, plus one fine step.
        levels = np.arange(0.0, travel[-1], (1.0 - 1.0 / FINE_SAMPLING) * resolution)
        keep = np.unique(np.append(np.searchsorted(travel, levels, side='right') - 1,
                                   len(fine) - 1))
        return fine[keep]

    def spline(self) -> toppra.interpolator.AbstractGeometricPath:
        """The toppra geometric path (raises for a path without motion)."""
        if self._spline is None:
            raise InvalidInputError('a path of one point has no spline')
        return self._spline


class TrajectoryTimer:
    """Times paths from rest to rest within joint limits (n,): velocity [rad/s] and
    acceleration [rad/s^2], symmetric; samples every ``sample_period`` [s].

    ``grid_points``: TOPP-RA's grid along a path (its default proposes ~100 and takes about
    10 ms here; 40 take about 3 ms and give motions a few per cent slower).

    The motion follows the path exactly: q(t) = path(s(t)), s piecewise quadratic in t
    (the model of toppra's ParametrizeConstAccel), so what was checked for collisions is what
    is executed.
    (ParametrizeSpline re-fits the joints with a spline in time, which strays off the path
    between grid points and overshot a joint limit here.) Accelerations are continuous along
    each grid interval and may step at grid points.

    The constraint objects are built once: toppra's constructors format their arrays into
    log messages, which costs about 1.5 ms each time.
    """

    def __init__(self, *, velocity_limits: np.ndarray, acceleration_limits: np.ndarray,
                 sample_period: float, grid_points: int = DEFAULT_GRID_POINTS) -> None:
        self.velocity_limits = check_finite('velocity_limits', velocity_limits, shape=(-1,))
        self.acceleration_limits = check_finite('acceleration_limits', acceleration_limits,
                                                shape=self.velocity_limits.shape)
        if np.any(self.velocity_limits <= 0.0) or np.any(self.acceleration_limits <= 0.0):
            raise InvalidInputError('velocity and acceleration limits must be > 0')
        if not np.isfinite(sample_period) or sample_period <= 0.0:
            raise InvalidInputError(f'sample_period must be > 0 s, got {sample_period}')
        if grid_points < 2:
            raise InvalidInputError(f'grid_points must be >= 2, got {grid_points}')
        self.sample_period = float(sample_period)
        self.grid_points = int(grid_points)
        vmax, amax = self.velocity_limits, self.acceleration_limits
        self._constraints = [
            toppra.constraint.JointVelocityConstraint(np.column_stack([-vmax, vmax])),
            toppra.constraint.JointAccelerationConstraint(np.column_stack([-amax, amax]))]

    def time(self, path: SmoothPath, *, grid_points: int | None = None) -> TimedTrajectory:
        """The time-optimal motion along ``path`` from rest to rest, sampled every
        ``sample_period`` (the last sample at the end), within the limits at every sample.

        Raises:
            PlanningError: TOPP-RA finds no feasible parameterisation.
        """
        vmax, amax, period = self.velocity_limits, self.acceleration_limits, self.sample_period
        if path.waypoints.shape[1] != len(vmax):
            raise InvalidInputError(f'path has {path.waypoints.shape[1]} joints, the limits '
                                    f'{len(vmax)}')
        if path.is_point:
            return TimedTrajectory.at_rest(path.waypoints[0])
        count = self.grid_points if grid_points is None else max(2, int(grid_points))
        spline = path.spline()
        grid = np.linspace(0.0, path.length, count)
        algorithm = toppra.algorithm.TOPPRA(self._constraints, spline, gridpoints=grid)
        _, sd, _ = algorithm.compute_parameterization(0.0, 0.0)
        if sd is None or not np.all(np.isfinite(sd)):
            raise PlanningError('TOPP-RA found no time parameterisation within the joint limits')
        profile = _ConstantAcceleration(grid, np.maximum(sd, 0.0))
        duration = profile.duration
        stretch = 1.0
        for _ in range(MAX_STRETCHES):
            times = _sample_times(stretch * duration, period)
            s, s_dot, s_ddot = profile(np.minimum(times / stretch, duration))
            tangent = spline(s, 1)
            velocities = tangent * (s_dot / stretch)[:, None]
            accelerations = (spline(s, 2) * (s_dot ** 2)[:, None]
                             + tangent * s_ddot[:, None]) / stretch ** 2
            # The samples returned are the samples checked; stretch until all are inside.
            ratio = max(float((np.abs(velocities) / vmax).max()),
                        np.sqrt(float((np.abs(accelerations) / amax).max())))
            if ratio <= 1.0:
                break
            stretch *= ratio * (1.0 + STRETCH_MARGIN)
        else:
            raise PlanningError(f'the timed path still exceeds its limits by a factor '
                                f'{ratio:.4f} after {MAX_STRETCHES} stretches')
        positions = spline(s)
        positions[0], positions[-1] = path.waypoints[0], path.waypoints[-1]
        velocities[0] = velocities[-1] = 0.0
        return TimedTrajectory(times, positions, velocities, accelerations)


class _ConstantAcceleration:
    """The path parameter s(t) of TOPP-RA's solution: between grid points s_i the path
    acceleration is constant, (sd_{i+1}^2 - sd_i^2) / (2 (s_{i+1} - s_i)) (the model of
    toppra's ParametrizeConstAccel, evaluated here without its per-sample Python loop)."""

    def __init__(self, grid: np.ndarray, sd: np.ndarray) -> None:
        ds = np.diff(grid)
        self._s, self._sd = grid, sd
        self._u = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
        self._t = np.concatenate([[0.0], np.cumsum(2.0 * ds / (sd[:-1] + sd[1:]))])

    @property
    def duration(self) -> float:
        return float(self._t[-1])

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s, ds/dt, d2s/dt2 at times ``t`` (M,) within [0, duration]."""
        i = np.clip(np.searchsorted(self._t, t, side='right') - 1, 0, len(self._u) - 1)
        dt = t - self._t[i]
        u = self._u[i]
        s = np.minimum(self._s[i] + self._sd[i] * dt + 0.5 * u * dt ** 2, self._s[-1])
        return s, self._sd[i] + u * dt, u


def time_parameterize(path: SmoothPath, *, velocity_limits: np.ndarray,
                      acceleration_limits: np.ndarray, sample_period: float,
                      grid_points: int = DEFAULT_GRID_POINTS) -> TimedTrajectory:
    """``TrajectoryTimer(...).time(path)`` in one call (see TrajectoryTimer)."""
    return TrajectoryTimer(velocity_limits=velocity_limits,
                           acceleration_limits=acceleration_limits,
                           sample_period=sample_period, grid_points=grid_points).time(path)


def _sample_times(duration: float, period: float) -> np.ndarray:
    """0, period, 2 period, ... and ``duration`` [s], without a sliver at the end."""
    times = np.append(np.arange(int(np.ceil(duration / period))) * period, duration)
    if len(times) > 2 and times[-1] - times[-2] < 0.5 * period:
        times = np.delete(times, -2)
    return times


def limit_violations(trajectory: TimedTrajectory, *, lower: np.ndarray, upper: np.ndarray,
                     velocity_limits: np.ndarray, acceleration_limits: np.ndarray,
                     tolerance: float = 1e-9) -> list[str]:
    """What in ``trajectory`` exceeds the limits (n,), one line per kind; empty if nothing."""
    problems = []
    checks = (('position below lower limit', lower - trajectory.positions),
              ('position above upper limit', trajectory.positions - upper),
              ('velocity', np.abs(trajectory.velocities) - velocity_limits),
              ('acceleration', np.abs(trajectory.accelerations) - acceleration_limits))
    for label, excess in checks:
        worst = float(excess.max())
        if worst > tolerance:
            k, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
            problems.append(f'{label} exceeded by {worst:.3g} at sample {k}, joint {j}')
    return problems
