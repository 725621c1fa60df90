# Parameters of the grasp_server node: the fields of GraspServerConfig (ar601m_grasp.ros.grasp_server_node),
# with their descriptions, units and ranges there (written by scripts/write_params_yaml.py).
# Keyed /** (any namespace, any node name): give this file to this node only (ros/graph.py).
/**:
  ros__parameters:
    # name of the Grasp action served; read-only
    action_name: 'grasp'
    # DetectHandles service; read-only
    detect_service: 'detect_handles'
    # ComputeHandTarget service; read-only
    target_service: 'compute_hand_target'
    # SolveFingers service; read-only
    fingers_service: 'solve_fingers'
    # PlanArm service; read-only
    plan_service: 'plan_arm'
    # the arm joints' control_msgs/FollowJointTrajectory action (a joint_trajectory_controller of
    # the 7 arm joints); read-only
    arm_controller_action: 'arm_controller/follow_joint_trajectory'
    # the hand's FollowJointTrajectory action (a joint_trajectory_controller of the 5 active finger
    # joints); read-only
    hand_controller_action: 'hand_controller/follow_joint_trajectory'
    # JointState topic of the current joints; read-only
    joint_states_topic: 'joint_states'
    # the robot's base frame; read-only
    base_frame: 'base_link'
    # wait for a service or action server to appear [s]; range [0.0, 60.0]
    server_wait: 2.0
    # wait for a first joint_states message [s]; range [0.0, 60.0]
    joint_state_wait: 2.0
    # wait for the detector to answer [s]; range [0.1, 600.0]
    detect_timeout: 10.0
    # wait for the hand target to answer [s]; range [0.1, 600.0]
    target_timeout: 10.0
    # wait for the finger solver to answer [s]; range [0.1, 600.0]
    fingers_timeout: 10.0
    # wait for the planner to answer [s]; range [0.1, 600.0]
    plan_timeout: 30.0
    # wall seconds allowed per second of a motion: the sim drops steps and runs slower than real
    # time when the CPU is short [-]; range [1.0, 100.0]
    execute_slowdown: 3.0
    # wait for a motion beyond its (slowed) duration [s]; range [0.1, 600.0]
    execute_margin: 10.0
    # wait for a cancelled motion to stop [s]; range [0.1, 60.0]
    cancel_timeout: 3.0
    # the whole grasp's budget when the goal gives 0 [s]; range [1.0, 3600.0]
    default_timeout: 180.0
    sequence:
      # how far the palm rises after the grasp; above OBJECTS.md's 0.10 m so that a little sag in
      # the hand still passes [m]; range [0.0, 0.5]
      lift_height: 0.13
      # planning budget per palm candidate [s]; range [0.01, 60.0]
      plan_timeout: 2.0
      # reachable palm candidates tried, best first, until one plans; range [1, 100]
      max_plan_candidates: 16
      # added to the thumb's and index's commanded angles beyond the finger solver's: a position
      # servo presses only as hard as its target lies past the contact. Measured (default poses,
      # bottle seeds 1-6): 0.2 and 0.25 let the ladle slip, 0.35 let the cup and two bottles slip,
      # 0.3 held all of them [rad]; range [0.0, 1.5]
      squeeze: 0.3
      # added to the middle, ring and little fingers' commanded angles on an upright round handle
      # (none on a box or a lying handle). Measured (trial seeds 0-19): the cup, pinched at its
      # rim, turned about the pinch in 6 of 20 without it and in 0 of 20 with 0.15 (seeds 0-9: 2 of
      # 10 with 0.08), the bottle slipped in 2 and 1; on the vitamin box 0.15 let 2 of 10 slip, on
      # the lying ladle 1 of 10, against none without [rad]; range [0.0, 1.5]
      wrap_squeeze: 0.15
      # time to move the fingers to their preshape [s]; range [0.01, 10.0]
      preshape_time: 0.5
      # time to close the fingers on the handle [s]; range [0.01, 10.0]
      close_time: 1.0
      # after the close, the fingers keep squeezing at their command this long before the lift (the
      # hand trajectory's last point is held): a close that ends once the fingers have stopped
      # leaves the object settling in the grasp [s]; range [0.0, 5.0]
      settle_time: 0.5
      # an arm plan that lasts longer is rejected and the next candidate planned (measured: TOPP-RA
      # timed one bottle plan at 149 s, the usual being 3-6 s) [s]; range [0.1, 3600.0]
      max_trajectory_duration: 20.0
      # time the arm holds the lifted object still before the verdict (OBJECTS.md), in the robot's
      # time [s]; range [0.0, 60.0]
      hold_time: 2.0
      # fail at close when the pinch fingers did not stop on something
      check_contact: true
      # a finger that stopped at least this short of its command is held by the object (the robot's
      # own contact and hold sense) [rad]; range [0.0, 1.5]
      contact_margin: 0.02
      # a finger the object held after the close that loses more than this fraction of its
      # shortfall during the hold says the object moved in the hand (the robot's own slip sense)
      # [-]; range [0.0, 1.0]
      slip_fraction: 0.8
      # only fingers that stopped at least this short of their command after the close count for
      # the slip sense (held firmly, not grazing) [rad]; range [0.0, 1.5]
      slip_min_shortfall: 0.1
      # a finger held firmly after the close (slip_min_shortfall) whose tip then moved more than
      # this in the palm frame by the end of the hold says the object moved in the hand (the
      # robot's own slip sense, from the measured finger angles) [m]; range [0.0, 0.2]
      slip_tip_travel: 0.015
      # the camera's slip sense: a depth frame after the close and one after the hold, the object
      # in each put into the palm frame, aligned (ICP): how far it moved in the hand
      # (pipeline.slip_view). A box turning in the pinch leaves the fingers still; the camera sees
      # it
      slip_view: false
      # the handle's centre moved more than this in the palm frame between the camera's two frames:
      # the object moved in the hand [m]; range [0.0, 0.2]
      slip_view_distance: 0.015
      # grasps tried in motion: when the robot's own senses say the hand closed on nothing or lost
      # the object, it backs out, perceives again and tries another palm pose, up to this many in
      # all; range [1, 10]
      max_attempts: 3
      # when no palm pose of a handle is reachable or plans, try the next handle (best first), then
      # each box across its other side
      try_other_handles: true
      # wall time after which no further handle is tried before motion (the target of a handle with
      # no reachable palm pose took 4 s of CPU, 22 s of wall time on a loaded machine) [s]; range
      # [0.0, 600.0]
      fallback_budget: 60.0
      # fail at the fingers stage unless the solver predicts force closure
      require_force_closure: false
