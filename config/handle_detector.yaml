# Parameters of the handle_detector node (ROS 2 format): the names, defaults and ranges of
# ar601m_grasp.perception.config.HandleDetectorConfig (test_perception_config keeps them
# equal). Lengths in metres in base_link, angles in degrees.
# Keyed /** (any namespace, any node name): give this file to this node only (ros/graph.py).
/**:
  ros__parameters:
    # More points inside the workspace are randomly subsampled to this many; range [1000, 50000000]
    max_points: 2000000
    # Workspace box in base_link: x min [m]; range [-5.0, 5.0]
    workspace_x_min: 0.0
    # Workspace box in base_link: x max [m]; range [-5.0, 5.0]
    workspace_x_max: 1.2
    # Workspace box in base_link: y min [m]; range [-5.0, 5.0]
    workspace_y_min: -0.9
    # Workspace box in base_link: y max [m]; range [-5.0, 5.0]
    workspace_y_max: 0.7
    # Workspace box in base_link: z min [m]; range [-5.0, 5.0]
    workspace_z_min: -0.6
    # Workspace box in base_link: z max [m]; range [-5.0, 5.0]
    workspace_z_max: 0.6
    # Points farther than this from the base_link origin are dropped [m]; range [0.1, 20.0]
    max_range: 1.5
    # The camera in base_link, x [m] (noise and view angles; the URDF head camera's; detect_handles' viewpoint overrides it); range [-5.0, 5.0]
    viewpoint_x: 0.06
    # The camera in base_link, y [m]; range [-5.0, 5.0]
    viewpoint_y: 0.0
    # The camera in base_link, z [m]; range [-5.0, 5.0]
    viewpoint_z: 0.485
    # Seed of the random sampling (same cloud + seed = same handles); range [0, 2147483647]
    seed: 0
    # RANSAC inlier distance of the table plane [m]; range [0.001, 0.05]
    table_distance: 0.008
    # Plane hypotheses tried by the table RANSAC; range [1, 10000]
    table_ransac_iterations: 100
    # Random points the table RANSAC scores each hypothesis on; range [100, 100000]
    table_ransac_points: 2000
    # Largest angle between the table normal and base_link z [deg]; range [0.0, 90.0]
    table_max_tilt_deg: 25.0
    # Least fraction of the cropped points on the plane for it to be the table; range [0.0, 1.0]
    table_min_fraction: 0.15
    # Points this high above the table or higher belong to objects [m]; range [0.0, 0.1]
    object_min_height: 0.01
    # Points higher above the table are ignored [m]; range [0.01, 3.0]
    object_max_height: 0.5
    # Table points this close to an object (xy) take part in the clearance test [m]; range [0.0, 0.5]
    table_margin: 0.07
    # Cell of the voxel grid of object points [m]; range [0.0005, 0.05]
    voxel_size: 0.003
    # More object voxels are randomly subsampled to this many (bounds the time a cluttered or garbage cloud takes; a table-top scene has about 10,000); range [100, 10000000]
    max_object_voxels: 100000
    # DBSCAN neighbour distance between points of one object [m]; range [0.001, 0.2]
    cluster_distance: 0.01
    # DBSCAN core points have at least this many neighbours (itself included); range [1, 100]
    cluster_min_neighbours: 4
    # Clusters with fewer voxel points are dropped as noise; range [1, 100000]
    cluster_min_points: 40
    # Sample points on the objects, shared by their sizes (all points if fewer); range [10, 100000]
    num_samples: 400
    # Each object (cluster) gets at least this many of the samples (all its points if fewer); range [1, 100000]
    cluster_min_samples: 120
    # Neighbourhood radius of the first quadric pass [m] (original: 0.025); range [0.003, 0.2]
    neighbourhood_radius: 0.025
    # Second pass neighbourhood radius = this x the first pass curvature radius; range [0.2, 5.0]
    adaptive_scale: 2.0
    # Smallest second pass neighbourhood radius [m]; range [0.003, 0.2]
    neighbourhood_radius_min: 0.02
    # Largest second pass neighbourhood radius [m]; range [0.003, 0.2]
    neighbourhood_radius_max: 0.06
    # Ratio of successive neighbourhood radii of the scale levels; range [1.05, 4.0]
    scale_level_ratio: 1.45
    # Neighbourhood radius / voxel cell of its scale level; range [2.0, 20.0]
    points_per_radius: 4.5
    # Neighbourhoods with fewer points are rejected (original: 10); range [6, 1000]
    min_neighbours: 10
    # At most this many nearest points make a neighbourhood; range [10, 2000]
    max_neighbours: 64
    # Smallest handle radius [m]; range [0.001, 0.2]
    target_radius_min: 0.005
    # Largest handle radius [m] (open hand 0.118 m across, minus margins); range [0.001, 0.059]
    target_radius_max: 0.05
    # First pass keeps curvature radii within [min / f, max x f] of the target; range [1.0, 20.0]
    curvature_radius_factor: 2.0
    # Shells whose circle fit residual (rms) exceeds this are dropped: a box's cross-section is no circle [m]; range [0.0002, 0.05]
    shell_max_rms: 0.003
    # Or this x the depth noise at the range of the shell from the camera, if more (sensor.depth_sigma); range [0.0, 10.0]
    shell_rms_noise: 1.5
    # Width of the ring around a shell that must be empty [m] (original: 0.008); range [0.001, 0.1]
    affordance_gap: 0.008
    # A clear shell has at most this many points in its gap ring (original: < 5); range [0, 1000]
    gap_max_points: 4
    # A clear shell has at least this many points inside it (original: > 40); range [1, 10000]
    shell_min_points: 40
    # Step by which the clearance test grows the inner radius [m]; range [0.0005, 0.05]
    clearance_step: 0.002
    # Largest growth of the inner radius in the clearance test [m]; range [0.0, 0.1]
    clearance_max_growth: 0.008
    # An object without a cylinder handle tries again with its shells within this angle of the table normal ignoring the table in the clearance test [deg]; range [0.0, 90.0]
    clearance_upright_deg: 45.0
    # Shells whose centre lies within this of a seed shell axis align [m]; range [0.001, 0.2]
    alignment_distance: 0.02
    # Shells whose axes differ by at most this sine of the angle align; range [0.0, 1.0]
    alignment_orientation: 0.3
    # Shells whose radii differ by at most this align [m] (original: 0.003); range [0.0005, 0.05]
    alignment_radius: 0.006
    # A handle needs at least this many aligned shells (original: 5-15); range [1, 10000]
    alignment_min_shells: 8
    # At most this many clear shells are aligned (random subset beyond); range [10, 100000]
    alignment_max_shells: 1500
    # At most this many cylinder handles (alignment runs; original: 3-15); range [1, 1000]
    max_handles: 10
    # Gauss-Newton iterations of the cylinder fit to a handle's points; range [0, 100]
    refine_iterations: 6
    # A cylinder's radius is corrected by its width across the view when narrower (real depth cameras flatten curved surfaces); range [0, 1]
    refine_silhouette: true
    # Points within this of the handle surface join its cylinder fit [m]; range [0.0005, 0.05]
    refine_band: 0.006
    # Objects without a cylinder handle get a box handle if they fit a box; range [0, 1]
    box_enabled: true
    # Points whose |normal . up| is at most this are on a box side; range [0.0, 1.0]
    box_side_normal_cos: 0.35
    # Points within this of the fitted box surface count as fitting [m]; range [0.0005, 0.05]
    box_fit_distance: 0.006
    # Least fraction of an object's points that fit its box; range [0.0, 1.0]
    box_min_fit_fraction: 0.7
    # Widest graspable box (its smaller horizontal side) [m]; range [0.005, 0.118]
    box_max_width: 0.1
    # Lowest box that makes a handle [m]; range [0.0, 1.0]
    box_min_height: 0.02
    # A box handle scores its fit fraction times this: it is a fallback, so a cylinder handle of the same quality ranks first; range [0.0, 1.0]
    box_score_scale: 0.7
