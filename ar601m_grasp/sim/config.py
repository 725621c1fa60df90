"""The simulated scene's numbers: world placement, table, physics, execution, lift criterion.

Every value is a frozen dataclass field with a description and a valid range (the metadata
that ``ar601m_grasp.ros.parameters`` turns into ROS parameters; config/sim.yaml mirrors them).
Poses and extents are in ``base_link`` (the torso, REP-103: x forward, y left, z up) unless
a name says ``world``; the simulator's world frame is base_link shifted up by
``SceneConfig.base_height`` (the floor is world z = 0).

The table's top is ``ar601m_grasp.scene.TableConfig``, the one the planner avoids too; the
simulator adds its legs and friction (PhysicalTableConfig).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ar601m_grasp.config_fields import check_ranges
from ar601m_grasp.config_fields import param as _param
from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.scene import BASE_HEIGHT_M, TableConfig
from ar601m_grasp.sim.kinect import KinectConfig

# OBJECTS.md: lift by at least 0.10 m, hold 2 s, slip under 0.02 m relative to the palm.
LIFT_HEIGHT_M = 0.10
LIFT_HOLD_S = 2.0
LIFT_MAX_SLIP_M = 0.02


@dataclass(frozen=True)
class PhysicalTableConfig(TableConfig):
    """The table as the simulator builds it: the top (scene.TableConfig) on four legs."""

    legs: bool = _param(True, 'give the table four legs down to the floor (else a slab only)')
    leg_width: float = _param(0.04, 'side of the square legs [m]', 0.01, 0.2)
    lateral_friction: float = _param(
        0.6, "table top's lateral friction; Bullet multiplies it with the object's [1]",
        0.0, 2.0)


@dataclass(frozen=True)
class SceneConfig:
    """Where the robot stands and the table it works at."""

    base_height: float = _param(BASE_HEIGHT_M, 'base_link (torso bottom) above the floor [m]',
                                0.1, 3.0)
    table: PhysicalTableConfig = field(default_factory=PhysicalTableConfig)

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.base_height + self.table.top_z - self.table.thickness <= 0.0:
            raise InvalidInputError(
                f'the table top (z {self.table.top_z} m in base_link, {self.table.thickness} m '
                f'thick) must lie above the floor (z {-self.base_height} m in base_link)')

    @property
    def base_in_world(self) -> np.ndarray:
        """base_link in the simulator's world (4, 4): a shift up by base_height [m]."""
        transform = np.eye(4)
        transform[2, 3] = self.base_height
        return transform

    @property
    def table_top_above_floor(self) -> float:
        """Height of the table top above the floor [m]."""
        return self.base_height + self.table.top_z


@dataclass(frozen=True)
class PhysicsConfig:
    """Bullet's solver and the robot's joint motors."""

    time_step: float = _param(1.0 / 240.0, 'physics time step [s] (Bullet default 1/240)',
                              1e-4, 0.02)
    solver_iterations: int = _param(
        150, 'constraint solver iterations per step; ~100-150 keep grasps stable', 10, 1000)
    gravity: float = _param(9.81, 'gravitational acceleration, along world -z [m/s^2]',
                            0.0, 20.0)
    arm_position_gain: float = _param(
        0.3, "arm motors' positionGain (Bullet's velocity-level position servo) [1]",
        0.001, 1.0)
    arm_velocity_gain: float = _param(1.0, "arm motors' velocityGain [1]", 0.0, 2.0)
    finger_position_gain: float = _param(0.3, "active finger motors' positionGain [1]",
                                         0.001, 1.0)
    finger_velocity_gain: float = _param(1.0, "active finger motors' velocityGain [1]",
                                         0.0, 2.0)
    mimic_position_gain: float = _param(0.5, "mimic follower motors' positionGain [1]",
                                        0.001, 1.0)
    finger_spinning_friction: float = _param(
        0.003, "fingers' and palm's torsional friction, a lever [m] (URDF: 0.002)", 0.0, 0.05)
    finger_rolling_friction: float = _param(
        0.0005, "fingers' and palm's rolling friction, a lever [m]", 0.0, 0.05)
    settle_time: float = _param(0.4, 'simulated time an object is let settle after placing [s]',
                                0.0, 5.0)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class ExecutionConfig:
    """When trajectory execution counts as done, and when as failed."""

    path_tolerance: float = _param(
        0.15, 'largest arm joint tracking error before execution aborts [rad]', 0.001, 3.0)
    goal_tolerance: float = _param(0.01, 'arm joint error at the end that counts as arrived '
                                   '[rad]', 1e-4, 1.0)
    goal_time: float = _param(1.0, 'time after the last point allowed to arrive [s]', 0.0, 30.0)
    start_tolerance: float = _param(
        0.05, 'largest jump of a first point at t = 0 from the current position [rad]',
        0.0, 3.14)
    limit_tolerance: float = _param(
        1e-3, 'slack on joint position limits, and relative slack on velocity limits [1]',
        0.0, 0.5)
    mimic_tolerance: float = _param(
        0.02, 'largest mismatch of a given mimic joint value with its rule [rad]', 0.0, 1.0)
    collision_force: float = _param(
        5.0, 'normal force of a robot-table, robot-floor or arm-object contact that aborts '
        '[N]', 0.0, 1000.0)
    finger_stopped_speed: float = _param(
        0.05, 'a finger slower than this has stopped, on the object or at its target: the '
        "hand's goal velocity tolerance (joint_trajectory_controller's "
        'stopped_velocity_tolerance) [rad/s]', 1e-4, 10.0)
    velocity_window: float = _param(
        0.1, "a joint's measured velocity is its displacement over this time: Bullet's joint "
        'velocity of a finger pressed on an object chatters at +-1.5 rad/s from step to step '
        'while the finger stays [s]', 0.0, 1.0)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class LiftCriterion:
    """OBJECTS.md's success of a grasp: lifted, held, not slipped."""

    min_lift: float = _param(LIFT_HEIGHT_M, 'rise of the object above its resting height [m]',
                             0.0, 2.0)
    hold_time: float = _param(LIFT_HOLD_S, 'time the object must stay lifted [s]', 0.0, 60.0)
    max_slip: float = _param(LIFT_MAX_SLIP_M,
                             'largest move of the object relative to the palm [m]', 0.0, 1.0)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class RegionConfig:
    """The reachable-region grid that random object poses are drawn from."""

    grid_step: float = _param(0.03, 'spacing of the table grid cells [m]', 0.005, 0.2)
    yaw_step_deg: float = _param(30.0, 'spacing of the object yaw and approach angles [deg]',
                                 5.0, 90.0)
    table_margin: float = _param(0.02, 'least distance of a footprint from the table edge [m]',
                                 0.0, 0.2)
    lift_check: bool = _param(True, 'a reachable grasp must also be reachable lifted by '
                              'LiftCriterion.min_lift')
    workspace_samples: int = _param(
        200_000, 'random arm configurations whose hand poses pre-select the grasp poses worth '
        'an IK solve', 1_000, 10_000_000)
    match_angle_deg: float = _param(
        25.0, 'a workspace sample within this angle of a grasp pose (and match_distance) '
        'makes it worth an IK solve, from that sample [deg]', 1.0, 90.0)
    match_distance: float = _param(0.05, 'see match_angle_deg [m]', 0.005, 0.5)
    seed: int = _param(0, 'seed of the workspace sample', 0, 2**31 - 1)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class SimNodeConfig:
    """Everything the ``sim`` node reads from config/sim.yaml (see ar601m_grasp.ros.sim_node)."""

    object: str = _param('bottle', "object placed at start-up: a shipped name or a URDF path, '' "
                         'for an empty table')
    gui: bool = field(default=False, metadata={
        'description': "open PyBullet's GUI window for a person to watch (needs a display; "
                       'without one the node fails at start-up with the reason); set '
                       'real_time_factor to 1 to watch in real time', 'read_only': True})
    random_initial_pose: bool = _param(False, 'place the start-up object at a random reachable '
                                       'pose (from seed) instead of its default pose')
    seed: int = _param(0, 'seed of the random start-up pose', 0, 2**31 - 1)
    noise_seed: int = _param(0, "seed of the Kinect's noise", 0, 2**31 - 1)
    cloud_rate: float = _param(2.0, 'rate of rendered clouds and CameraInfo [Hz]', 0.01, 60.0)
    joint_state_rate: float = _param(50.0, 'rate of /joint_states [Hz]', 0.1, 1000.0)
    real_time_factor: float = _param(
        1.0, 'simulated seconds per wall second the stepping thread aims at', 0.01, 1000.0)
    max_steps_per_cycle: int = _param(
        48, 'most physics steps per stepping cycle; a larger backlog is dropped, so that a slow '
        'render does not make the simulation race afterwards', 1, 100_000)
    step_period: float = _param(0.005, 'wall time between stepping cycles [s]', 1e-4, 1.0)
    feedback_period: float = _param(0.05, 'wall time between action feedback messages [s]',
                                    0.001, 10.0)
    base_frame: str = _param('base_link', 'frame of poses in the services')
    camera_frame: str = _param('camera_depth_optical_frame', 'frame of the cloud')
    cloud_topic: str = _param('camera/depth/points', 'organised sensor_msgs/PointCloud2')
    camera_info_topic: str = _param('camera/depth/camera_info', 'sensor_msgs/CameraInfo')
    joint_states_topic: str = _param('joint_states', 'sensor_msgs/JointState of all 20 joints')
    publish_clock: bool = _param(True, 'publish the simulated time (rosgraph_msgs/Clock) on '
                                 'clock_topic at joint_state_rate, for nodes run with '
                                 'use_sim_time')
    clock_topic: str = _param(
        'clock', "the simulated time's topic; relative: /clock at the root, /robot1/clock under "
        "/robot1, where nodes with use_sim_time need -r /clock:=clock (rclpy's clock follows "
        'the absolute /clock)')
    arm_controller_action: str = _param(
        'arm_controller/follow_joint_trajectory', "the arm's control_msgs/FollowJointTrajectory "
        'action (the 7 arm joints), named as a ros2_control joint_trajectory_controller serves it')
    hand_controller_action: str = _param(
        'hand_controller/follow_joint_trajectory', "the hand's FollowJointTrajectory action (the "
        '5 active finger joints; their mimic joints follow)')
    allow_partial_joints_goal: bool = _param(
        False, "accept goals that name only some of a controller's joints (the others hold), "
        "as joint_trajectory_controller's parameter of that name")
    reset_service: str = _param('reset_scene', 'our ResetScene service')
    ground_truth_service: str = _param('get_ground_truth', 'our GetGroundTruth service')
    home_arm_positions: tuple[float, ...] = _param(
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        'arm joint angles after a reset, in the URDF chain order (zero: hanging) [rad]',
        -3.2, 3.2)
    scene: SceneConfig = field(default_factory=SceneConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    execution: ExecutionConfig = field(default_factory=ExecutionConfig)
    lift: LiftCriterion = field(default_factory=LiftCriterion)
    region: RegionConfig = field(default_factory=RegionConfig)
    kinect: KinectConfig = field(default_factory=KinectConfig)

    def __post_init__(self) -> None:
        check_ranges(self)
