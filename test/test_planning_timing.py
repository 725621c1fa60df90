"""Smooth paths and their time parameterisation: limits at every sample, rest to rest,
consistency of positions, velocities and accelerations, near time-optimality."""

import numpy as np
import pytest
import toppra.algorithm
import toppra.constraint
import toppra.interpolator
from scipy.interpolate import CubicSpline

import ar601m_grasp.planning.timing as timing
from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.planning import (
    SmoothPath,
    TrajectoryTimer,
    limit_violations,
    time_parameterize,
)
from ar601m_grasp.robot.trajectory import Trajectory

VMAX = np.array([2.0, 2.0, 2.5, 2.5, 3.0, 3.0, 3.0])  # the AR-601M URDF's arm limits
AMAX = np.full(7, 4.0)
PERIOD = 0.01
WIDE = np.full(7, 10.0)
FINE_GRID = 400  # TOPP-RA grid points of the reference timings (~10x the default)
# The arm's transit, start (hanging) to the bottle's pre-grasp, of a plan that lasted 657 s
# (bottle at its default pose, ArmPlanner with the pipeline's settings; 5 decimals [rad]).
# TOPP-RA on the default grid gave ds/dt = 3e-4 rad/s at its penultimate grid point: 565 s
# for the last 0.08 rad of a 2 s motion (the clamped spline's zero end tangent; see timing.py).
BOTTLE_TRANSIT = np.array([
    [0.00000, 0.00000, 0.00000, 0.00000, 0.00000, 0.00000, 0.00000],
    [-0.22321, 0.96096, -0.54456, 0.51614, 0.56979, -0.47498, -0.07177],
    [-0.11088, 0.58009, -0.42953, 0.86875, 0.11857, -0.10057, -0.29088],
    [-0.21653, 0.31552, -0.31937, 1.13982, -0.22943, 0.12547, -0.51368],
    [-0.30736, 0.27015, -0.28851, 1.19666, -0.30279, 0.15076, -0.57985],
])


NAMES = tuple(f'joint_{k}' for k in range(7))


@pytest.fixture(scope='module')
def timer():
    return TrajectoryTimer(joint_names=NAMES, velocity_limits=VMAX, acceleration_limits=AMAX,
                           sample_period=PERIOD)


def random_paths(count, seed=0):
    rng = np.random.default_rng(seed)
    return [np.cumsum(rng.uniform(-0.6, 0.6, (rng.integers(2, 9), 7)), axis=0)
            for _ in range(count)]


@pytest.mark.parametrize('kind', ['cubic', 'pchip'])
def test_limits_hold_at_every_sample(timer, kind):
    for waypoints in random_paths(6, seed=1 if kind == 'cubic' else 2):
        trajectory = timer.time(SmoothPath(waypoints, kind))
        assert limit_violations(trajectory, lower=-WIDE * 9, upper=WIDE * 9,
                                velocity_limits=VMAX, acceleration_limits=AMAX) == []
        # At rest at both ends, exactly on the first and last waypoint.
        np.testing.assert_array_equal(trajectory.positions[0], waypoints[0])
        np.testing.assert_array_equal(trajectory.positions[-1], waypoints[-1])
        assert not trajectory.velocities[0].any() and not trajectory.velocities[-1].any()
        steps = np.diff(trajectory.times)
        assert np.all(steps[:-1] == pytest.approx(PERIOD))
        # The last step ends on the motion's end: no sliver shorter than half a period.
        assert 0.5 * PERIOD <= steps[-1] <= 1.5 * PERIOD


def test_samples_are_consistent_derivatives(timer):
    """Velocities integrate to positions and accelerations to velocities (trapezoid rule)."""
    for waypoints in random_paths(4, seed=3):
        t = timer.time(SmoothPath(waypoints))
        dt = np.diff(t.times)[:, None]
        position_error = np.diff(t.positions, axis=0) - 0.5 * dt * (t.velocities[1:]
                                                                    + t.velocities[:-1])
        velocity_error = np.diff(t.velocities, axis=0) - 0.5 * dt * (t.accelerations[1:]
                                                                     + t.accelerations[:-1])
        assert np.abs(position_error).max() < 2e-4  # [rad] per 10 ms step
        # Acceleration is piecewise smooth (TOPP-RA switches); allow its jumps over one step.
        assert np.abs(velocity_error).max() < AMAX.max() * PERIOD


def test_path_passes_through_the_waypoints_and_stays_close():
    rng = np.random.default_rng(4)
    waypoints = np.cumsum(rng.uniform(-0.5, 0.5, (6, 7)), axis=0)
    for kind in ('cubic', 'pchip'):
        path = SmoothPath(waypoints, kind)
        np.testing.assert_allclose(path.spline()(path.s), waypoints, atol=1e-12)
        samples = path.sample(0.01)
        assert np.abs(np.diff(samples, axis=0)).max() <= 0.01


def test_pchip_never_leaves_the_waypoints_range():
    """PCHIP is monotone per joint between waypoints: no overshoot through a limit."""
    rng = np.random.default_rng(5)
    for _ in range(5):
        waypoints = np.cumsum(rng.uniform(-0.5, 0.5, (7, 7)), axis=0)
        waypoints[2:5, 0] = 0.4  # a joint held at a 'limit' over several waypoints
        path = SmoothPath(waypoints, 'pchip')
        fine = path.spline()(np.linspace(0.0, path.length, 2000))
        pieces = np.searchsorted(path.s, np.linspace(0.0, path.length, 2000), side='right') - 1
        pieces = np.clip(pieces, 0, len(waypoints) - 2)
        low = np.minimum(waypoints[pieces], waypoints[pieces + 1])
        high = np.maximum(waypoints[pieces], waypoints[pieces + 1])
        assert np.all(fine >= low - 1e-12) and np.all(fine <= high + 1e-12)


def test_single_joint_line_is_near_time_optimal(timer):
    """One joint moving D: bang-coast-bang needs D/v + v/a (or 2 sqrt(D/a) if v is not
    reached); TOPP-RA on a 40-point grid comes within a few per cent of it."""
    for distance in (0.2, 1.0, 3.0):
        waypoints = np.zeros((2, 7))
        waypoints[1, 0] = distance
        v, a = VMAX[0], AMAX[0]
        optimal = distance / v + v / a if distance > v * v / a else 2.0 * np.sqrt(distance / a)
        duration = timer.time(SmoothPath(waypoints, 'pchip')).duration
        assert optimal - 1e-6 <= duration <= 1.1 * optimal, (distance, duration, optimal)


def assert_valid_rest_to_rest(trajectory, waypoints):
    """Within the limits at every sample, on the end waypoints, and at rest at both ends: the
    first and last steps change the velocity by no more than the acceleration limit allows."""
    assert limit_violations(trajectory, lower=-WIDE * 9, upper=WIDE * 9, velocity_limits=VMAX,
                            acceleration_limits=AMAX) == []
    np.testing.assert_array_equal(trajectory.positions[[0, -1]], waypoints[[0, -1]])
    steps = np.diff(trajectory.times)
    assert np.all(np.abs(trajectory.velocities[1]) <= AMAX * steps[0] + 1e-9)
    assert np.all(np.abs(trajectory.velocities[-2]) <= AMAX * steps[-1] + 1e-9)


def rest_to_rest_lower_bound(waypoints):
    """No motion from rest to rest within the limits is faster than its slowest joint's
    bang-bang (or bang-coast-bang) over the joint's net displacement [s]."""
    distance = np.abs(waypoints[-1] - waypoints[0])
    return float(np.max(np.where(distance > VMAX ** 2 / AMAX, distance / VMAX + VMAX / AMAX,
                                 2.0 * np.sqrt(distance / AMAX))))


def test_bottle_transit_is_timed_near_optimally(timer):
    """Regression: the recorded bottle transit took 655 s on the default grid; now within a
    few per cent of a 10x finer grid's timing, and no faster than physically possible."""
    path = SmoothPath(BOTTLE_TRANSIT, 'cubic')
    trajectory = timer.time(path)
    fine = timer.time(path, grid_points=FINE_GRID).duration
    assert_valid_rest_to_rest(trajectory, BOTTLE_TRANSIT)
    assert rest_to_rest_lower_bound(BOTTLE_TRANSIT) <= trajectory.duration <= 1.15 * fine
    # Neighbouring grids too: the defect was not one unlucky grid.
    for count in (30, 39, 41, 60):
        assert timer.time(path, grid_points=count).duration <= 1.15 * fine, count


@pytest.mark.parametrize('kind', ['cubic', 'pchip'])
def test_coarse_grid_is_near_the_fine_grid(timer, kind):
    """The default grid (plus knots, refined where samples exceed the limits) times random
    paths within 10 % (cubic) or 40 % (PCHIP, whose d2q/ds2 steps at every knot) of a 10x
    finer grid: no uniform stretch of the whole motion for a local excess."""
    bound = 1.1 if kind == 'cubic' else 1.4
    for waypoints in random_paths(5, seed=9 if kind == 'cubic' else 10):
        path = SmoothPath(waypoints, kind)
        trajectory = timer.time(path)
        assert_valid_rest_to_rest(trajectory, waypoints)
        assert trajectory.duration <= bound * timer.time(path, grid_points=FINE_GRID).duration


@pytest.mark.parametrize('failure', ['no solution', 'stall', 'near stall'])
def test_a_failed_or_stalled_profile_is_replaced(timer, monkeypatch, failure):
    """When the profile finds nothing, or one with ds/dt = 0 (or ~0, as TOPP-RA gave on the
    bottle transit) over a grid interval, the conservative trapezoid times the path: valid,
    and a few times the optimum at worst, never a crawl."""
    path = SmoothPath(BOTTLE_TRANSIT, 'cubic')
    optimal = timer.time(path, grid_points=FINE_GRID).duration
    solve = timing.reachability_profile

    def broken(*args, **kwargs):
        if failure == 'no solution':
            return None
        sd = solve(*args, **kwargs).copy()
        middle = len(sd) // 2
        sd[middle:middle + 2] = 0.0 if failure == 'stall' else 3e-4
        return sd

    monkeypatch.setattr(timing, 'reachability_profile', broken)
    trajectory = timer.time(path)
    assert_valid_rest_to_rest(trajectory, BOTTLE_TRANSIT)
    assert 0.99 * optimal <= trajectory.duration <= 5.0 * optimal


class _ToppraPath(toppra.interpolator.AbstractGeometricPath):
    """toppra's view of one of our splines (the reference solver below)."""

    def __init__(self, path):
        self._path = path

    def __call__(self, s, order=0):
        return self._path.spline()(s, order)

    @property
    def dof(self):
        return self._path.waypoints.shape[1]

    @property
    def path_interval(self):
        return np.array([0.0, self._path.length])


@pytest.mark.parametrize('kind', ['cubic', 'pchip'])
def test_the_profile_is_toppras(kind):
    """The closed-form reachability passes give the path speeds of toppra's TOPP-RA (LP per
    stage, the same 'interpolation' discretisation) on the same grid and end speeds, and
    the limits hold at both ends of every grid interval."""
    constraints = [toppra.constraint.JointVelocityConstraint(np.column_stack([-VMAX, VMAX])),
                   toppra.constraint.JointAccelerationConstraint(np.column_stack([-AMAX, AMAX]))]
    for waypoints in random_paths(8, seed=11 if kind == 'cubic' else 12) + [BOTTLE_TRANSIT]:
        path = SmoothPath(waypoints, kind)
        grid = np.linspace(0.0, path.length, 40)
        spline = path.spline()
        tangents, curvatures, steps = spline(grid, 1), spline(grid, 2), np.diff(grid)
        for ends in ((0.0, 0.0), (0.3, 0.2)):
            ours = timing.reachability_profile(tangents, curvatures, steps,
                                               velocity_limits=VMAX, acceleration_limits=AMAX,
                                               end_speeds=ends)
            algorithm = toppra.algorithm.TOPPRA(constraints, _ToppraPath(path), gridpoints=grid)
            _, reference, _ = algorithm.compute_parameterization(*ends)
            if reference is None:
                assert ours is None
                continue
            np.testing.assert_allclose(ours, reference, rtol=1e-3, atol=1e-3)
            x = ours ** 2
            u = np.diff(x) / (2.0 * steps)
            for end in (slice(None, -1), slice(1, None)):
                acceleration = curvatures[end] * x[end, None] + tangents[end] * u[:, None]
                assert np.all(np.abs(acceleration) <= AMAX * (1.0 + 1e-9))
            assert np.all(np.abs(tangents) * ours[:, None] <= VMAX * (1.0 + 1e-9))


def test_a_point_stays_at_rest(timer):
    q = np.linspace(-0.3, 0.3, 7)
    trajectory = timer.time(SmoothPath(np.stack([q, q, q])))
    assert trajectory.times.tolist() == [0.0]
    np.testing.assert_array_equal(trajectory.positions[0], q)


def test_concatenation_plays_parts_in_turn(timer):
    a, b = random_paths(2, seed=6)
    b = b - b[0] + a[-1]  # b starts where a ends
    first, second = timer.time(SmoothPath(a)), timer.time(SmoothPath(b))
    joined = Trajectory.concatenate([first, second])
    assert len(joined.times) == len(first.times) + len(second.times) - 1
    assert joined.duration == pytest.approx(first.duration + second.duration)
    np.testing.assert_array_equal(joined.positions[len(first.times) - 1], a[-1])
    assert np.all(np.diff(joined.times) > 0.0)
    with pytest.raises(InvalidInputError, match='do not meet'):
        Trajectory.concatenate([second, first])


def test_limit_violations_names_what_is_exceeded(timer):
    trajectory = timer.time(SmoothPath(random_paths(1, seed=8)[0]))
    problems = limit_violations(trajectory, lower=np.full(7, -9.0), upper=np.full(7, 9.0),
                                velocity_limits=VMAX / 2, acceleration_limits=AMAX)
    assert len(problems) == 1 and problems[0].startswith('velocity')


def test_bad_inputs_are_rejected(timer):
    with pytest.raises(InvalidInputError):
        SmoothPath(np.zeros((0, 7)))
    with pytest.raises(InvalidInputError):
        SmoothPath(np.full((2, 7), np.nan))
    with pytest.raises(InvalidInputError):
        SmoothPath(np.zeros((2, 7)), 'bezier')
    with pytest.raises(InvalidInputError):
        TrajectoryTimer(joint_names=NAMES, velocity_limits=-VMAX, acceleration_limits=AMAX,
                        sample_period=PERIOD)
    with pytest.raises(InvalidInputError):
        TrajectoryTimer(joint_names=NAMES, velocity_limits=VMAX, acceleration_limits=AMAX,
                        sample_period=0.0)
    with pytest.raises(InvalidInputError, match='3 joint names for 7'):
        TrajectoryTimer(joint_names=NAMES[:3], velocity_limits=VMAX, acceleration_limits=AMAX,
                        sample_period=PERIOD)
    with pytest.raises(InvalidInputError):
        timer.time(SmoothPath(np.zeros((2, 3)) + [[0, 0, 0], [1, 1, 1]]))
    with pytest.raises(InvalidInputError):
        Trajectory(NAMES, np.array([0.0, 0.0]), np.zeros((2, 7)), np.zeros((2, 7)),
                   np.zeros((2, 7)))
    trajectory = time_parameterize(SmoothPath(np.eye(7)[:2]), joint_names=NAMES,
                                   velocity_limits=VMAX,
                                   acceleration_limits=AMAX, sample_period=PERIOD)
    assert trajectory.duration > 0.0


def test_clamped_cubic_is_scipys():
    """Our clamped cubic spline gives scipy's CubicSpline (clamped) and its first two
    derivatives, inside the knots and beyond them."""
    rng = np.random.default_rng(13)
    for count in (2, 3, 5, 12, 40):
        values = np.cumsum(rng.uniform(-0.5, 0.5, (count, 7)), axis=0)
        s = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.8, count - 1))])
        ours = timing.clamped_cubic(s, values)
        reference = CubicSpline(s, values, axis=0, bc_type='clamped')
        x = np.linspace(-0.05, s[-1] + 0.05, 300)
        for order in range(3):
            np.testing.assert_allclose(ours(x, order), reference(x, order), atol=1e-9)
        np.testing.assert_allclose(ours(s[[0, -1]], 1), 0.0, atol=1e-12)


@pytest.mark.parametrize('kind', ['cubic', 'pchip'])
def test_spline_values_are_scipys(kind):
    """The evaluation without PPoly.__call__'s input handling gives its values, derivatives
    of every order used, at knots, between them, at the ends and (extrapolated) beyond."""
    rng = np.random.default_rng(8)
    path = SmoothPath(np.cumsum(rng.normal(0.0, 0.3, (9, 7)), axis=0), kind)
    spline = path.spline()
    s = np.concatenate([path.s, rng.uniform(0.0, path.length, 50), [-0.01, path.length + 0.01]])
    for nu in (0, 1, 2):
        got = timing.spline_values(spline, s, nu)
        assert got.shape == (len(s), 7)
        np.testing.assert_array_equal(got, spline(s, nu))
