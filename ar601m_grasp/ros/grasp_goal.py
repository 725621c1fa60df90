"""The Grasp action's pieces that need no node: grasp_server's parameters, its stage error,
the choice of the goal's handle, and the cut of a plan at the grasp.

Kept apart from ``grasp_server_node`` so that the node module holds the node only; all of it
works on messages (ar601m_grasp_interfaces), none of it on rclpy.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
from ar601m_grasp_interfaces.action import Grasp
from ar601m_grasp_interfaces.msg import Handle as HandleMsg
from geometry_msgs.msg import PoseStamped

from ar601m_grasp.errors import GraspError
from ar601m_grasp.pipeline.config import PREGRASP_DISTANCE_M, PipelineConfig
from ar601m_grasp.ros.conversions import JointTrajectoryArrays, array_to_point, point_to_array

# The stages, in order: the names ar601m_grasp.pipeline gives them.
STAGES = ('perceive', 'select', 'target', 'fingers', 'plan', 'approach', 'close', 'lift',
          'hold')
# A sample of the plan equal to PlanArm's goal_state within this is the grasp [rad].
GOAL_MATCH_TOLERANCE = 1e-6
# The grasp's execution parameters are the ROS-free pipeline's (ar601m_grasp.pipeline), so
# that the action and `ar601m-grasp trial` grasp alike; their measurements are there.
_PIPELINE = PipelineConfig()


def _param(default, description: str, low: float | None = None, high: float | None = None,
           read_only: bool = False):
    metadata: dict = {'description': description, 'read_only': read_only}
    if low is not None or high is not None:
        metadata['range'] = (low, high)
    return field(default=default, metadata=metadata)


@dataclass(frozen=True)
class GraspServerConfig:
    """The node's parameters: the names it calls, its timeouts, and the grasp's motions."""

    action_name: str = _param('grasp', 'name of the Grasp action served', read_only=True)
    detect_service: str = _param('detect_handles', 'DetectHandles service', read_only=True)
    target_service: str = _param('compute_hand_target', 'ComputeHandTarget service',
                                 read_only=True)
    fingers_service: str = _param('solve_fingers', 'SolveFingers service', read_only=True)
    plan_service: str = _param('plan_arm', 'PlanArm service', read_only=True)
    execute_action: str = _param('execute_trajectory', 'ExecuteTrajectory action',
                                 read_only=True)
    ground_truth_service: str = _param('get_ground_truth', 'GetGroundTruth service',
                                       read_only=True)
    joint_states_topic: str = _param('joint_states', 'JointState topic of the current joints',
                                     read_only=True)
    server_wait: float = _param(2.0, 'wait for a service or action server to appear [s]',
                                0.0, 60.0)
    joint_state_wait: float = _param(2.0, 'wait for a first joint_states message [s]',
                                     0.0, 60.0)
    detect_timeout: float = _param(10.0, 'wait for the detector to answer [s]', 0.1, 600.0)
    target_timeout: float = _param(10.0, 'wait for the hand target to answer [s]', 0.1, 600.0)
    fingers_timeout: float = _param(10.0, 'wait for the finger solver to answer [s]',
                                    0.1, 600.0)
    plan_budget: float = _param(
        _PIPELINE.plan_timeout, "the planner's time budget per palm candidate "
                                '(PlanArm.timeout; PipelineConfig.plan_timeout) [s]',
        0.01, 600.0)
    max_plan_candidates: int = _param(
        _PIPELINE.max_plan_candidates, 'reachable palm candidates of the hand target planned '
                                       'in turn, best first, until one plans '
                                       '(PipelineConfig.max_plan_candidates)', 1, 100)
    pregrasp_distances: tuple[float, ...] = _param(
        (PREGRASP_DISTANCE_M,), "the pre-grasp's back-offs from the palm target along the "
                                'approach, tried in turn (each over all candidates); 0: the '
                                "hand target's own (ar601m_grasp.pipeline.PREGRASP_DISTANCE_M, "
                                'whose comment gives the measurement) [m]', 0.0, 0.5)
    max_motion_time: float = _param(
        _PIPELINE.max_trajectory_duration, 'longest arm trajectory accepted from the planner; '
                                           'a longer one counts as a failed candidate '
                                           '(PipelineConfig.max_trajectory_duration) [s]',
        1.0, 3600.0)
    plan_timeout: float = _param(30.0, 'wait for the planner to answer [s]', 0.1, 600.0)
    execute_slowdown: float = _param(
        3.0, 'wall seconds allowed per second of a motion: the sim drops steps and runs slower '
             'than real time when the CPU is short (measured ~2.5x on 2 busy cores) [-]',
        1.0, 100.0)
    execute_margin: float = _param(10.0, 'wait for a motion beyond its (slowed) duration [s]',
                                   0.1, 600.0)
    ground_truth_timeout: float = _param(5.0, 'wait for the ground truth [s]', 0.1, 600.0)
    cancel_timeout: float = _param(3.0, 'wait for a cancelled motion to stop [s]', 0.1, 60.0)
    default_timeout: float = _param(180.0, "the whole grasp's budget when the goal gives 0 [s]",
                                    1.0, 3600.0)
    lift_height: float = _param(_PIPELINE.lift_height, 'palm rise after the grasp '
                                '(PlanArm.lift_height; PipelineConfig.lift_height) [m]',
                                0.0, 0.5)
    preshape_time: float = _param(_PIPELINE.preshape_time, 'time to shape the hand before the '
                                  'approach (PipelineConfig.preshape_time) [s]', 0.01, 10.0)
    close_time: float = _param(_PIPELINE.close_time, 'time to close the fingers on the handle '
                               '(PipelineConfig.close_time) [s]', 0.01, 10.0)
    squeeze: float = _param(
        _PIPELINE.squeeze, "added to the thumb's and index's solved angles: the sim's position "
                           'servos press only as far as the target lies past the contact '
                           "(PipelineConfig.squeeze, whose description gives the measurement) "
                           '[rad]', 0.0, 1.5)
    wrap_squeeze: float = _param(
        _PIPELINE.wrap_squeeze, "added to the other fingers' solved angles on an upright "
                                "round handle (PipelineConfig.wrap_squeeze, whose description "
                                'gives the measurement) [rad]', 0.0, 1.5)
    hold_time: float = _param(2.0, 'time the arm holds the lifted object still before the '
                              "verdict (OBJECTS.md), in the robot's time (a trajectory: the "
                              "sim's simulated time) [s]", 0.0, 60.0)
    min_lift: float = _param(0.10, 'least object rise that counts as lifted (OBJECTS.md) [m]',
                             0.0, 1.0)
    max_slip: float = _param(0.02, 'largest slip in the hand (OBJECTS.md) [m]', 0.0, 1.0)


class GraspStageError(GraspError):
    """A stage ended the goal: ``stage`` and the reason (``canceled``: by the client)."""

    def __init__(self, stage: str, message: str, *, canceled: bool = False,
                 answered: bool = False) -> None:
        super().__init__(f'{stage}: {message}')
        self.stage, self.message, self.canceled = stage, message, canceled
        self.answered = answered  # the server answered, with success = false


def split_at_goal(trajectory: JointTrajectoryArrays, goal_names: list[str],
                  goal_positions: np.ndarray) -> tuple[JointTrajectoryArrays,
                                                       JointTrajectoryArrays | None]:
    """The plan up to the grasp (the first sample equal to the goal state) and the rest
    (times from its own start; None when the grasp is the last sample).

    Raises:
        GraspStageError('plan'): no sample equals the goal state.
    """
    index = {name: i for i, name in enumerate(trajectory.joint_names)}
    try:
        columns = [index[name] for name in goal_names]
    except KeyError as exc:
        raise GraspStageError('plan', f'goal_state joint {exc} is not in the trajectory '
                              f'{list(trajectory.joint_names)}') from exc
    error = np.max(np.abs(trajectory.positions[:, columns] - goal_positions), axis=1)
    hits = np.flatnonzero(error <= GOAL_MATCH_TOLERANCE)
    if hits.size == 0:
        raise GraspStageError('plan', f'no sample of the plan equals its goal_state (nearest '
                              f'{error.min():.2e} rad away): cannot find the grasp')
    k = int(hits[0])

    def part(first: int, last: int, shift: float) -> JointTrajectoryArrays:
        def rows(a):
            return None if a is None else a[first:last + 1]
        return JointTrajectoryArrays(trajectory.joint_names,
                                     trajectory.times[first:last + 1] - shift,
                                     trajectory.positions[first:last + 1],
                                     rows(trajectory.velocities), rows(trajectory.accelerations))

    last = len(trajectory.times) - 1
    approach = part(0, k, 0.0)
    return approach, (part(k, last, float(trajectory.times[k])) if k < last else None)


def backed_off(target: PoseStamped, pregrasp: PoseStamped, distance: float) -> PoseStamped:
    """``pregrasp`` moved along the line from ``target`` to it so that it lies ``distance``
    [m] from ``target`` (its orientation kept); 0 or coincident poses: ``pregrasp``."""
    p_target = point_to_array(target.pose.position)
    offset = point_to_array(pregrasp.pose.position) - p_target
    length = float(np.linalg.norm(offset))
    if distance == 0.0 or length < GOAL_MATCH_TOLERANCE:
        return pregrasp
    moved = copy.deepcopy(pregrasp)
    moved.pose.position = array_to_point(p_target + offset * (distance / length))
    return moved


def choose_handle(goal: Grasp.Goal, handles: list[HandleMsg]) -> tuple[int, HandleMsg]:
    """The goal's handle (its index and message); GraspStageError('select') says why none is."""
    if not handles:
        raise GraspStageError('select', 'no handle was detected: nothing graspable in view (is '
                              'there an object on the table?)')
    if goal.mode == Grasp.Goal.MODE_BEST:
        return 0, handles[0]
    if goal.mode == Grasp.Goal.MODE_INDEX:
        if not 0 <= goal.handle_index < len(handles):
            raise GraspStageError('select', f'handle_index {goal.handle_index} asked, but '
                                  f'{len(handles)} handle(s) were detected (valid 0..'
                                  f'{len(handles) - 1})')
        return goal.handle_index, handles[goal.handle_index]
    if goal.mode == Grasp.Goal.MODE_REGION:
        centre = point_to_array(goal.region_center)
        distances = [float(np.linalg.norm(point_to_array(h.center) - centre)) for h in handles]
        nearest = int(np.argmin(distances))
        if not distances[nearest] <= goal.region_radius:
            raise GraspStageError('select', f'no handle centre within {goal.region_radius:.3f} m '
                                  f'of {np.round(centre, 3).tolist()}: the nearest of '
                                  f'{len(handles)} lies {distances[nearest]:.3f} m away')
        return nearest, handles[nearest]
    raise GraspStageError('select', f'goal mode {goal.mode} is unknown; valid: MODE_BEST (0), '
                          'MODE_INDEX (1), MODE_REGION (2)')
