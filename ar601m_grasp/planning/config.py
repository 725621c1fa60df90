"""Configuration of the arm planner: the table, the collision scene, and the planner itself.

Frozen dataclasses whose fields carry a description and a range (the ROS parameters of the
``arm_planner`` node are declared from them; ``config/arm_planner.yaml`` holds the defaults).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.scene import TABLE_TOP_Z_M, TableConfig

TABLE_TOP_Z = TABLE_TOP_Z_M  # ar601m_grasp.scene: the robot's stance and the table
AR601M_PALM_HULL_FINGERS = ('index', 'middle', 'ring', 'pinky')
# Half-widths of the AR-601M's joint accelerations: none are in the URDF; 4 rad/s^2 brings each
# joint from rest to its URDF velocity limit (2-3 rad/s) in about half a second.
DEFAULT_ACCELERATION_LIMIT = 4.0


@dataclass(frozen=True)
class CollisionTableConfig(TableConfig):
    """The table (scene.TableConfig) as the planner's collision scene holds it."""

    enabled: bool = field(default=True, metadata={
        'description': 'whether the table is part of the collision scene'})


@dataclass(frozen=True)
class SceneConfig:
    """The collision scene: table, paddings (security margins) and the hand's hull groups.

    Paddings are coal security margins: a pair collides when its distance is below the
    padding. They must be positive: coal's boolean cylinder-cylinder test misses contacts of a
    few millimetres at a zero margin (measured here: 14 of 3000 random arm states), none with
    a margin of 5 mm or 1 mm.
    """

    table: CollisionTableConfig = field(default_factory=CollisionTableConfig)
    padding: float = field(default=0.01, metadata={
        'description': 'clearance kept between the robot and the table [m]',
        'range': (0.0005, 0.2)})
    self_padding: float = field(default=0.005, metadata={
        'description': 'clearance kept between non-adjacent links of the robot (arm, torso, '
                       'head) [m]',
        'range': (0.0005, 0.2)})
    object_padding: float = field(default=0.02, metadata={
        'description': 'clearance kept between the robot and the target object outside the '
                       'final approach [m]', 'range': (0.0005, 0.2)})
    contact_padding: float = field(default=0.002, metadata={
        'description': 'clearance kept between the palm and the object on the final '
                       'approach, where the fingers may touch it [m]', 'range': (0.0005, 0.2)})
    palm_hull_fingers: tuple[str, ...] = field(default=AR601M_PALM_HULL_FINGERS, metadata={
        'description': 'fingers merged with the palm into one convex hull for planning; each '
                       'other finger (the thumb) gets a hull of its own'})

    def __post_init__(self) -> None:
        if len(set(self.palm_hull_fingers)) != len(self.palm_hull_fingers):
            raise InvalidInputError(
                f'palm_hull_fingers must not repeat a finger, got {self.palm_hull_fingers}')


@dataclass(frozen=True)
class PlannerConfig:
    """RRTConnect, goals, Cartesian approach and lift, and time parameterisation."""

    timeout: float = field(default=1.0, metadata={
        'description': 'default planning time budget of one request, all stages [s]',
        'range': (0.001, 60.0)})
    planner_range: float = field(default=2.0, metadata={
        'description': 'RRTConnect range: longest edge added to a tree [rad]',
        'range': (0.01, 10.0)})
    collision_resolution: float = field(default=0.04, metadata={
        'description': 'joint-space step (L2) between collision checks along an edge [rad]',
        'range': (0.001, 0.5)})
    shortcut_passes: int = field(default=6, metadata={
        'description': 'most shortcutting passes over the RRTConnect path (bounded by work, '
                       'not by the clock, so a busy machine plans the same path)',
        'range': (0, 100)})
    simplify_time: float = field(default=0.2, metadata={
        'description': 'wall-time cap of the shortcutting, a guard only [s]',
        'range': (0.0, 5.0)})
    verify_resolution: float = field(default=0.02, metadata={
        'description': 'largest joint step between checks of the final smooth path [rad]',
        'range': (0.001, 0.1)})
    verify_padding_scale: float = field(default=0.5, metadata={
        'description': 'fraction of each padding the final smooth path must keep (below 1: '
                       'edges checked every collision_resolution may dip into the padding '
                       'between checks) [-]', 'range': (0.01, 1.0)})
    ik_candidates: int = field(default=3, metadata={
        'description': 'distinct collision-free IK solutions of the grasp pose gathered before '
                       'their approaches and lifts are tried, nearest to the start first',
        'range': (1, 32)})
    ik_attempts: int = field(default=16, metadata={
        'description': 'IK solves (different seeds) at most, until goal_candidates are '
                       'feasible', 'range': (1, 256)})
    goal_candidates: int = field(default=1, metadata={
        'description': 'candidates (nearest to the start first) whose approach and lift are '
                       'feasible, given to RRTConnect as goals (more: more robust in clutter, '
                       'slower)', 'range': (1, 32)})
    goal_separation: float = field(default=0.2, metadata={
        'description': 'smallest joint-space distance (L2) between two goal candidates [rad]',
        'range': (0.0, 10.0)})
    approach_distance: float = field(default=0.06, metadata={
        'description': 'pre-grasp back-off along the palm normal when none is given [m]',
        'range': (0.0, 0.5)})
    min_approach_distance: float = field(default=0.06, metadata={
        'description': 'the straight final approach may start closer to the grasp than the '
                       'pre-grasp, where IK meets a joint limit or a singularity, but not '
                       'closer than this [m]', 'range': (0.0, 0.5)})
    cartesian_step: float = field(default=0.01, metadata={
        'description': 'palm step of the straight approach and lift [m]',
        'range': (0.0005, 0.1)})
    cartesian_rotation_step: float = field(default=0.05, metadata={
        'description': 'palm rotation step of the straight approach [rad]',
        'range': (0.001, 1.0)})
    max_joint_jump: float = field(default=0.15, metadata={
        'description': 'largest joint change between two Cartesian steps before the '
                       'straight motion is declared broken (IK branch switch) [rad]',
        'range': (0.001, 3.0)})
    velocity_scale: float = field(default=1.0, metadata={
        'description': 'fraction of the URDF joint velocity limits used [-]',
        'range': (0.01, 1.0)})
    acceleration_limits: tuple[float, ...] = field(
        default=(DEFAULT_ACCELERATION_LIMIT,) * 7, metadata={
            'description': 'joint acceleration limits, one per arm joint [rad/s^2]',
            'range': (0.01, 100.0)})
    timing_grid_points: int = field(default=40, metadata={
        'description': 'TOPP-RA grid points per segment (more: closer to time-optimal, slower)',
        'range': (10, 2000)})
    sample_period: float = field(default=0.01, metadata={
        'description': 'time between trajectory points [s]', 'range': (0.001, 0.5)})
    start_tolerance: float = field(default=0.01, metadata={
        'description': 'a start state this far outside a joint limit is clipped to it, '
                       'farther is rejected [rad]', 'range': (0.0, 0.5)})
    seed: int = field(default=0, metadata={
        'description': 'seed of the IK seeds and restarts, of RRTConnect and of the '
                       'shortcutting: the same request gives the same plan (unless a '
                       'time budget runs out)', 'range': (0, 2**31 - 1)})
