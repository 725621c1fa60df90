# Parameters of the hand_target node (ROS 2 parameter file): the fields of
# ar601m_grasp.ros.hand_target_node.HandTargetParameters (target.*: the pipeline's
# HandTargetConfig, ar601m_grasp.pipeline.pipeline_target_config), generated from the
# dataclasses; test_graph checks that they load and match the defaults.
# Keyed /** (any namespace, any node name): give this file to this node only (ros/graph.py).
/**:
  ros__parameters:
    robot:
      # URDF of the arm and hand; empty: the shipped AR-601M right arm
      urdf_path: ''
      # frame the hand target poses (the palm)
      palm_frame: 'r_palm'
      # fingertip frames, thumb first and index second
      tip_frames: ['r_thumb_tip', 'r_index_tip', 'r_middle_tip', 'r_ring_tip', 'r_pinky_tip']
      # the URDF's root frame; handles must be expressed in it
      base_frame: 'base_link'
    target:
      # spacing of the approach directions sampled around the handle axis [rad]; range [0.0174533,
      # 3.14159]
      approach_step: 0.5235987755982988
      # where the handle axis may lie in the palm frame: 0 = along the fingers' flexion axis, 1 =
      # perpendicular to the thumb-index line at S = d, between = that fraction of the angle
      # between them [-]; range [0, 1]
      tilt_fractions: [1.0, 0.5, 0.0]
      # tilt_fractions for a lying round handle. Measured (ladle, trial seeds 20-39): the 5 grasps
      # at tilt 0 all let it pivot in the hand; without tilt 0 it held in 17 of 20 (12 with), with
      # (1, 0.75, 0.5) in 18; seeds 0-19: 18 of 20 (19 with tilt 0) [-]; range [0, 1]
      lying_tilt_fractions: [1.0, 0.75, 0.5]
      # prior penalty of tilt 0 against tilt 1 (linear between) [-]; range [0, 100]
      weight_untilted: 0.05
      # the hand point put on the handle centre: 'open_tips' = the paper's B, midpoint of the open
      # thumb and index tips; 'pinch_tips' = their midpoint at S = d (the tips then land on the
      # surface); one of ['open_tips', 'pinch_tips']
      hand_centre: 'open_tips'
      # the hand approaches with the thumb and index pre-closed to S = d + this (open if wider);
      # the table check uses that shape [m]; range [0, 1]
      preshape_clearance: 0.06
      # spacing of the alternative grasp points along the handle axis, B at A + s axis (a low
      # handle centre can be out of the wrist's reach) [m]; range [0.001, 1]
      axial_step: 0.02
      # the grasp point stays this far inside the handle's ends (set it to half the extent or more
      # to grasp at the centre only) [m]; range [0, 1]
      axial_margin: 0.005
      # score penalty of moving the grasp point from the centre to an end [-]; range [0, 100]
      weight_axial: 0.3
      # back-off of the pre-grasp pose along the approach [m]; range [0, 0.5]
      pregrasp_distance: 0.12
      # largest upward component of the approach direction (approaches from below the handle are
      # dropped) [-]; range [-1, 1]
      max_approach_up: 0.2
      # smallest component of the approach along the horizontal shoulder-to-handle direction
      # (approaches from beyond the object, towards the torso, are dropped) [-]; range [-1, 1]
      min_approach_outward: -0.75
      # score weight of approaching downwards, from above [-]; range [0, 100]
      weight_above: 1.0
      # score weight of approaching away from the shoulder [-]; range [0, 100]
      weight_outward: 0.5
      # score weight of the IK solutions' joint-limit margin [-]; range [0, 100]
      weight_margin: 0.5
      # table top height in the base frame; the approaching (pre-shaped) hand must stay above it
      # (-10 disables) [m]; range [-10, 10]
      table_height: -0.13
      # margin of the approaching hand above the table [m]; range [0, 0.5]
      table_clearance: 0.015
      # stop the IK checks after this many reachable candidates (0: no limit); range [0, 1000]
      max_reachable: 4
      # IK-check at most this many candidates (0: no limit); range [0, 1000]
      max_ik_checks: 0
      # close the fingers at the reachable candidates, best first, until one is force closure, and
      # put that one first
      check_fingers: true
      # sampled arm configurations in the IK seed table (built once, ~0.1 s per 50k); range [100,
      # 5e+06]
      seed_samples: 50000
      # weight of orientation against position in the seed table: metres per unit of rotation-
      # matrix difference [m]; range [0, 10]
      seed_rotation_scale: 0.1
      # IK checks go in the order of (distance to the nearest sampled arm pose - this x prior): how
      # much prior buys of distance [m]; range [0, 10]
      seed_prior_weight: 0.02
      # IK descents from this many nearest samples of the seed table (then one from the current
      # configuration) before a candidate counts as unreachable; more find a collision-free
      # solution more often; range [1, 64]
      seed_neighbours: 4
      # when no candidate is reachable from seed_neighbours samples, check them again from this
      # many nearest samples, those tried skipped (0: no second pass); near the body most nearby
      # samples lead the elbow into the torso; range [0, 256]
      retry_seed_neighbours: 32
      # candidates whose nearest sampled pose is farther than this are taken as unreachable without
      # IK [m]; range [0, 10]
      seed_gate: 0.15
      # seed of the seed table sampling; range [0, 2.14748e+09]
      seed_rng: 0
      # handles farther than the arm reach plus this from the shoulder are rejected without IK [m];
      # range [0, 1]
      workspace_margin: 0.02
      # accepted position error of the palm at the target and the pre-grasp [m]; range [1e-09,
      # 0.05]
      ik_position_tolerance: 0.0001
      # accepted orientation error of the palm [rad]; range [1e-09, 0.5]
      ik_orientation_tolerance: 0.001
      # iterations of one IK descent from a seed (one from the seed table, one from the current
      # configuration); range [1, 1000]
      ik_max_iterations: 40
    fingers:
      # Coulomb friction coefficient at the contacts [-]; range [0, 5]
      friction: 0.5
      # edges of the linearised friction cones; range [3, 64]
      num_edges: 8
      # largest accepted |S - d| of the thumb-index pinch; beyond it the diameter is too large or
      # too small for the hand [m]; range [1e-06, 0.05]
      max_distance_error: 0.002
      # how far each finger is commanded past touching, into the surface, so that it presses [m];
      # range [0, 0.02]
      squeeze_margin: 0.002
      # a thumb/index tip this close to the surface is a contact; a pinch link deeper inside is
      # reported [m]; range [0.0001, 0.05]
      contact_tolerance: 0.005
      # grid of a finger flexion scan before root refinement; range [4, 2000]
      scan_steps: 24
      # points per phalanx segment for distances to the surface; range [2, 200]
      segment_samples: 7
      # bracket of a refined finger angle before the final linear interpolation, whose error is far
      # smaller [rad]; range [1e-09, 0.05]
      angle_tolerance: 0.004
      # a handle whose shells' radius changes more than this over its extent is treated as a cone
      # [m]; range [0, 1]
      taper_threshold: 0.003
      # fingers that never touch the handle close fully (else stay open)
      close_untouched: true
    scene:
      table:
        # height of the table top in base_link [m]; range [-2, 1]
        top_z: -0.13
        # near edge of the table along base_link x [m]; range [-2, 2]
        x_min: 0.15
        # far edge of the table along base_link x [m]; range [-2, 2]
        x_max: 0.75
        # right edge of the table along base_link y [m]; range [-2, 2]
        y_min: -0.6
        # left edge of the table along base_link y [m]; range [-2, 2]
        y_max: 0.3
        # thickness of the table top [m]; range [0.001, 1]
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
    # target.preshape_clearance values tried in turn when no palm orientation reaches the handle
    # with it (the pipeline does the same: a narrower hand fits above the ladle's low handle) [m];
    # range [0, 1]
    fallback_preshape_clearances: [0.03]
    # when no preshape finds a pose, each is tried again with the pre-grasp this far back, where
    # shorter than target.pregrasp_distance (the pipeline does the same: short cans reach no
    # pre-grasp 0.12 m back); 0: no second try [m]; range [0, 1]
    fallback_pregrasp_distance: 0.05
