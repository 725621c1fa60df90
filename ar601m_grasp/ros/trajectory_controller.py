"""control_msgs/FollowJointTrajectory as ros2_control's joint_trajectory_controller has it:
a goal checked against one controller's joints and turned into what the sim follows (a
Trajectory and its Tolerances), and the follower's state as the action's feedback.

The sim node serves two such controllers (``arm_controller``: the 7 arm joints;
``hand_controller``: the 5 active finger joints, whose mimic joints follow, as under
ros2_control, where mimic joints are not commanded). Goal checks, each ending the goal aborted
with its error code and an error_string that says what was wrong and what is valid:
- INVALID_GOAL: no joint names, no points, a malformed trajectory (sizes, times), a tolerance
  that is neither > 0, 0 (the controller's default) nor -1 (erased: not checked), positions or
  speeds the joints cannot follow (limits, a first point at t = 0 far from the current state);
- INVALID_JOINTS: a name that is not one of the controller's joints (or, unless
  allow_partial_joints_goal, a goal that does not name all of them), a multi-DOF trajectory or
  component tolerances (the AR-601M has no multi-DOF joints), a tolerance for another joint;
- OLD_HEADER_TIMESTAMP: a trajectory stamped to start at a time so long ago that it has ended
  (stamp 0: start now; a later stamp: start then).
joint_trajectory_controller rejects such goals at once and only logs why; a rejected goal has
no result in ROS 2, so ours accepts them and aborts with the code and the reason, which a client
can show (one that treats a rejection as a failure treats the abort so too).

Tolerances (JointTolerance): 0 = the controller's default, -1 = erased (not checked), > 0 =
this one; acceleration tolerances are accepted and not checked (the sim measures no
accelerations, as a controller without an acceleration state interface). goal_time_tolerance
0 = the default, -1 = erased: no limit (joint_trajectory_controller then waits for the goal
tolerance without end). Defaults: the arm, path ExecutionConfig.path_tolerance and goal
goal_tolerance; the hand, no path tolerance and goal position goal_tolerance with velocity
finger_stopped_speed (a finger stopped short by the object is outside it: a grasp's client
erases the hand's goal position, see ros.graph_robot).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance as JointToleranceMsg
from trajectory_msgs.msg import JointTrajectoryPoint

from ar601m_grasp.errors import GraspError, InvalidInputError
from ar601m_grasp.robot.trajectory import Trajectory
from ar601m_grasp.ros.conversions import (
    duration_to_seconds,
    msg_to_trajectory,
    seconds_to_duration,
    time_to_seconds,
)
from ar601m_grasp.sim.config import ExecutionConfig
from ar601m_grasp.sim.execution import JointTolerance, Tolerances, TrajectoryFollower

Result = FollowJointTrajectory.Result
# control_msgs/JointTolerance's special values: 0 keeps the default, -1 erases it.
DEFAULT_TOLERANCE, ERASED_TOLERANCE = 0.0, -1.0
# A given value this close to -1 is -1 (joint_trajectory_controller compares at float epsilon).
ERASED_MATCH = float(np.finfo(np.float32).eps)

ERROR_NAMES = {Result.SUCCESSFUL: 'SUCCESSFUL', Result.INVALID_GOAL: 'INVALID_GOAL',
               Result.INVALID_JOINTS: 'INVALID_JOINTS',
               Result.OLD_HEADER_TIMESTAMP: 'OLD_HEADER_TIMESTAMP',
               Result.PATH_TOLERANCE_VIOLATED: 'PATH_TOLERANCE_VIOLATED',
               Result.GOAL_TOLERANCE_VIOLATED: 'GOAL_TOLERANCE_VIOLATED'}
# The follower's outcome -> the action's error code (a collision stops the motion on its way:
# a path failure, its error_string says which contact).
OUTCOME_CODES = {'done': Result.SUCCESSFUL, 'blocked': Result.PATH_TOLERANCE_VIOLATED,
                 'collision': Result.PATH_TOLERANCE_VIOLATED,
                 'goal': Result.GOAL_TOLERANCE_VIOLATED}


class GoalError(GraspError):
    """A FollowJointTrajectory goal this controller cannot run: its error code and why."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class ControllerSpec:
    """One trajectory controller: its name, joints (in order) and default tolerances."""

    name: str
    joints: tuple[str, ...]
    path: JointTolerance = field(default_factory=JointTolerance)
    goal: JointTolerance = field(default_factory=JointTolerance)
    goal_time: float = 1.0
    allow_partial_joints_goal: bool = False


def controller_specs(config: ExecutionConfig, arm_joints: Sequence[str],
                     finger_joints: Sequence[str], *, allow_partial: bool = False
                     ) -> tuple[ControllerSpec, ControllerSpec]:
    """The arm's and the hand's controllers with their default tolerances (module docstring)."""
    arm = ControllerSpec('arm_controller', tuple(arm_joints),
                         path=JointTolerance(position=config.path_tolerance),
                         goal=JointTolerance(position=config.goal_tolerance),
                         goal_time=config.goal_time, allow_partial_joints_goal=allow_partial)
    hand = ControllerSpec('hand_controller', tuple(finger_joints),
                          goal=JointTolerance(position=config.goal_tolerance,
                                              velocity=config.finger_stopped_speed),
                          goal_time=config.goal_time, allow_partial_joints_goal=allow_partial)
    return arm, hand


def resolve_tolerance(default: float, given: float, what: str) -> float:
    """joint_trajectory_controller's rule: > 0 this one, -1 erased (0: not checked), 0 the
    default; anything else is an invalid goal."""
    if given > 0.0 and math.isfinite(given):
        return float(given)
    if abs(given - ERASED_TOLERANCE) < ERASED_MATCH:
        return 0.0
    if given == DEFAULT_TOLERANCE:
        return default
    raise GoalError(Result.INVALID_GOAL,
                    f"{what} is {given}; valid: > 0 (this tolerance), 0 (the controller's "
                    'default) or -1 (erased: not checked)')


def _tolerances(spec: ControllerSpec, given: Sequence[JointToleranceMsg], default: JointTolerance,
                kind: str) -> dict[str, JointTolerance]:
    resolved = {name: default for name in spec.joints}
    for tolerance in given:
        if tolerance.name not in resolved:
            raise GoalError(Result.INVALID_JOINTS,
                            f'{kind} names joint {tolerance.name!r}, which is not one of '
                            f"{spec.name}'s joints {list(spec.joints)}")
        what = f'{kind} of {tolerance.name}'
        base = resolved[tolerance.name]
        resolve_tolerance(0.0, tolerance.acceleration, f'{what}: acceleration')  # checked only
        resolved[tolerance.name] = JointTolerance(
            position=resolve_tolerance(base.position, tolerance.position, f'{what}: position'),
            velocity=resolve_tolerance(base.velocity, tolerance.velocity, f'{what}: velocity'))
    return resolved


def goal_to_follow(goal: FollowJointTrajectory.Goal, spec: ControllerSpec, *,
                   now: float) -> tuple[Trajectory, Tolerances, float]:
    """The goal's trajectory, its tolerances and its start delay [s] (``now``: the node's
    clock [s], against which a non-zero header stamp is the start time). GoalError if the
    controller cannot run it (see the module docstring)."""
    msg = goal.trajectory
    if not msg.joint_names:
        raise GoalError(Result.INVALID_GOAL, f'the trajectory names no joints; {spec.name} '
                                             f'moves {list(spec.joints)}')
    if not msg.points:
        raise GoalError(Result.INVALID_GOAL, 'the trajectory has no points; at least one is '
                                             'needed')
    if goal.multi_dof_trajectory.joint_names or goal.multi_dof_trajectory.points or \
            goal.component_path_tolerance or goal.component_goal_tolerance:
        raise GoalError(Result.INVALID_JOINTS,
                        f'a multi-DOF trajectory or component tolerances were given; {spec.name} '
                        f'has only single-DOF joints {list(spec.joints)}')
    unknown = [n for n in msg.joint_names if n not in spec.joints]
    if unknown:
        raise GoalError(Result.INVALID_JOINTS,
                        f"joint(s) {unknown} are not {spec.name}'s; its joints are "
                        f'{list(spec.joints)}')
    missing = [n for n in spec.joints if n not in msg.joint_names]
    if missing and not spec.allow_partial_joints_goal:
        raise GoalError(Result.INVALID_JOINTS,
                        f'the trajectory leaves out {missing}: {spec.name} takes goals for all of '
                        f'its joints {list(spec.joints)} (allow_partial_joints_goal is false)')
    try:
        trajectory = msg_to_trajectory(msg)
    except InvalidInputError as exc:
        raise GoalError(Result.INVALID_GOAL, f'invalid trajectory: {exc}') from exc
    path = _tolerances(spec, goal.path_tolerance, spec.path, 'path_tolerance')
    goal_tolerance = _tolerances(spec, goal.goal_tolerance, spec.goal, 'goal_tolerance')
    goal_time = resolve_tolerance(spec.goal_time,
                                  duration_to_seconds(goal.goal_time_tolerance),
                                  'goal_time_tolerance [s]')
    erased = abs(duration_to_seconds(goal.goal_time_tolerance) - ERASED_TOLERANCE) < ERASED_MATCH
    tolerances = Tolerances(path=path, goal=goal_tolerance,
                            goal_time=math.inf if erased else goal_time)
    delay = 0.0
    start = time_to_seconds(msg.header.stamp)
    if start != 0.0:
        delay = start - now
        if start + trajectory.duration < now:
            raise GoalError(Result.OLD_HEADER_TIMESTAMP,
                            f'the trajectory was stamped to start at {start:.3f} s and ended '
                            f'{now - start - trajectory.duration:.3f} s ago (now {now:.3f} s); '
                            'stamp 0 starts it on receipt')
    return trajectory, tolerances, max(delay, 0.0)


def feedback_of(follower: TrajectoryFollower) -> FollowJointTrajectory.Feedback:
    """The follower's state now as feedback: desired, actual and error (desired - actual) of
    its joints, their time from the start [s], and the index of the next point."""
    elapsed = seconds_to_duration(follower.elapsed)

    def point(positions: np.ndarray, velocities: np.ndarray) -> JointTrajectoryPoint:
        return JointTrajectoryPoint(positions=positions.tolist(), velocities=velocities.tolist(),
                                    time_from_start=elapsed)

    desired, actual = follower.desired, follower.actual
    feedback = FollowJointTrajectory.Feedback(joint_names=list(follower.names))
    feedback.desired = point(desired, follower.desired_velocity)
    feedback.actual = point(actual, follower.actual_velocity)
    feedback.error = point(desired - actual, follower.desired_velocity - follower.actual_velocity)
    feedback.index = follower.point_index
    return feedback


def result_of(code: int, message: str) -> FollowJointTrajectory.Result:
    """A result with its code and error_string."""
    return FollowJointTrajectory.Result(error_code=code, error_string=message)
