"""Smooth paths and their time parameterisation: limits at every sample, rest to rest,
consistency of positions, velocities and accelerations, near time-optimality."""

import numpy as np
import pytest

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.planning import (
    SmoothPath,
    TimedTrajectory,
    TrajectoryTimer,
    limit_violations,
    time_parameterize,
)

VMAX = np.array([2.0, 2.0, 2.5, 2.5, 3.0, 3.0, 3.0])  # the AR-601M URDF's arm limits
AMAX = np.full(7, 4.0)
PERIOD = 0.01
WIDE = np.full(7, 10.0)


@pytest.fixture(scope='module')
def timer():
    return TrajectoryTimer(velocity_limits=VMAX, acceleration_limits=AMAX,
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


def test_a_point_stays_at_rest(timer):
    q = np.linspace(-0.3, 0.3, 7)
    trajectory = timer.time(SmoothPath(np.stack([q, q, q])))
    assert trajectory.times.tolist() == [0.0]
    np.testing.assert_array_equal(trajectory.positions[0], q)


def test_concatenation_plays_parts_in_turn(timer):
    a, b = random_paths(2, seed=6)
    b = b - b[0] + a[-1]  # b starts where a ends
    first, second = timer.time(SmoothPath(a)), timer.time(SmoothPath(b))
    joined = TimedTrajectory.concatenate([first, second])
    assert len(joined.times) == len(first.times) + len(second.times) - 1
    assert joined.duration == pytest.approx(first.duration + second.duration)
    np.testing.assert_array_equal(joined.positions[len(first.times) - 1], a[-1])
    assert np.all(np.diff(joined.times) > 0.0)
    with pytest.raises(InvalidInputError, match='do not meet'):
        TimedTrajectory.concatenate([second, first])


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
        TrajectoryTimer(velocity_limits=-VMAX, acceleration_limits=AMAX, sample_period=PERIOD)
    with pytest.raises(InvalidInputError):
        TrajectoryTimer(velocity_limits=VMAX, acceleration_limits=AMAX, sample_period=0.0)
    with pytest.raises(InvalidInputError):
        timer.time(SmoothPath(np.zeros((2, 3)) + [[0, 0, 0], [1, 1, 1]]))
    with pytest.raises(InvalidInputError):
        TimedTrajectory(np.array([0.0, 0.0]), np.zeros((2, 7)), np.zeros((2, 7)),
                        np.zeros((2, 7)))
    trajectory = time_parameterize(SmoothPath(np.eye(7)[:2]), velocity_limits=VMAX,
                                   acceleration_limits=AMAX, sample_period=PERIOD)
    assert trajectory.duration > 0.0
