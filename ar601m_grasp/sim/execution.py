"""Following time-parameterised joint trajectories on the simulated arm and hand.

A trajectory names any of the 7 arm joints and the hand's joints: the 5 active finger joints
(their mimic followers follow), or all 13, in which case each follower's values must match its
mimic rule (ExecutionConfig.mimic_tolerance). Joints it does not name hold their targets. It is
checked before it starts: known names, strictly increasing times, positions inside the URDF's
limits, speeds between points inside the velocity limits, a first point at t = 0 close to the
current state (a later first point is approached from the current state, as ROS controllers
do).

While it runs, the servos get the trajectory's state at the simulated time: cubic Hermite
between points when velocities are given, else linear. It stops early, holding where the arm
is, when an arm joint lags its target by more than ``path_tolerance`` (blocked), or when the
robot presses on the table or the floor, or an arm link (not the hand) on the object, harder
than ``collision_force``. The fingers have no path tolerance: a finger stopped by the object
is what a grasp is. After the last point the arm gets ``goal_time`` to arrive within
``goal_tolerance``; fingers count as arrived at their target or when they stop moving.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.robot.trajectory import Trajectory
from ar601m_grasp.sim.config import ExecutionConfig
from ar601m_grasp.sim.world import SimWorld

__all__ = ['ExecutionResult', 'Trajectory', 'TrajectoryFollower', 'cancel_all', 'execute',
           'start_following']

# A finger moving slower than this has stopped (on the object or at its target) [rad/s].
FINGER_STOPPED_SPEED = 0.05


@dataclass(frozen=True)
class ExecutionResult:
    """How a trajectory ended.

    outcome: 'done', 'blocked' (tracking error), 'collision', 'goal' (did not arrive),
    'cancelled'. duration is simulated time [s]; max_tracking_error over the arm joints [rad].
    """

    success: bool
    outcome: str
    message: str
    duration: float
    max_tracking_error: float


def _hermite(t: float, times: np.ndarray, positions: np.ndarray,
             velocities: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity (n,) of the trajectory at time t (clamped to its span)."""
    if t <= times[0]:
        return positions[0], np.zeros(positions.shape[1])
    if t >= times[-1]:
        return positions[-1], np.zeros(positions.shape[1])
    k = int(np.searchsorted(times, t, side='right')) - 1
    h = times[k + 1] - times[k]
    p0, p1 = positions[k], positions[k + 1]
    if velocities is None:
        slope = (p1 - p0) / h
        return p0 + slope * (t - times[k]), slope
    v0, v1 = velocities[k] * h, velocities[k + 1] * h
    s = (t - times[k]) / h
    s2, s3 = s * s, s * s * s
    position = ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * v0 + (-2 * s3 + 3 * s2) * p1
                + (s3 - s2) * v1)
    velocity = ((6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * v0 + (-6 * s2 + 6 * s) * p1
                + (3 * s2 - 2 * s) * v1) / h
    return position, velocity


class TrajectoryFollower:
    """A step hook that drives the named joints along a trajectory; see the module docstring.

    ``result`` is None while it runs. Add it with ``start_following``; ``cancel()`` stops it.
    """

    def __init__(self, world: SimWorld, trajectory: Trajectory,
                 config: ExecutionConfig | None = None) -> None:
        self.config = config or ExecutionConfig()
        model = world.model
        self.trajectory = trajectory
        arm, fingers = _split_joints(world, trajectory, self.config)
        self.arm_columns, self.arm_slots = arm
        self.finger_columns, self.finger_slots = fingers
        self.joint_names = frozenset(
            [model.arm_joint_names[i] for i in self.arm_slots]
            + [model.finger_active_names[i] for i in self.finger_slots])
        current = np.concatenate([world.arm_positions()[self.arm_slots],
                                  world.finger_active_positions()[self.finger_slots]])
        columns = [*self.arm_columns, *self.finger_columns]
        lower = np.concatenate([model.arm_lower[self.arm_slots],
                                model.finger_lower[self.finger_slots]])
        upper = np.concatenate([model.arm_upper[self.arm_slots],
                                model.finger_upper[self.finger_slots]])
        limit = np.concatenate([model.arm_velocity_limit[self.arm_slots],
                                world.finger_velocity_limit[self.finger_slots]])
        names = [trajectory.joint_names[c] for c in columns]
        times, positions = trajectory.times, trajectory.positions[:, columns]
        velocities = None if trajectory.velocities is None else \
            trajectory.velocities[:, columns]
        _check_limits(names, positions, lower, upper, self.config.limit_tolerance)
        if times[0] == 0.0:
            jump = np.abs(positions[0] - current)
            if jump.max(initial=0.0) > self.config.start_tolerance:
                j = int(np.argmax(jump))
                raise InvalidInputError(
                    f'the first point is at t = 0 but {names[j]} is {jump[j]:.3f} rad from its '
                    f'current angle (start_tolerance {self.config.start_tolerance} rad): start '
                    'at the current state or give the first point a time > 0')
            # Absorb the small difference, unless that would be too fast on the way to the
            # second point (measured: the arm, pushed by the closed hand, lay 0.035 rad from
            # the lift's first point, 3.5 rad/s over its first 10 ms): then reach the first
            # point at the speed limits first.
            too_fast = len(times) > 1 and bool(np.any(
                np.abs(positions[1] - current) / (times[1] - times[0])
                > limit * (1.0 + self.config.limit_tolerance)))
            if too_fast:
                times = np.concatenate([[0.0], times + float(np.max(jump / limit))])
                positions = np.vstack([current, positions])
                if velocities is not None:
                    velocities = np.vstack([np.zeros(len(columns)), velocities])
            else:
                positions = positions.copy()
                positions[0] = current
        else:
            times = np.concatenate([[0.0], times])
            positions = np.vstack([current, positions])
            if velocities is not None:
                velocities = np.vstack([np.zeros(len(columns)), velocities])
        _check_speeds(names, times, positions, velocities, limit, self.config.limit_tolerance)
        self._times, self._positions, self._velocities = times, positions, velocities
        self._n_arm = len(self.arm_slots)
        self._steps = 0
        self.elapsed = 0.0  # simulated time since the start [s]
        self.max_tracking_error = 0.0
        self.result: ExecutionResult | None = None
        self._cancel_reason: str | None = None
        self._desired = positions[0]

    @property
    def duration(self) -> float:
        """Time of the last point [s]."""
        return float(self._times[-1])

    @property
    def progress(self) -> float:
        """Fraction of the trajectory's time done, 0 to 1."""
        if self.duration <= 0.0 or self.elapsed + 1e-9 >= self.duration:
            return 1.0
        return self.elapsed / self.duration

    def cancel(self, reason: str = 'cancelled') -> None:
        """Stop at the next step, holding the current position."""
        self._cancel_reason = reason

    # --- StepHook -------------------------------------------------------------------------
    def before_step(self, world: SimWorld) -> None:
        if self.result is not None or self._cancel_reason is not None:
            return
        position, velocity = _hermite(self.elapsed + world.time_step, self._times,
                                      self._positions, self._velocities)
        self._desired = position
        n = self._n_arm
        if n:
            arm, arm_speed = world.arm_target.copy(), np.zeros(world.model.n_arm)
            arm[self.arm_slots], arm_speed[self.arm_slots] = position[:n], velocity[:n]
            world.command_arm(arm, arm_speed)
        if len(self.finger_slots):
            fingers = world.finger_target.copy()
            speed = np.zeros(len(fingers))
            fingers[self.finger_slots], speed[self.finger_slots] = position[n:], velocity[n:]
            world.command_fingers(fingers, speed)

    def after_step(self, world: SimWorld) -> bool:
        if self.result is not None:
            return True
        self._steps += 1
        self.elapsed = self._steps * world.time_step  # no drift from summing steps
        n = self._n_arm
        arm_now = world.arm_positions()[self.arm_slots]
        error = np.abs(arm_now - self._desired[:n])
        if n:
            self.max_tracking_error = max(self.max_tracking_error, float(error.max()))
        if self._cancel_reason is not None:
            return self._finish(world, False, 'cancelled', self._cancel_reason)
        collision = _collision(world, self.config.collision_force)
        if collision:
            return self._finish(world, False, 'collision', collision)
        if n and error.max() > self.config.path_tolerance:
            j = int(np.argmax(error))
            name = world.model.arm_joint_names[self.arm_slots[j]]
            return self._finish(world, False, 'blocked',
                                f'could not follow: {name} lags its target by {error[j]:.3f} rad '
                                f'(path_tolerance {self.config.path_tolerance} rad) at '
                                f't = {self.elapsed:.2f} s')
        if self.elapsed + 1e-9 < self.duration:
            return False
        arrived = error.max(initial=0.0) <= self.config.goal_tolerance
        fingers_settled = self._fingers_settled(world)
        if arrived and fingers_settled:
            return self._finish(world, True, 'done',
                                f'trajectory done in {self.elapsed:.2f} s (simulated)')
        if self.elapsed > self.duration + self.config.goal_time:
            if not arrived:
                j = int(np.argmax(error))
                name = world.model.arm_joint_names[self.arm_slots[j]]
                return self._finish(world, False, 'goal',
                                    f'did not arrive: {name} is {error[j]:.3f} rad from the '
                                    f'goal {self.config.goal_time} s after the last point '
                                    f'(goal_tolerance {self.config.goal_tolerance} rad)')
            return self._finish(world, True, 'done', 'trajectory done; fingers still moving')
        return False

    # --- internals ------------------------------------------------------------------------
    def _fingers_settled(self, world: SimWorld) -> bool:
        if not len(self.finger_slots):
            return True
        position, speed = (v[self.finger_slots] for v in world.finger_active_states())
        at_target = np.abs(position - self._positions[-1, self._n_arm:]) \
            <= self.config.goal_tolerance
        return bool(np.all(at_target | (np.abs(speed) < FINGER_STOPPED_SPEED)))

    def _finish(self, world: SimWorld, success: bool, outcome: str, message: str) -> bool:
        if not success and self._n_arm:
            # Hold where the arm is instead of pressing on towards a target it cannot reach.
            arm = world.arm_target.copy()
            arm[self.arm_slots] = world.arm_positions()[self.arm_slots]
            world.command_arm(arm)
        if len(self.finger_slots) and world.object_body is not None:
            if _hand_touches_object(world):
                world.mark_grasp()
            else:
                world.clear_grasp()
        self.result = ExecutionResult(success=success, outcome=outcome, message=message,
                                      duration=self.elapsed,
                                      max_tracking_error=self.max_tracking_error)
        return True


def start_following(world: SimWorld, follower: TrajectoryFollower) -> None:
    """Add a follower to the world's step hooks; InvalidInputError if another drives its joints."""
    for hook in world.hooks:
        if isinstance(hook, TrajectoryFollower) and hook.result is None:
            shared = sorted(hook.joint_names & follower.joint_names)
            if shared:
                raise InvalidInputError(f'joints {shared} already follow another trajectory; '
                                        'wait for it or cancel it')
    world.hooks.append(follower)


def execute(world: SimWorld, trajectory: Trajectory, config: ExecutionConfig | None = None, *,
            feedback: Callable[[TrajectoryFollower], None] | None = None) -> ExecutionResult:
    """Run a trajectory to its end (simulated time, as fast as possible); returns the outcome.

    Raises:
        InvalidInputError: the trajectory names unknown joints, leaves the limits, ...
    """
    follower = TrajectoryFollower(world, trajectory, config)
    start_following(world, follower)
    while follower.result is None:
        world.step()
        if feedback is not None:
            feedback(follower)
    return follower.result


# --- checks --------------------------------------------------------------------------------

def _split_joints(world: SimWorld, trajectory: Trajectory, config: ExecutionConfig
                  ) -> tuple[tuple[list[int], list[int]], tuple[list[int], list[int]]]:
    """(columns, slots) of the arm joints and of the active finger joints in the trajectory."""
    model = world.model
    names = trajectory.joint_names
    arm_index = {n: i for i, n in enumerate(model.arm_joint_names)}
    active_index = {n: i for i, n in enumerate(model.finger_active_names)}
    unknown = [n for n in names if n not in arm_index and n not in active_index
               and n not in model.mimic]
    if unknown:
        raise InvalidInputError(
            f'unknown joint name(s) {unknown}; valid: the arm {list(model.arm_joint_names)} and '
            f'the hand {list(model.finger_active_names)} (active), optionally with the mimic '
            f'joints {sorted(model.mimic)}')
    column = {n: c for c, n in enumerate(names)}
    for follower in (n for n in names if n in model.mimic):
        rule = model.mimic[follower]
        if rule.master not in column:
            raise InvalidInputError(f'mimic joint {follower!r} is given without its master '
                                    f'{rule.master!r}; name the active joint (the mimic '
                                    'joints are optional)')
        expected = rule.multiplier * trajectory.positions[:, column[rule.master]] + rule.offset
        mismatch = np.abs(trajectory.positions[:, column[follower]] - expected)
        if mismatch.max() > config.mimic_tolerance:
            k = int(np.argmax(mismatch))
            given = trajectory.positions[k, column[follower]]
            raise InvalidInputError(
                f'point {k}: mimic joint {follower!r} = {given:.4f} rad, but its rule '
                f'({rule.multiplier} * {rule.master} + {rule.offset}) gives {expected[k]:.4f} '
                f'rad (mimic_tolerance {config.mimic_tolerance} rad)')
    arm = [(column[n], i) for n, i in arm_index.items() if n in column]
    fingers = [(column[n], i) for n, i in active_index.items() if n in column]
    return ([c for c, _ in arm], [i for _, i in arm]), ([c for c, _ in fingers],
                                                         [i for _, i in fingers])


def _check_limits(names: Sequence[str], positions: np.ndarray, lower: np.ndarray,
                  upper: np.ndarray, tolerance: float) -> None:
    outside = (positions < lower - tolerance) | (positions > upper + tolerance)
    if outside.any():
        k, j = (int(v) for v in np.argwhere(outside)[0])
        raise InvalidInputError(
            f'point {k}: {names[j]} = {positions[k, j]:.4f} rad is outside its limits '
            f'[{lower[j]}, {upper[j]}] rad')


def _check_speeds(names: Sequence[str], times: np.ndarray, positions: np.ndarray,
                  velocities: np.ndarray | None, limit: np.ndarray, tolerance: float) -> None:
    allowed = limit * (1.0 + tolerance)
    if len(times) > 1:
        speed = np.abs(np.diff(positions, axis=0)) / np.diff(times)[:, None]
        if np.any(speed > allowed):
            k, j = (int(v) for v in np.argwhere(speed > allowed)[0])
            raise InvalidInputError(
                f'between t = {times[k]:.3f} s and {times[k + 1]:.3f} s {names[j]} would move at '
                f'{speed[k, j]:.2f} rad/s, above its velocity limit {limit[j]} rad/s (the '
                'trajectory starts from the current state)')
    if velocities is not None and np.any(np.abs(velocities) > allowed):
        k, j = (int(v) for v in np.argwhere(np.abs(velocities) > allowed)[0])
        raise InvalidInputError(f'point {k}: velocity of {names[j]} {velocities[k, j]:.2f} '
                                f'rad/s exceeds its limit {limit[j]} rad/s')


def _hand_touches_object(world: SimWorld) -> bool:
    body = world.require_object()
    return any(link in world.hand_links for link, _, _ in world.contacts(world.robot, body))


def _collision(world: SimWorld, force_limit: float) -> str:
    """A description of the first collision harder than ``force_limit`` [N], or ''."""
    for other, what in ((world.table, 'the table'), (world.floor, 'the floor')):
        for link, _, force in world.contacts(world.robot, other):
            if force > force_limit:
                return (f'collision: {world.link_name(link)} presses on {what} with '
                        f'{force:.1f} N (collision_force {force_limit} N)')
    if world.object_body is not None:
        for link, _, force in world.contacts(world.robot, world.object_body):
            if link not in world.hand_links and force > force_limit:
                return (f'collision: arm link {world.link_name(link)} hits the object with '
                        f'{force:.1f} N (collision_force {force_limit} N)')
    return ''


def cancel_all(world: SimWorld, reason: str) -> None:
    """Cancel every running trajectory; each ends (outcome 'cancelled') at the next step."""
    for hook in world.hooks:
        if isinstance(hook, TrajectoryFollower) and hook.result is None:
            hook.cancel(reason)
