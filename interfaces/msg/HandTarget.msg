# A hand target: where the palm must go so that the point midway between the open thumb and
# index tips lands on the handle's centre (the paper's A - B displacement).

# Palm frame (r_palm) target pose; position [m], orientation (x, y, z, w).
geometry_msgs/PoseStamped palm_target
# Pre-grasp palm pose, backed off from palm_target along the approach direction.
geometry_msgs/PoseStamped palm_pregrasp
# Displacement A - B: handle centre minus thumb-index midpoint, in palm_target.header.frame_id [m].
geometry_msgs/Vector3 displacement
# Candidate's score, higher is better [-].
float64 score
# True if the arm's inverse kinematics reaches palm_target.
bool reachable
# The arm's IK solution at palm_target (positions [rad]; empty when not reachable), a seed
# for the planner's IK so that it plans to the configuration the checks accepted.
sensor_msgs/JointState ik_solution
