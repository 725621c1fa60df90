"""Smooth, time-parameterised joint trajectories: a spline through the waypoints (cubic, or
shape-preserving PCHIP), timed time-optimally within joint velocity and acceleration limits.

The timing is TOPP-RA (Pham and Pham 2018, "A new approach to time-optimal path
parameterization based on reachability analysis") on a grid of path positions s_i, with
x = (ds/dt)^2 and a constant path acceleration u = d2s/dt2 over each grid interval
(x_{i+1} = x_i + 2 (s_{i+1} - s_i) u_i). For the box limits of a joint arm the stage
problems are one-dimensional and have closed forms: at s_i each joint bounds u between two
lines in x, so the controllable sets are intervals [0, beta_i] found by one backward pass of
elementwise minima, and the greedy forward pass picks the largest reachable x. The whole
algorithm is a few numpy expressions per grid point (toppra, the library, solves each stage
as an LP in Python: about 2 ms for 40 points; this, about a tenth; the test compares both).

The limits hold at the grid points; between them a spline's accelerations can exceed them
(a PCHIP's d2q/ds2 steps at its knots). So the grid holds the knots, and is refined where a
sample exceeds the limits by more than REFINE_TOLERANCE; where any sample still exceeds a
limit, time is stretched uniformly (velocities scale by 1/r, accelerations by 1/r^2) and the
motion resampled, until every sample is within the limits: the limits hold at every returned
sample.

The cubic spline is clamped: its tangent dq/ds vanishes at both ends, so the joints are at
rest there at any path speed ds/dt. Asking for ds/dt = 0 at such an end as well made the
problem degenerate: near the end dq/ds -> 0 while d2q/ds2 does not, and on a coarse grid a
greedy forward pass could reach a grid point near the end from where the next one was
reachable only at ds/dt ~ 0 (one bottle transit: 3e-4 rad/s at the penultimate grid point,
565 s for the last grid interval of a 2 s motion). An end with zero tangent is therefore
given the largest path speed the acceleration limits allow there. A profile that stalls, or
is slower than a conservative trapezoidal time scaling of the path, is replaced by that
trapezoid.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Literal

import numpy as np
from scipy.interpolate import PchipInterpolator, PPoly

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
# rounding): the joints are at rest there at any path speed [rad/rad]. Inside the path a
# joint with a tangent this small is bound by its curvature alone (its acceleration is
# d2q/ds2 (ds/dt)^2, whatever d2s/dt2).
REST_TANGENT = 1e-9
# Fraction of the largest squared path speed the acceleration limits allow at a rest end that
# the profile starts or ends with: exactly on that bound, rounding makes the first grid
# interval infeasible.
END_SPEED_FRACTION = 0.99
# The fallback trapezoid gives this share of each joint's acceleration limit to the path's
# curvature (d2q/ds2 (ds/dt)^2), the rest to the path acceleration (dq/ds d2s/dt2).
FALLBACK_CURVATURE_SHARE = 0.5
# The fallback bounds |dq/ds| and |d2q/ds2| from this many samples along the path (and its
# knots); the stretch below catches what falls between them.
FALLBACK_SAMPLES = 64
# The grid is refined where a sample exceeds the limits by more than this factor (of time
# stretch), at most MAX_REFINEMENTS times (each one more pass of the profile).
REFINE_TOLERANCE = 0.1
MAX_REFINEMENTS = 1
# PCHIP's d2q/ds2 steps at its knots: grid points go this fraction of a grid step either side.
KNOT_OFFSET = 1e-3
# Grid points closer than this fraction of a uniform step to a knot point are dropped.
MIN_GRID_GAP = 0.05
SplineKind = Literal['cubic', 'pchip']
# A profile's samples: times (K,) [s], s (K,) [rad], joint velocities and accelerations
# (K, n), and the stretch its worst sample needs (<= 1: none).
_Samples = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]


def _frozen(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    array = check_finite(name, value, shape=shape).copy()
    array.setflags(write=False)
    return array


def clamped_cubic(s: np.ndarray, values: np.ndarray) -> PPoly:
    """The C2 cubic spline through ``values`` (m + 1, n) at the increasing knots ``s``
    (m + 1,), with zero tangent at both ends (the motion starts and ends at rest): scipy's
    ``CubicSpline(s, values, axis=0, bc_type='clamped')``, a quarter of its cost here (the
    test compares both). Knot slopes from the tridiagonal C2 conditions, then each piece in
    Hermite form."""
    h = np.diff(s)
    delta = np.diff(values, axis=0) / h[:, None]
    pieces = len(h)
    slopes = np.zeros_like(values)
    if pieces > 1:
        # Interior knot k: h_k m_{k-1} + 2 (h_{k-1} + h_k) m_k + h_{k-1} m_{k+1}
        #                = 3 (h_k delta_{k-1} + h_{k-1} delta_k), with m_0 = m_pieces = 0.
        rows = np.arange(pieces - 1)
        system = np.zeros((pieces - 1, pieces - 1))
        system[rows, rows] = 2.0 * (h[:-1] + h[1:])
        system[rows[1:], rows[:-1]] = h[2:]
        system[rows[:-1], rows[1:]] = h[:-2]
        slopes[1:-1] = np.linalg.solve(
            system, 3.0 * (delta[:-1] * h[1:, None] + delta[1:] * h[:-1, None]))
    width = h[:, None]
    coefficients = np.empty((4, pieces, values.shape[1]))
    coefficients[0] = (slopes[:-1] + slopes[1:] - 2.0 * delta) / width ** 2
    coefficients[1] = (3.0 * delta - 2.0 * slopes[:-1] - slopes[1:]) / width
    coefficients[2] = slopes[:-1]
    coefficients[3] = values[:-1]
    return PPoly.construct_fast(coefficients, s)


def spline_values(spline: PPoly, s: np.ndarray, nu: int = 0) -> np.ndarray:
    """``spline(s, nu)`` for the path positions ``s`` (K,) [rad]: the values (K, n) of the
    nu-th derivative, by scipy's own evaluation without ``PPoly.__call__``'s input handling
    (that was three quarters of a call here, ~13 calls a segment; the test compares both:
    ``_evaluate`` is scipy's private method, so a scipy that changed it fails that test). The
    width comes from the private coefficient array as well: the public ``c`` converts it
    through scipy's array API layer on every access, ~40 % of this call."""
    s = np.ascontiguousarray(s, dtype=np.float64)
    out = np.empty((len(s), spline._c.shape[2]))
    spline._evaluate(s, nu, spline.extrapolate, out)
    return out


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
        steps = np.abs(np.diff(waypoints, axis=0)).max(axis=1, initial=0.0)
        keep = np.concatenate([[True], steps > DUPLICATE_TOLERANCE])
        self.kind = kind
        self.waypoints = waypoints[keep]
        chords = np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(chords)])
        self.length = float(self.s[-1])
        self._spline: PPoly | None = None
        if len(self.waypoints) > 1 and kind == 'cubic':
            self._spline = clamped_cubic(self.s, self.waypoints)
        elif len(self.waypoints) > 1:
            self._spline = PchipInterpolator(self.s, self.waypoints, axis=0)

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
            fine = spline_values(self._spline, np.linspace(0.0, self.length, count))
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

    def spline(self) -> PPoly:
        """The piecewise cubic q(s) (scipy; ``spline(s, k)`` is its k-th derivative) (raises
        for a path without motion)."""
        if self._spline is None:
            raise InvalidInputError('a path of one point has no spline')
        return self._spline


class TrajectoryTimer:
    """Times paths from rest to rest within joint limits (n,): velocity [rad/s] and
    acceleration [rad/s^2], symmetric; samples every ``sample_period`` [s].

    ``grid_points``: the profile's grid along a path (more: closer to time-optimal, slower;
    40 give motions a few per cent slower than a 10 times finer grid).

    The motion follows the path exactly: q(t) = path(s(t)), s piecewise quadratic in t
    (constant path acceleration between grid points), so what was checked for collisions is
    what is executed. Accelerations are continuous along each grid interval and may step at
    grid points.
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

    def time(self, path: SmoothPath, *, grid_points: int | None = None) -> Trajectory:
        """The time-optimal motion along ``path`` from rest to rest, sampled every
        ``sample_period`` (the last sample at the end), within the limits at every sample.

        ``grid_points``: the profile's uniform grid (default: the timer's); the path's knots
        are added to it, and it is refined where the sampled motion exceeds the limits. The
        time-optimal profile is used unless it stalls (ds/dt = 0 over a grid interval) or is
        slower than the conservative trapezoid of ``_trapezoid_profile``, which then is used.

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
        found = self._optimal_profile(path, count)
        samples: _Samples | None = None
        if found is None or fallback.duration < found[0]:
            profile = fallback
        else:
            _, profile, samples = found
        stretch = 1.0
        for _ in range(MAX_STRETCHES):
            if samples is None or stretch != 1.0:
                times = _sample_times(stretch * profile.duration, self.sample_period)
                s, velocities, accelerations = _evaluate(spline, profile, times, stretch)
                # The samples returned are the samples checked; stretch until all are inside.
                ratio = float(self._excess(velocities, accelerations).max())
            else:  # the profile's own samples, evaluated while it was found
                times, s, velocities, accelerations, ratio = samples
            if ratio <= 1.0:
                break
            stretch *= ratio * (1.0 + STRETCH_MARGIN)
        else:
            raise PlanningError(f'the timed path still exceeds its limits by a factor '
                                f'{ratio:.4f} after {MAX_STRETCHES} stretches')
        positions = spline_values(spline, s)
        positions[0], positions[-1] = path.waypoints[0], path.waypoints[-1]
        velocities[0] = velocities[-1] = 0.0
        return Trajectory(self.joint_names, times, positions, velocities, accelerations)

    def _excess(self, velocities: np.ndarray, accelerations: np.ndarray) -> np.ndarray:
        """Per sample (K,), the time stretch that would bring it within the limits (<= 1:
        within them already): max(|v| / vmax, sqrt(|a| / amax)) over the joints."""
        return np.maximum((np.abs(velocities) / self.velocity_limits).max(axis=1),
                          np.sqrt((np.abs(accelerations) / self.acceleration_limits).max(axis=1)))

    def _optimal_profile(self, path: SmoothPath, count: int
                         ) -> tuple[float, _ConstantAcceleration, _Samples] | None:
        """The time-optimal s(t) along ``path``, its duration once stretched to the limits
        at its samples [s] and its unstretched samples, or None if it stalls.

        The grid: ``count`` uniform points, and the knots, where a cubic's |d2q/ds2| peaks
        (either side of each for PCHIP, whose d2q/ds2 steps there). Where a sample between
        grid points exceeds the limits by more than REFINE_TOLERANCE (which would stretch
        the whole motion), the grid intervals holding such samples are halved and the profile
        found again, up to MAX_REFINEMENTS times, keeping the fastest once stretched. At an
        end where the tangent vanishes the path speed is left free up to what the
        acceleration limits allow (see the module docstring); should the profile stall so,
        rest in s, and then the plain uniform grid, are tried.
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
        for grid, end_speeds in itertools.product(grids, ends):
            found = self._refined(spline, grid, end_speeds)
            if found is not None:
                return found
        return None

    def _refined(self, spline: PPoly, grid: np.ndarray, ends: tuple[float, float]
                 ) -> tuple[float, _ConstantAcceleration, _Samples] | None:
        """The profile on ``grid`` from and to the path speeds ``ends`` [rad/s], refined, and
        its stretched duration [s] (see _optimal_profile); None if it stalls on ``grid``."""
        best: tuple[float, _ConstantAcceleration, _Samples] | None = None
        for _ in range(MAX_REFINEMENTS + 1):
            sd = reachability_profile(spline_values(spline, grid, 1),
                                      spline_values(spline, grid, 2), np.diff(grid),
                                      velocity_limits=self.velocity_limits,
                                      acceleration_limits=self.acceleration_limits,
                                      end_speeds=ends)
            # A grid interval with ds/dt = 0 at both ends never ends: a failed solve. (One
            # point at 0 is a momentary stop that the greedy pass can make where the path
            # bends sharply near a rest end: the bottle transit of the tests does.)
            if sd is None or not np.all(sd[:-1] + sd[1:] > 0.0):
                break
            profile = _ConstantAcceleration(grid, sd)
            times = _sample_times(profile.duration, self.sample_period)
            s, velocities, accelerations = _evaluate(spline, profile, times)
            excess = self._excess(velocities, accelerations)
            ratio = float(excess.max())
            duration = profile.duration * max(1.0, ratio)
            if best is None or duration < best[0]:
                best = (duration, profile, (times, s, velocities, accelerations, ratio))
            over = excess > 1.0 + REFINE_TOLERANCE
            if not over.any():
                break
            pieces = np.unique(np.clip(np.searchsorted(grid, s[over], side='right') - 1,
                                       0, len(grid) - 2))
            grid = np.union1d(grid, 0.5 * (grid[pieces] + grid[pieces + 1]))
        return best

    def _rest_end_speed(self, spline: PPoly,
                        s: float) -> float:
        """The path speed ds/dt [rad/s] allowed at the end ``s`` [rad]: 0 where the tangent
        dq/ds is nonzero; where it vanishes, the largest speed with |d2q/ds2| (ds/dt)^2
        within the acceleration limits (times END_SPEED_FRACTION)."""
        at = np.array([s])
        if np.abs(spline_values(spline, at, 1)).max() > REST_TANGENT:
            return 0.0
        curvature = np.abs(spline_values(spline, at, 2)[0])
        curved = curvature > 0.0
        if not curved.any():
            return 0.0
        x_max = float(np.min(self.acceleration_limits[curved] / curvature[curved]))
        return float(np.sqrt(END_SPEED_FRACTION * x_max))

    def _trapezoid_profile(self, spline: PPoly,
                           length: float, knots: np.ndarray) -> _ConstantAcceleration:
        """A conservative s(t) from rest to rest: constant path acceleration up to a cruise
        path speed, then constant deceleration, with bounds that hold along the whole path:
        |dq/ds| ds/dt <= v and |d2q/ds2| (ds/dt)^2 + |dq/ds| |d2s/dt2| <= a per joint, from
        the largest |dq/ds| and |d2q/ds2| of each joint along the path [rad/rad, rad/rad^2]
        (sampled, with the knots ``knots``, where a cubic's |d2q/ds2| peaks)."""
        s = np.union1d(np.linspace(0.0, length, FALLBACK_SAMPLES), knots)
        tangent = np.abs(spline_values(spline, s, 1)).max(axis=0)
        curvature = np.abs(spline_values(spline, s, 2)).max(axis=0)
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


def _evaluate(spline: PPoly,
              profile: _ConstantAcceleration, times: np.ndarray, stretch: float = 1.0
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Path positions s (K,) [rad], joint velocities and accelerations (K, n) of ``profile``
    slowed by ``stretch`` at ``times`` (K,) [s] within [0, stretch * duration]."""
    s, s_dot, s_ddot = profile(np.minimum(times / stretch, profile.duration))
    tangent = spline_values(spline, s, 1)
    velocities = tangent * (s_dot / stretch)[:, None]
    accelerations = (spline_values(spline, s, 2) * (s_dot ** 2)[:, None]
                     + tangent * s_ddot[:, None]) / stretch ** 2
    return s, velocities, accelerations


def reachability_profile(tangents: np.ndarray, curvatures: np.ndarray, steps: np.ndarray, *,
                         velocity_limits: np.ndarray, acceleration_limits: np.ndarray,
                         end_speeds: tuple[float, float] = (0.0, 0.0)) -> np.ndarray | None:
    """The time-optimal path speeds ds/dt (N,) [rad/s] at N grid points, or None if no
    motion from the path speed ``end_speeds[0]`` to ``end_speeds[1]`` [rad/s] exists.

    TOPP-RA with constant path acceleration u_i over each grid interval (see the module
    docstring): x = (ds/dt)^2, x_{i+1} = x_i + 2 h_i u_i, |q'_j| sqrt(x) <= v_j at every grid
    point, and |q''_j x + q'_j u_i| <= a_j at both ends of each interval (toppra's
    'interpolation' scheme: at the far end, in terms of x_i, a row of tangent
    q'_j + 2 h_i q''_j and curvature q''_j).

    Args:
        tangents: dq/ds at the grid points (N, n) [rad/rad].
        curvatures: d2q/ds2 at the grid points (N, n) [rad/rad^2].
        steps: the grid intervals h_i = s_{i+1} - s_i (N - 1,) [rad], > 0.
        velocity_limits, acceleration_limits: (n,) [rad/s], [rad/s^2], > 0.
        end_speeds: the path speeds at the first and the last grid point.
    """
    h = steps[:, None]
    # The acceleration rows of interval i (2n; the last grid point's own n rows alone).
    row_tangents = np.vstack([np.hstack([tangents[:-1], tangents[1:] + 2.0 * h * curvatures[1:]]),
                              np.hstack([tangents[-1:], tangents[-1:]])])
    row_curvatures = np.vstack([np.hstack([curvatures[:-1], curvatures[1:]]),
                                np.hstack([curvatures[-1:], curvatures[-1:]])])
    limits = np.concatenate([acceleration_limits, acceleration_limits])
    tangent_size = np.abs(row_tangents)
    moving = tangent_size > REST_TANGENT
    with np.errstate(divide='ignore', invalid='ignore'):
        # x bound by the velocity limits, and by the curvature of rows with no tangent.
        speed = np.abs(tangents)
        x_limit = np.where(speed > REST_TANGENT, (velocity_limits / speed) ** 2,
                           np.inf).min(axis=1)
        curvature_size = np.abs(row_curvatures)
        still = ~moving & (curvature_size > 0.0)
        x_limit = np.minimum(x_limit, np.where(still, limits / curvature_size,
                                               np.inf).min(axis=1))
        # A row bounds u to [-c + d x, c + d x]; a row with no tangent, not at all.
        c = np.where(moving, limits / tangent_size, np.inf)
        d = np.where(moving, -row_curvatures / np.where(moving, row_tangents, 1.0), 0.0)
        # Those intervals meet where, for every pair of rows, -c_j + d_j x <= c_k + d_k x.
        slope = d[:, :, None] - d[:, None, :]
        pair = np.where(slope > 0.0, (c[:, :, None] + c[:, None, :]) / slope, np.inf)
        x_limit = np.minimum(x_limit, pair.min(axis=(1, 2)))
        # Backward pass, the controllable sets [lo_i, hi_i]: from x_i the next x_i + 2 h u lies
        # in [lo_{i+1}, hi_{i+1}] for some feasible u iff for every row
        # lo_{i+1} - 2 h c <= e x <= hi_{i+1} + 2 h c, where e = 1 + 2 h d.
        e = 1.0 + 2.0 * h * d[:-1]
        rising = moving[:-1] & (e > 0.0)
        falling = moving[:-1] & (e < 0.0)
        size = np.abs(np.where(rising | falling, e, 1.0))
        rise_offsets = np.where(rising, 2.0 * h * c[:-1] / size, np.inf)
        rise_gains = np.where(rising, 1.0 / size, 0.0)
        fall_offsets = np.where(falling, 2.0 * h * c[:-1] / size, np.inf)
        fall_gains = np.where(falling, 1.0 / size, 0.0)
        # While lo_{i+1} = 0 (everywhere but before a moving end) lo_i = 0 too (the offsets
        # are positive) and the falling rows' bound is fixed.
        at_rest = np.minimum(x_limit[:-1], fall_offsets.min(axis=1))
    count = len(x_limit)
    end_start, end_last = end_speeds[0] ** 2, end_speeds[1] ** 2
    if end_last > x_limit[-1]:
        return None
    # The passes are sequential: plain floats over each interval's rows (a numpy call per
    # grid point costs more than its arithmetic). Rows that do not bound hold inf and 0.
    lo, hi = [0.0] * count, [0.0] * count
    lo[-1] = hi[-1] = end_last
    for i, ra, rg, fa, fg, bound, rest in zip(
            range(count - 2, -1, -1), rise_offsets[::-1].tolist(), rise_gains[::-1].tolist(),
            fall_offsets[::-1].tolist(), fall_gains[::-1].tolist(), x_limit[-2::-1].tolist(),
            at_rest[::-1].tolist()):
        low, high = lo[i + 1], hi[i + 1]
        if low == 0.0:
            hi[i] = min(rest, *[o + g * high for o, g in zip(ra, rg)])
            continue
        hi[i] = min(bound, *[o + g * high for o, g in zip(ra, rg)],
                    *[o - g * low for o, g in zip(fa, fg)])
        lo[i] = max(0.0, *[g * low - o for o, g in zip(ra, rg)])
        if lo[i] > hi[i]:
            return None
    if not lo[0] <= end_start <= hi[0]:
        return None
    # Forward pass: the largest next x reachable with a feasible u, within the sets.
    x = [0.0] * count
    x[0] = now = end_start
    for i, c_row, d_row, twice in zip(range(count - 1), c.tolist(), d.tolist(),
                                      (2.0 * steps).tolist()):
        upper = min([ci + di * now for ci, di in zip(c_row, d_row)])
        x[i + 1] = now = max(lo[i + 1], min(hi[i + 1], now + twice * upper))
    return np.sqrt(x)


class _ConstantAcceleration:
    """The path parameter s(t) of a profile: between grid points s_i the path acceleration
    is constant, (sd_{i+1}^2 - sd_i^2) / (2 (s_{i+1} - s_i))."""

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
