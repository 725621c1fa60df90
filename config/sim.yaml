# Parameters of the sim node: the fields of SimNodeConfig (ar601m_grasp.sim.config),
# with their descriptions, units and ranges there (written by scripts/write_params_yaml.py).
# Keyed /** (any namespace, any node name): give this file to this node only (ros/graph.py).
/**:
  ros__parameters:
    # object placed at start-up: a shipped name or a URDF path, '' for an empty table
    object: 'bottle'
    # open PyBullet's GUI window for a person to watch (needs a display; without one the node fails
    # at start-up with the reason); set real_time_factor to 1 to watch in real time; read-only
    gui: false
    # place the start-up object at a random reachable pose (from seed) instead of its default pose
    random_initial_pose: false
    # seed of the random start-up pose; range [0, 2147483647]
    seed: 0
    # seed of the Kinect's noise; range [0, 2147483647]
    noise_seed: 0
    # rate of rendered clouds and CameraInfo [Hz]; range [0.01, 60.0]
    cloud_rate: 2.0
    # rate of /joint_states [Hz]; range [0.1, 1000.0]
    joint_state_rate: 50.0
    # simulated seconds per wall second the stepping thread aims at; range [0.01, 1000.0]
    real_time_factor: 1.0
    # most physics steps per stepping cycle; a larger backlog is dropped, so that a slow render
    # does not make the simulation race afterwards; range [1, 100000]
    max_steps_per_cycle: 48
    # wall time between stepping cycles [s]; range [0.0001, 1.0]
    step_period: 0.005
    # wall time between action feedback messages [s]; range [0.001, 10.0]
    feedback_period: 0.05
    # frame of poses in the services
    base_frame: 'base_link'
    # frame of the cloud
    camera_frame: 'camera_depth_optical_frame'
    # organised sensor_msgs/PointCloud2
    cloud_topic: 'camera/depth/points'
    # sensor_msgs/CameraInfo
    camera_info_topic: 'camera/depth/camera_info'
    # sensor_msgs/JointState of all 20 joints
    joint_states_topic: 'joint_states'
    # publish the simulated time (rosgraph_msgs/Clock) on clock_topic at joint_state_rate, for
    # nodes run with use_sim_time
    publish_clock: true
    # the simulated time's topic; relative: /clock at the root, /robot1/clock under /robot1, where
    # nodes with use_sim_time need -r /clock:=clock (rclpy's clock follows the absolute /clock)
    clock_topic: 'clock'
    # the arm's control_msgs/FollowJointTrajectory action (the 7 arm joints), named as a
    # ros2_control joint_trajectory_controller serves it
    arm_controller_action: 'arm_controller/follow_joint_trajectory'
    # the hand's FollowJointTrajectory action (the 5 active finger joints; their mimic joints
    # follow)
    hand_controller_action: 'hand_controller/follow_joint_trajectory'
    # accept goals that name only some of a controller's joints (the others hold), as
    # joint_trajectory_controller's parameter of that name
    allow_partial_joints_goal: false
    # our ResetScene service
    reset_service: 'reset_scene'
    # our GetGroundTruth service
    ground_truth_service: 'get_ground_truth'
    # arm joint angles after a reset, in the URDF chain order (zero: hanging) [rad]; range [-3.2,
    # 3.2]
    home_arm_positions: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    scene:
      # base_link (torso bottom) above the floor [m]; range [0.1, 3.0]
      base_height: 0.85
      table:
        # near edge of the table top along base_link x [m]; range [-3.0, 3.0]
        x_min: 0.15
        # far edge of the table top along base_link x [m]; range [-3.0, 3.0]
        x_max: 0.75
        # right edge of the table top along base_link y [m]; range [-3.0, 3.0]
        y_min: -0.6
        # left edge of the table top along base_link y [m]; range [-3.0, 3.0]
        y_max: 0.3
        # height of the table top in base_link [m]; range [-2.0, 1.0]
        top_z: -0.13
        # thickness of the table top [m]; range [0.001, 1.0]
        thickness: 0.04
        # give the table four legs down to the floor (else a slab only)
        legs: true
        # side of the square legs [m]; range [0.01, 0.2]
        leg_width: 0.04
        # table top's lateral friction; Bullet multiplies it with the object's [1]; range [0.0,
        # 2.0]
        lateral_friction: 0.6
    physics:
      # physics time step [s] (Bullet default 1/240); range [0.0001, 0.02]
      time_step: 0.004166666666666667
      # constraint solver iterations per step; ~100-150 keep grasps stable; range [10, 1000]
      solver_iterations: 150
      # gravitational acceleration, along world -z [m/s^2]; range [0.0, 20.0]
      gravity: 9.81
      # arm motors' positionGain (Bullet's velocity-level position servo) [1]; range [0.001, 1.0]
      arm_position_gain: 0.3
      # arm motors' velocityGain [1]; range [0.0, 2.0]
      arm_velocity_gain: 1.0
      # active finger motors' positionGain [1]; range [0.001, 1.0]
      finger_position_gain: 0.3
      # active finger motors' velocityGain [1]; range [0.0, 2.0]
      finger_velocity_gain: 1.0
      # mimic follower motors' positionGain [1]; range [0.001, 1.0]
      mimic_position_gain: 0.5
      # fingers' and palm's torsional friction, a lever [m] (URDF: 0.002); range [0.0, 0.05]
      finger_spinning_friction: 0.003
      # fingers' and palm's rolling friction, a lever [m]; range [0.0, 0.05]
      finger_rolling_friction: 0.0005
      # simulated time an object is let settle after placing [s]; range [0.0, 5.0]
      settle_time: 0.4
    execution:
      # largest arm joint tracking error before execution aborts [rad]; range [0.001, 3.0]
      path_tolerance: 0.15
      # arm joint error at the end that counts as arrived [rad]; range [0.0001, 1.0]
      goal_tolerance: 0.01
      # time after the last point allowed to arrive [s]; range [0.0, 30.0]
      goal_time: 1.0
      # largest jump of a first point at t = 0 from the current position [rad]; range [0.0, 3.14]
      start_tolerance: 0.05
      # slack on joint position limits, and relative slack on velocity limits [1]; range [0.0, 0.5]
      limit_tolerance: 0.001
      # largest mismatch of a given mimic joint value with its rule [rad]; range [0.0, 1.0]
      mimic_tolerance: 0.02
      # normal force of a robot-table, robot-floor or arm-object contact that aborts [N]; range
      # [0.0, 1000.0]
      collision_force: 5.0
      # a finger slower than this has stopped, on the object or at its target: the hand's goal
      # velocity tolerance (joint_trajectory_controller's stopped_velocity_tolerance) [rad/s];
      # range [0.0001, 10.0]
      finger_stopped_speed: 0.05
      # a joint's measured velocity is its displacement over this time: Bullet's joint velocity of
      # a finger pressed on an object chatters at +-1.5 rad/s from step to step while the finger
      # stays [s]; range [0.0, 1.0]
      velocity_window: 0.1
    lift:
      # rise of the object above its resting height [m]; range [0.0, 2.0]
      min_lift: 0.1
      # time the object must stay lifted [s]; range [0.0, 60.0]
      hold_time: 2.0
      # largest move of the object relative to the palm [m]; range [0.0, 1.0]
      max_slip: 0.02
    region:
      # spacing of the table grid cells [m]; range [0.005, 0.2]
      grid_step: 0.03
      # spacing of the object yaw and approach angles [deg]; range [5.0, 90.0]
      yaw_step_deg: 30.0
      # least distance of a footprint from the table edge [m]; range [0.0, 0.2]
      table_margin: 0.02
      # a reachable grasp must also be reachable lifted by LiftCriterion.min_lift
      lift_check: true
      # random arm configurations whose hand poses pre-select the grasp poses worth an IK solve;
      # range [1000, 10000000]
      workspace_samples: 200000
      # a workspace sample within this angle of a grasp pose (and match_distance) makes it worth an
      # IK solve, from that sample [deg]; range [1.0, 90.0]
      match_angle_deg: 25.0
      # see match_angle_deg [m]; range [0.005, 0.5]
      match_distance: 0.05
      # seed of the workspace sample; range [0, 2147483647]
      seed: 0
    kinect:
      # image width [px]; range [16, 4096]
      width: 640
      # image height [px]; range [16, 4096]
      height: 480
      # horizontal field of view [deg]; range [10.0, 120.0]
      horizontal_fov_deg: 57.0
      # vertical field of view [deg]; range [10.0, 120.0]
      vertical_fov_deg: 43.0
      # nearest depth with a return [m]; range [0.05, 10.0]
      min_range_m: 0.5
      # farthest depth with a return [m]; range [0.1, 20.0]
      max_range_m: 4.0
      # near clipping plane of the render, < min_range_m [m]; range [0.01, 5.0]
      render_near_m: 0.1
      # far clipping plane of the render, > max_range_m [m]; range [0.2, 50.0]
      render_far_m: 5.0
      # apply the noise model in capture()
      noise: true
      # sigma_z = base + quadratic (z - offset)^2: base [m]; range [0.0, 0.05]
      axial_noise_base_m: 0.0012
      # sigma_z quadratic coefficient [1/m]; range [0.0, 0.1]
      axial_noise_quadratic_per_m: 0.0019
      # sigma_z depth offset [m]; range [0.0, 5.0]
      axial_noise_offset_m: 0.4
      # std of the pixel offset a depth is read from [px]; range [0.0, 5.0]
      lateral_noise_px: 0.8
      # disparity resolution, 0 = no quantisation [px]; range [0.0, 1.0]
      disparity_step_px: 0.125
      # projector-camera baseline [m]; range [0.01, 0.5]
      baseline_m: 0.075
      # IR camera focal length for disparity [px]; range [100.0, 5000.0]
      disparity_focal_px: 580.0
