"""Smooth, time-parameterised joint trajectories: a spline through the waypoints (cubic, or
shape-preserving PCHIP), timed by TOPP-RA (the ``toppra`` library) within joint velocity and
acceleration limits.

TOPP-RA enforces the limits at its grid points only; between them a spline's accelerations
can exceed them (a PCHIP's d2q/ds2 steps at its knots). So its grid holds the knots, and is
refined where a sample exceeds the limits by more than REFINE_TOLERANCE; where any sample
still exceeds a limit, time is stretched uniformly (velocities scale by 1/r, accelerations by
1/r^2) and the motion resampled, until every sample is within the limits: the limits hold at
every returned sample.

The cubic spline is clamped: its tangent dq/ds vanishes at both ends, so the joints are at
rest there at any path speed ds/dt. Asking TOPP-RA for ds/dt = 0 at such an end as well made
the problem degenerate: near the end dq/ds -> 0 while d2q/ds2 does not, and on a coarse grid
(whose constraints hold at both ends of each interval, of one path acceleration) TOPP-RA's
greedy forward pass could take a grid point near the end at the top of its controllable set,
from where the next one was reachable only at ds/dt ~ 0 (one bottle transit: 3e-4 rad/s at
the penultimate grid point, 565 s for the last grid interval of a 2 s motion). An end with
zero tangent is therefore given the largest path speed the acceleration limits allow there.
A profile that TOPP-RA fails to find, or that stalls, or is slower than a conservative
trapezoidal time scaling of the path, is replaced by that trapezoid.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
from typing import Literal

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint
import toppra.interpolator
import toppra.solverwrapper
from scipy.interpolate import PchipInterpolator

from ar601m_grasp.errors import InvalidInputError, PlanningError, check_finite
from ar601m_grasp.robot.trajectory import Trajectory

# Consecutive waypoints closer than this are one waypoint (a zero-length spline piece has no
# tangent) [rad].
DUPLICATE_TOLERANCE = 1e-9
# Stretching aims this far inside the limits, so that resampled points stay inside too.
STRETCH_MARGIN = 1e-3
MAX_STRETCHES = 8
# SmoothPath.sample evaluates the path this many times finer than the resolution asked.
FINE_SAMPLING = 4
DEFAULT_GRID_POINTS = 40
# A path tangent |dq/ds| below this at an end counts as zero (the clamped cubic's is 0 to
# rounding): the joints are at rest there at any path speed [rad/rad].
REST_TANGENT = 1e-9
# Fraction of the largest squared path speed the acceleration limits allow at a rest end that
# TOPP-RA is given: exactly on that bound, its feasibility test fails by rounding (seen on
# random paths).
END_SPEED_FRACTION = 0.99
# The fallback trapezoid gives this share of each joint's acceleration limit to the path's
# curvature (d2q/ds2 (ds/dt)^2), the rest to the path acceleration (dq/ds d2s/dt2).
FALLBACK_CURVATURE_SHARE = 0.5
# The fallback bounds |dq/ds| and |d2q/ds2| from this many samples along the path (and its
# knots); the stretch below catches what falls between them.
FALLBACK_SAMPLES = 64
# TOPP-RA's grid is refined where a sample exceeds the limits by more than this factor (of
# time stretch), at most MAX_REFINEMENTS times (each one more TOPP-RA run, ~2 ms for 40 points).
REFINE_TOLERANCE = 0.1
MAX_REFINEMENTS = 1
# PCHIP's d2q/ds2 steps at its knots: grid points go this fraction of a grid step either side.
KNOT_OFFSET = 1e-3
# Grid points closer than this fraction of a uniform step to a knot point are dropped.
MIN_GRID_GAP = 0.05
SplineKind = Literal['cubic', 'pchip']
SPLINE_BOUNDARY = 'clamped'  # zero tangent at both ends: the motion starts and ends at rest


def _cache_solver_lookup() -> None:
    """Make toppra's lookup of its optional LP solvers happen once per process.

    ``toppra.algorithm.TOPPRA()`` calls ``available_solvers``, which asks importlib for
    qpoases and cvxpy on every call: ~1 ms, a fifth of a TOPP-RA run of ours (measured in
    docs/speed.md). What is installed does not change while the process runs. The quiet
    lookup (the only one toppra makes) is cached; a printing one still prints.
    """
    original = toppra.solverwrapper.available_solvers
    if getattr(original, 'cached_by_ar601m_grasp', False):
        return
    quiet = functools.cache(lambda: original(output_msg=False))

    def available_solvers(output_msg: bool = True):
        return original(output_msg=True) if output_msg else quiet()

    available_solvers.cached_by_ar601m_grasp = True  # type: ignore[attr-defined]
    toppra.solverwrapper.available_solvers = available_solvers


_cache_solver_lookup()


@functools.lru_cache(maxsize=8)
def _box_constraints(vmax: tuple[float, ...], amax: tuple[float, ...]) -> tuple:
    """toppra's joint velocity and acceleration constraints for the limits [rad/s],
    [rad/s^2], built once per limits: toppra's constructors format their arrays into log
    messages, which costs about 1.5 ms each time (a planner per hand shape is built per
    handle). They hold only the limits, which toppra reads."""
    v, a = np.array(vmax), np.array(amax)
    return (toppra.constraint.JointVelocityConstraint(np.column_stack([-v, v])),
            toppra.constraint.JointAccelerationConstraint(np.column_stack([-a, a])))


def _frozen(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    array = check_finite(name, value, shape=shape).copy()
    array.setflags(write=False)
    return array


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

    def __init__(self, *, joint_names: Sequence[str], velocity_limits: np.ndarray,
                 acceleration_limits: np.ndarray, sample_period: float,
                 grid_points: int = DEFAULT_GRID_POINTS) -> None:
        self.joint_names = tuple(joint_names)
        self.velocity_limits = check_finite('velocity_limits', velocity_limits, shape=(-1,))
        self.acceleration_limits = check_finite('acceleration_limits', acceleration_limits,
                                                shape=self.velocity_limits.shape)
        if len(self.joint_names) != len(self.velocity_limits):
            raise InvalidInputError(f'{len(self.joint_names)} joint names for '
                                    f'{len(self.velocity_limits)} velocity limits')
        if np.any(self.velocity_limits <= 0.0) or np.any(self.acceleration_limits <= 0.0):
            raise InvalidInputError('velocity and acceleration limits must be > 0')
        if not np.isfinite(sample_period) or sample_period <= 0.0:
            raise InvalidInputError(f'sample_period must be > 0 s, got {sample_period}')
        if grid_points < 2:
            raise InvalidInputError(f'grid_points must be >= 2, got {grid_points}')
        self.sample_period = float(sample_period)
        self.grid_points = int(grid_points)
        vmax, amax = self.velocity_limits, self.acceleration_limits
        self._constraints = list(_box_constraints(tuple(vmax.tolist()), tuple(amax.tolist())))

    def time(self, path: SmoothPath, *, grid_points: int | None = None) -> Trajectory:
        """The time-optimal motion along ``path`` from rest to rest, sampled every
        ``sample_period`` (the last sample at the end), within the limits at every sample.

        ``grid_points``: TOPP-RA's uniform grid (default: the timer's); the path's knots are
        added to it, and it is refined where the sampled motion exceeds the limits. TOPP-RA's
        profile is used unless it fails, stalls (ds/dt = 0 inside the path) or is slower than
        the conservative trapezoid of ``_trapezoid_profile``, which then is used.

        Raises:
            PlanningError: the sampled motion still exceeds the limits after ``MAX_STRETCHES``
                stretches.
        """
        if path.waypoints.shape[1] != len(self.velocity_limits):
            raise InvalidInputError(f'path has {path.waypoints.shape[1]} joints, the limits '
                                    f'{len(self.velocity_limits)}')
        if path.is_point:
            return Trajectory.at_rest(self.joint_names, path.waypoints[0])
        count = self.grid_points if grid_points is None else max(2, int(grid_points))
        spline = path.spline()
        fallback = self._trapezoid_profile(spline, path.length, path.s)
        found = self._toppra_profile(path, count)
        profile = fallback if found is None or fallback.duration < found[0] else found[1]
        stretch = 1.0
        for _ in range(MAX_STRETCHES):
            times = _sample_times(stretch * profile.duration, self.sample_period)
            s, velocities, accelerations = _evaluate(spline, profile, times, stretch)
            # The samples returned are the samples checked; stretch until all are inside.
            ratio = float(self._excess(velocities, accelerations).max())
            if ratio <= 1.0:
                break
            stretch *= ratio * (1.0 + STRETCH_MARGIN)
        else:
            raise PlanningError(f'the timed path still exceeds its limits by a factor '
                                f'{ratio:.4f} after {MAX_STRETCHES} stretches')
        positions = spline(s)
        positions[0], positions[-1] = path.waypoints[0], path.waypoints[-1]
        velocities[0] = velocities[-1] = 0.0
        return Trajectory(self.joint_names, times, positions, velocities, accelerations)

    def _excess(self, velocities: np.ndarray, accelerations: np.ndarray) -> np.ndarray:
        """Per sample (K,), the time stretch that would bring it within the limits (<= 1:
        within them already): max(|v| / vmax, sqrt(|a| / amax)) over the joints."""
        return np.maximum((np.abs(velocities) / self.velocity_limits).max(axis=1),
                          np.sqrt((np.abs(accelerations) / self.acceleration_limits).max(axis=1)))

    def _toppra_profile(self, path: SmoothPath,
                        count: int) -> tuple[float, _ConstantAcceleration] | None:
        """TOPP-RA's s(t) along ``path`` and its duration once stretched to the limits at its
        samples [s], or None if TOPP-RA fails or stalls.

        The grid: ``count`` uniform points, and the knots, where a cubic's |d2q/ds2| peaks
        (either side of each for PCHIP, whose d2q/ds2 steps there). Where a sample between
        grid points exceeds the limits by more than REFINE_TOLERANCE (which would stretch
        the whole motion), the grid intervals holding such samples are halved and TOPP-RA run
        again, up to MAX_REFINEMENTS times, keeping the fastest once stretched. At an end
        where the tangent vanishes the path speed is left free up to what the acceleration
        limits allow (see the module docstring); should TOPP-RA fail so, it is asked again
        for rest in s.
        """
        spline, length = path.spline(), path.length
        step = length / (count - 1)
        knots = path.s[1:-1]
        if path.kind == 'pchip':
            offset = KNOT_OFFSET * min(step, float(np.diff(path.s).min()))
            knots = np.concatenate([knots - offset, knots + offset])
        uniform = np.linspace(0.0, length, count)
        # Uniform points very near a knot point would make slivers of grid intervals.
        near = np.abs(uniform[:, None] - knots[None, :]).min(axis=1, initial=np.inf)
        keep = (near > MIN_GRID_GAP * step) | (uniform == 0.0) | (uniform == length)
        grids = [np.union1d(uniform[keep], knots), uniform] if len(knots) else [uniform]
        free_ends = (self._rest_end_speed(spline, 0.0), self._rest_end_speed(spline, length))
        ends = [free_ends, (0.0, 0.0)] if any(free_ends) else [free_ends]
        # toppra's LP solver now and then declares a path uncontrollable that a slightly
        # different grid is not: rest in s, and the plain uniform grid, are tried next.
        for grid, end_speeds in itertools.product(grids, ends):
            found = self._refined(spline, grid, end_speeds)
            if found is not None:
                return found
        return None

    def _refined(self, spline: toppra.interpolator.AbstractGeometricPath, grid: np.ndarray,
                 ends: tuple[float, float]) -> tuple[float, _ConstantAcceleration] | None:
        """TOPP-RA's profile on ``grid`` from and to the path speeds ``ends`` [rad/s], refined,
        and its stretched duration [s] (see _toppra_profile); None if TOPP-RA fails or stalls
        on ``grid``."""
        best: tuple[float, _ConstantAcceleration] | None = None
        for _ in range(MAX_REFINEMENTS + 1):
            algorithm = toppra.algorithm.TOPPRA(self._constraints, spline, gridpoints=grid)
            _, sd, _ = algorithm.compute_parameterization(*ends)
            # A stop inside the path (ds/dt = 0) is no optimum here but a failed solve.
            if sd is None or not np.all(np.isfinite(sd)) or not np.all(sd[1:-1] > 0.0):
                break
            profile = _ConstantAcceleration(grid, np.maximum(sd, 0.0))
            times = _sample_times(profile.duration, self.sample_period)
            s, velocities, accelerations = _evaluate(spline, profile, times)
            excess = self._excess(velocities, accelerations)
            duration = profile.duration * max(1.0, float(excess.max()))
            if best is None or duration < best[0]:
                best = (duration, profile)
            over = excess > 1.0 + REFINE_TOLERANCE
            if not over.any():
                break
            pieces = np.unique(np.clip(np.searchsorted(grid, s[over], side='right') - 1,
                                       0, len(grid) - 2))
            grid = np.union1d(grid, 0.5 * (grid[pieces] + grid[pieces + 1]))
        return best

    def _rest_end_speed(self, spline: toppra.interpolator.AbstractGeometricPath,
                        s: float) -> float:
        """The path speed ds/dt [rad/s] allowed at the end ``s`` [rad]: 0 where the tangent
        dq/ds is nonzero; where it vanishes, the largest speed with |d2q/ds2| (ds/dt)^2
        within the acceleration limits (times END_SPEED_FRACTION)."""
        if np.abs(spline(s, 1)).max() > REST_TANGENT:
            return 0.0
        curvature = np.abs(spline(s, 2))
        curved = curvature > 0.0
        if not curved.any():
            return 0.0
        x_max = float(np.min(self.acceleration_limits[curved] / curvature[curved]))
        return float(np.sqrt(END_SPEED_FRACTION * x_max))

    def _trapezoid_profile(self, spline: toppra.interpolator.AbstractGeometricPath,
                           length: float, knots: np.ndarray) -> _ConstantAcceleration:
        """A conservative s(t) from rest to rest: constant path acceleration up to a cruise
        path speed, then constant deceleration, with bounds that hold along the whole path:
        |dq/ds| ds/dt <= v and |d2q/ds2| (ds/dt)^2 + |dq/ds| |d2s/dt2| <= a per joint, from
        the largest |dq/ds| and |d2q/ds2| of each joint along the path [rad/rad, rad/rad^2]
        (sampled, with the knots ``knots``, where a cubic's |d2q/ds2| peaks)."""
        s = np.union1d(np.linspace(0.0, length, FALLBACK_SAMPLES), knots)
        tangent = np.abs(spline(s, 1)).max(axis=0)
        curvature = np.abs(spline(s, 2)).max(axis=0)
        vmax, amax = self.velocity_limits, self.acceleration_limits
        moving, curved = tangent > 0.0, curvature > 0.0
        speed = min(np.min(vmax[moving] / tangent[moving], initial=np.inf),
                    np.sqrt(np.min(FALLBACK_CURVATURE_SHARE * amax[curved] / curvature[curved],
                                   initial=np.inf)))
        acceleration = float(np.min((amax[moving] - curvature[moving] * speed ** 2)
                                    / tangent[moving]))
        ramp = speed ** 2 / (2.0 * acceleration)  # path length to reach the cruise speed [rad]
        if 2.0 * ramp >= length:
            peak = np.sqrt(acceleration * length)
            return _ConstantAcceleration(np.array([0.0, 0.5 * length, length]),
                                         np.array([0.0, peak, 0.0]))
        return _ConstantAcceleration(np.array([0.0, ramp, length - ramp, length]),
                                     np.array([0.0, speed, speed, 0.0]))


def _evaluate(spline: toppra.interpolator.AbstractGeometricPath,
              profile: _ConstantAcceleration, times: np.ndarray, stretch: float = 1.0
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Path positions s (K,) [rad], joint velocities and accelerations (K, n) of ``profile``
    slowed by ``stretch`` at ``times`` (K,) [s] within [0, stretch * duration]."""
    s, s_dot, s_ddot = profile(np.minimum(times / stretch, profile.duration))
    tangent = spline(s, 1)
    velocities = tangent * (s_dot / stretch)[:, None]
    accelerations = (spline(s, 2) * (s_dot ** 2)[:, None]
                     + tangent * s_ddot[:, None]) / stretch ** 2
    return s, velocities, accelerations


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


def time_parameterize(path: SmoothPath, *, joint_names: Sequence[str],
                      velocity_limits: np.ndarray, acceleration_limits: np.ndarray,
                      sample_period: float,
                      grid_points: int = DEFAULT_GRID_POINTS) -> Trajectory:
    """``TrajectoryTimer(...).time(path)`` in one call (see TrajectoryTimer)."""
    return TrajectoryTimer(joint_names=joint_names, velocity_limits=velocity_limits,
                           acceleration_limits=acceleration_limits,
                           sample_period=sample_period, grid_points=grid_points).time(path)


def _sample_times(duration: float, period: float) -> np.ndarray:
    """0, period, 2 period, ... and ``duration`` [s], without a sliver at the end."""
    times = np.append(np.arange(int(np.ceil(duration / period))) * period, duration)
    if len(times) > 2 and times[-1] - times[-2] < 0.5 * period:
        times = np.delete(times, -2)
    return times


def limit_violations(trajectory: Trajectory, *, lower: np.ndarray, upper: np.ndarray,
                     velocity_limits: np.ndarray, acceleration_limits: np.ndarray,
                     tolerance: float = 1e-9) -> list[str]:
    """What in ``trajectory`` exceeds the limits (n,), one line per kind; empty if nothing
    (a trajectory without velocities or accelerations is checked as at rest there)."""
    problems = []
    zeros = np.zeros_like(trajectory.positions)
    velocities = zeros if trajectory.velocities is None else trajectory.velocities
    accelerations = zeros if trajectory.accelerations is None else trajectory.accelerations
    checks = (('position below lower limit', lower - trajectory.positions),
              ('position above upper limit', trajectory.positions - upper),
              ('velocity', np.abs(velocities) - velocity_limits),
              ('acceleration', np.abs(accelerations) - acceleration_limits))
    for label, excess in checks:
        worst = float(excess.max())
        if worst > tolerance:
            k, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
            problems.append(f'{label} exceeded by {worst:.3g} at sample {k}, joint {j}')
    return problems
