"""Following time-parameterised joint trajectories on the simulated arm and hand.

A trajectory names any of the 7 arm joints and the hand's joints: the 5 active finger joints
(their mimic followers follow), or all 13, in which case each follower's values must match its
mimic rule (ExecutionConfig.mimic_tolerance). Joints it does not name hold their targets. It is
checked before it starts: known names, strictly increasing times, positions inside the URDF's
limits, speeds between points inside the velocity limits, a first point at t = 0 close to the
current state (a later first point is approached from the current state, as ROS controllers
do).

While it runs, the servos get the trajectory's state at the simulated time: cubic Hermite
between points when velocities are given, else linear. Tolerances are those of
control_msgs/FollowJointTrajectory as ros2_control's joint_trajectory_controller applies them
(Tolerances: per joint, position and velocity, 0 = not checked): until the last point's time a
joint outside its path tolerance stops the motion (outcome 'blocked', holding where the arm
is); after it every joint must come within its goal tolerance within ``goal_time`` (else
'goal'). It also stops when the robot presses on the table or the floor, or an arm link (not
the hand) on the object, harder than ``collision_force`` ('collision'). Without tolerances
given (default_tolerances): the arm has ExecutionConfig's path_tolerance and goal_tolerance;
the fingers have no path tolerance and arrive when they stop (finger_stopped_speed) wherever
they are: a finger stopped by the object is what a grasp is. Velocities are displacements over
``velocity_window`` (Bullet's joint velocity chatters on a finger pressed on an object).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.robot.trajectory import Trajectory
from ar601m_grasp.sim.config import ExecutionConfig
from ar601m_grasp.sim.world import SimWorld

__all__ = ['ExecutionResult', 'JointTolerance', 'Tolerances', 'Trajectory', 'TrajectoryFollower',
           'cancel_all', 'default_tolerances', 'execute', 'start_following']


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


@dataclass(frozen=True)
class JointTolerance:
    """One joint's tolerance on its error from the trajectory: position [rad] and velocity
    [rad/s]; 0 is not checked (control_msgs/JointTolerance once its 0 = default and -1 = erased
    are resolved)."""

    position: float = 0.0
    velocity: float = 0.0

    def __post_init__(self) -> None:
        for name in ('position', 'velocity'):
            value = getattr(self, name)
            if not (value >= 0.0):  # NaN too
                raise InvalidInputError(f'a resolved {name} tolerance must be >= 0 (0: not '
                                        f'checked), got {value}')

    def violation(self, position_error: float, velocity_error: float) -> str:
        """What is outside the tolerance ('' if nothing), with the error and the tolerance."""
        if self.position > 0.0 and abs(position_error) > self.position:
            return f'position error {position_error:+.4g} rad (tolerance {self.position} rad)'
        if self.velocity > 0.0 and abs(velocity_error) > self.velocity:
            return (f'velocity error {velocity_error:+.4g} rad/s (tolerance {self.velocity} '
                    'rad/s)')
        return ''


@dataclass(frozen=True)
class Tolerances:
    """The tolerances of one trajectory, by joint name (a joint not named: not checked).

    path: while the trajectory runs; goal: after its last point, to be met within goal_time
    [s] (math.inf: no limit, as joint_trajectory_controller does with a goal_time of 0).
    """

    path: Mapping[str, JointTolerance] = field(default_factory=dict)
    goal: Mapping[str, JointTolerance] = field(default_factory=dict)
    goal_time: float = 1.0

    def __post_init__(self) -> None:
        if not (self.goal_time >= 0.0):
            raise InvalidInputError(f'goal_time must be >= 0 s (inf: no limit), got '
                                    f'{self.goal_time}')
        object.__setattr__(self, 'path', MappingProxyType(dict(self.path)))
        object.__setattr__(self, 'goal', MappingProxyType(dict(self.goal)))


def default_tolerances(config: ExecutionConfig, arm_joints: Sequence[str],
                       finger_joints: Sequence[str]) -> Tolerances:
    """The tolerances of a trajectory given none (see the module docstring)."""
    arm_path = JointTolerance(position=config.path_tolerance)
    arm_goal = JointTolerance(position=config.goal_tolerance)
    finger_goal = JointTolerance(velocity=config.finger_stopped_speed)
    return Tolerances(path={name: arm_path for name in arm_joints},
                      goal={**{name: arm_goal for name in arm_joints},
                            **{name: finger_goal for name in finger_joints}},
                      goal_time=config.goal_time)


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
                 config: ExecutionConfig | None = None, *,
                 tolerances: Tolerances | None = None) -> None:
        self.config = config or ExecutionConfig()
        model = world.model
        self.trajectory = trajectory
        arm, fingers = _split_joints(world, trajectory, self.config)
        self.arm_columns, self.arm_slots = arm
        self.finger_columns, self.finger_slots = fingers
        # The followed joints in model order: the arm's, then the active fingers'.
        self.names: tuple[str, ...] = (
            *(model.arm_joint_names[i] for i in self.arm_slots),
            *(model.finger_active_names[i] for i in self.finger_slots))
        self.joint_names = frozenset(self.names)
        self.tolerances = tolerances if tolerances is not None else default_tolerances(
            self.config, model.arm_joint_names, model.finger_active_names)
        none = JointTolerance()
        self._path = [self.tolerances.path.get(n, none) for n in self.names]
        self._goal = [self.tolerances.goal.get(n, none) for n in self.names]
        self._state_index = [world.joint_names.index(n) for n in self.names]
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
        shift = 0.0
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
                shift = float(np.max(jump / limit))
                times = np.concatenate([[0.0], times + shift])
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
        # The trajectory's own time = the follower's time - this [s] (the first point is
        # reached first when it starts too far from the current state for its timing).
        self._time_shift = shift
        self._times, self._positions, self._velocities = times, positions, velocities
        self._n_arm = len(self.arm_slots)
        self._steps = 0
        self.elapsed = 0.0  # simulated time since the start [s]
        self.max_tracking_error = 0.0
        self.result: ExecutionResult | None = None
        self._cancel_reason: str | None = None
        # The latest sample [rad, rad/s], in ``names`` order (the action's feedback reads them).
        self.desired = positions[0]
        self.desired_velocity = np.zeros(len(columns))
        self.actual = current
        self.actual_velocity = np.zeros(len(columns))
        # The last positions measured, for the velocity over velocity_window.
        self._history: deque[np.ndarray] = deque(
            maxlen=max(1, round(self.config.velocity_window / world.time_step)) + 1)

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

    @property
    def point_index(self) -> int:
        """The index of the next point of the trajectory as given (its first point: 0)."""
        given = self.trajectory.times
        following = int(np.searchsorted(given, self.elapsed - self._time_shift, side='right'))
        return min(following, len(given) - 1)

    def cancel(self, reason: str = 'cancelled') -> None:
        """Stop at the next step, holding the current position."""
        self._cancel_reason = reason

    def stop(self, world: SimWorld, reason: str) -> None:
        """End now (outcome 'cancelled'), holding the current position: its joints are free for
        another trajectory at once (a preempting goal). Call it between steps."""
        if self.result is None:
            self._cancel_reason = reason
            self._finish(world, False, 'cancelled', reason)

    # --- StepHook -------------------------------------------------------------------------
    def before_step(self, world: SimWorld) -> None:
        if self.result is not None or self._cancel_reason is not None:
            return
        position, velocity = _hermite(self.elapsed + world.time_step, self._times,
                                      self._positions, self._velocities)
        self.desired, self.desired_velocity = position, velocity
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
        _, positions, velocities, _ = world.joint_state()  # one query for all joints
        self.actual = positions[self._state_index]
        self._history.append(self.actual)
        if len(self._history) > 1:
            # Over a window: Bullet's joint velocity of a finger pressed on an object chatters
            # at +-1.5 rad/s from step to step while the finger stays where it is.
            self.actual_velocity = (self.actual - self._history[0]) / (
                (len(self._history) - 1) * world.time_step)
        else:
            self.actual_velocity = velocities[self._state_index]
        error = self.desired - self.actual
        velocity_error = self.desired_velocity - self.actual_velocity
        if n:
            self.max_tracking_error = max(self.max_tracking_error,
                                          float(np.abs(error[:n]).max()))
        if self._cancel_reason is not None:
            return self._finish(world, False, 'cancelled', self._cancel_reason)
        collision = _collision(world, self.config.collision_force)
        if collision:
            return self._finish(world, False, 'collision', collision)
        moving = self.elapsed + 1e-9 < self.duration
        if moving:
            for name, tolerance, e, v in zip(self.names, self._path, error, velocity_error):
                violation = tolerance.violation(e, v)
                if violation:
                    return self._finish(world, False, 'blocked',
                                        f'path tolerance violated: {name} {violation} at '
                                        f't = {self.elapsed:.2f} s{_hand_pressing(world)}')
            return False
        outside = [(name, violation) for name, tolerance, e, v
                   in zip(self.names, self._goal, error, velocity_error)
                   if (violation := tolerance.violation(e, v))]
        if not outside:
            return self._finish(world, True, 'done',
                                f'trajectory done in {self.elapsed:.2f} s (simulated)')
        goal_time = self.tolerances.goal_time
        if self.elapsed > self.duration + goal_time:
            name, violation = outside[0]
            return self._finish(world, False, 'goal',
                                f'goal tolerance violated: {name} {violation} {goal_time} s '
                                f'after the last point (goal_time){_hand_pressing(world)}')
        return False

    # --- internals ------------------------------------------------------------------------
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


def _hand_pressing(world: SimWorld) -> str:
    """', while <hand link> presses on the object with F N' for the hand's hardest contact
    with the object, or '' (none): the hand may touch the object, so such a contact is no
    collision, but an arm that lags its path while the hand presses is held by the object
    (a mug's loop under the little finger, 52-68 N, left the wrist 0.15 rad behind)."""
    if world.object_body is None:
        return ''
    pressing = [(force, link) for link, _, force in world.contacts(world.robot,
                                                                    world.object_body)
                if link in world.hand_links]
    if not pressing:
        return ''
    force, link = max(pressing)
    return f', while {world.link_name(link)} presses on the object with {force:.1f} N'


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
