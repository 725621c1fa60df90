# Parameters of the arm_planner node (ROS 2 parameter file). Generated from the config
# dataclasses (ar601m_grasp.ros.arm_planner_node.ArmPlannerNodeConfig, with
# ar601m_grasp.planning.config), then kept by hand; test_arm_planner_node checks that
# they load and match the defaults.
# Keyed /** (any namespace, any node name): give this file to this node only (ros/graph.py).
/**:
  ros__parameters:
    # frame of target poses, handles and trajectories (the URDF root); read-only
    planning_frame: 'base_link'
    # name of the PlanArm service; read-only
    service_name: 'plan_arm'
    # JointState topic giving start joints a request leaves out; read-only
    joint_states_topic: 'joint_states'
    # HandleArray topic of the detected handles (the object to grasp); read-only
    handles_topic: 'handles'
    # a handle whose centre lies this close to the target pinch point is the object being grasped
    # [m]; range [0.0, 1.0]
    object_match_distance: 0.05
    scene:
      table:
        # height of the table top in base_link [m]; range [-2.0, 1.0]
        top_z: -0.13
        # near edge of the table along base_link x [m]; range [-2.0, 2.0]
        x_min: 0.15
        # far edge of the table along base_link x [m]; range [-2.0, 2.0]
        x_max: 0.75
        # right edge of the table along base_link y [m]; range [-2.0, 2.0]
        y_min: -0.6
        # left edge of the table along base_link y [m]; range [-2.0, 2.0]
        y_max: 0.3
        # thickness of the table top [m]; range [0.001, 1.0]
        thickness: 0.04
        # whether the table is part of the collision scene
        enabled: true
      # clearance kept between the robot and the table [m]; range [0.0005, 0.2]
      padding: 0.01
      # clearance kept between non-adjacent links of the robot (arm, torso, head) [m]; range
      # [0.0005, 0.2]
      self_padding: 0.005
      # clearance kept between the robot and the target object outside the final approach [m];
      # range [0.0005, 0.2]
      object_padding: 0.02
      # clearance kept between the palm and the object on the final approach, where the fingers may
      # touch it [m]; range [0.0005, 0.2]
      contact_padding: 0.002
      # fingers merged with the palm into one convex hull for planning; each other finger (the
      # thumb) gets a hull of its own
      palm_hull_fingers: ['index', 'middle', 'ring', 'pinky']
    planner:
      # default planning time budget of one request, all stages [s]; range [0.001, 60.0]
      timeout: 1.0
      # RRTConnect range: longest edge added to a tree [rad]; range [0.01, 10.0]
      planner_range: 2.0
      # joint-space step (L2) between collision checks along an edge [rad]; range [0.001, 0.5]
      collision_resolution: 0.04
      # most shortcutting passes over the RRTConnect path (bounded by work, not by the clock, so
      # a busy machine plans the same path); range [0, 100]
      shortcut_passes: 6
      # wall-time cap of the shortcutting, a guard only [s]; range [0.0, 5.0]
      simplify_time: 0.2
      # largest joint step between checks of the final smooth path [rad]; range [0.001, 0.1]
      verify_resolution: 0.02
      # fraction of each padding the final smooth path must keep (below 1: edges checked every
      # collision_resolution may dip into the padding between checks) [-]; range [0.01, 1.0]
      verify_padding_scale: 0.5
      # distinct collision-free IK solutions of the grasp pose gathered before their approaches and
      # lifts are tried, nearest to the start first; range [1, 32]
      ik_candidates: 3
      # IK solves (different seeds) at most, until goal_candidates are feasible; range [1, 256]
      ik_attempts: 16
      # candidates (nearest to the start first) whose approach and lift are feasible, given to
      # RRTConnect as goals (more: more robust in clutter, slower); range [1, 32]
      goal_candidates: 1
      # smallest joint-space distance (L2) between two goal candidates [rad]; range [0.0, 10.0]
      goal_separation: 0.2
      # pre-grasp back-off along the palm normal when none is given [m]; range [0.0, 0.5]
      approach_distance: 0.06
      # the straight final approach may start closer to the grasp than the pre-grasp, where
      # IK meets a joint limit or a singularity, but not closer than this [m]; range [0.0, 0.5]
      min_approach_distance: 0.06
      # palm step of the straight approach and lift [m]; range [0.0005, 0.1]
      cartesian_step: 0.01
      # palm rotation step of the straight approach [rad]; range [0.001, 1.0]
      cartesian_rotation_step: 0.05
      # largest joint change between two Cartesian steps before the straight motion is declared
      # broken (IK branch switch) [rad]; range [0.001, 3.0]
      max_joint_jump: 0.15
      # fraction of the URDF joint velocity limits used [-]; range [0.01, 1.0]
      velocity_scale: 1.0
      # joint acceleration limits, one per arm joint [rad/s^2]; range [0.01, 100.0]
      acceleration_limits: [4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0]
      # TOPP-RA grid points per segment (more: closer to time-optimal, slower); range [10, 2000]
      timing_grid_points: 40
      # time between trajectory points [s]; range [0.001, 0.5]
      sample_period: 0.01
      # a start state this far outside a joint limit is clipped to it, farther is rejected [rad];
      # range [0.0, 0.5]
      start_tolerance: 0.01
      # seed of the IK seeds and restarts, of RRTConnect and of the shortcutting: the same request
      # gives the same plan (unless a time budget runs out); range [0, 2147483647]
      seed: 0
