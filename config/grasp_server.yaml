# Parameters of the grasp_server node (ar601m_grasp/ros/grasp_server_node.py): the fields of
# GraspServerConfig (ar601m_grasp/ros/grasp_goal.py), with their descriptions, units and
# ranges there; the grasp's execution parameters default to the pipeline's
# (ar601m_grasp.pipeline.PipelineConfig). Waits are wall time; motions (hold_time too) are
# the robot's time.
grasp_server:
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
    # ExecuteTrajectory action; read-only
    execute_action: 'execute_trajectory'
    # GetGroundTruth service; read-only
    ground_truth_service: 'get_ground_truth'
    # JointState topic of the current joints; read-only
    joint_states_topic: 'joint_states'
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
    # the planner's time budget per palm candidate (PlanArm.timeout; PipelineConfig.plan_timeout)
    # [s]; range [0.01, 600.0]
    plan_budget: 2.0
    # reachable palm candidates of the hand target planned in turn, best first, until one plans
    # (PipelineConfig.max_plan_candidates); range [1, 100]
    max_plan_candidates: 16
    # the pre-grasp's back-offs from the palm target along the approach, tried in turn (each over
    # all candidates); 0: the hand target's own (ar601m_grasp.pipeline.PREGRASP_DISTANCE_M, whose
    # comment gives the measurement) [m]; range [0.0, 0.5]
    pregrasp_distances: [0.12]
    # longest arm trajectory accepted from the planner; a longer one counts as a failed candidate
    # (PipelineConfig.max_trajectory_duration) [s]; range [1.0, 3600.0]
    max_motion_time: 20.0
    # wait for the planner to answer [s]; range [0.1, 600.0]
    plan_timeout: 30.0
    # wall seconds allowed per second of a motion: the sim drops steps and runs slower than real
    # time when the CPU is short (measured ~2.5x on 2 busy cores) [-]; range [1.0, 100.0]
    execute_slowdown: 3.0
    # wait for a motion beyond its (slowed) duration [s]; range [0.1, 600.0]
    execute_margin: 10.0
    # wait for the ground truth [s]; range [0.1, 600.0]
    ground_truth_timeout: 5.0
    # wait for a cancelled motion to stop [s]; range [0.1, 60.0]
    cancel_timeout: 3.0
    # the whole grasp's budget when the goal gives 0 [s]; range [1.0, 3600.0]
    default_timeout: 180.0
    # palm rise after the grasp (PlanArm.lift_height; PipelineConfig.lift_height) [m]; range [0.0,
    # 0.5]
    lift_height: 0.13
    # time to shape the hand before the approach (PipelineConfig.preshape_time) [s]; range [0.01,
    # 10.0]
    preshape_time: 0.5
    # time to close the fingers on the handle (PipelineConfig.close_time) [s]; range [0.01, 10.0]
    close_time: 1.0
    # added to the thumb's and index's solved angles: the sim's position servos press only as far
    # as the target lies past the contact (PipelineConfig.squeeze, whose description gives the
    # measurement) [rad]; range [0.0, 1.5]
    squeeze: 0.3
    # added to the other fingers' solved angles on an upright round handle
    # (PipelineConfig.wrap_squeeze, whose description gives the measurement) [rad]; range [0.0,
    # 1.5]
    wrap_squeeze: 0.15
    # time the arm holds the lifted object still before the verdict (OBJECTS.md), in the robot's
    # time (a trajectory: the sim's simulated time) [s]; range [0.0, 60.0]
    hold_time: 2.0
    # least object rise that counts as lifted (OBJECTS.md) [m]; range [0.0, 1.0]
    min_lift: 0.1
    # largest slip in the hand (OBJECTS.md) [m]; range [0.0, 1.0]
    max_slip: 0.02
