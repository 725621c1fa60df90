# The fingers' closure on a handle: the mimic-joint solver's answer and its force-closure test.

# All 13 finger joints (5 active proximal + 8 mimic), positions [rad].
sensor_msgs/JointState finger_joints
# The 5 active proximal angles, in the order thumb, index, middle, ring, pinky [rad].
float64[] active_angles
# Distance S between the thumb tip and the index tip at the solution [m].
float64 thumb_index_distance
# |S - d|, d = the handle's diameter [m].
float64 distance_error
# True if the contacts achieve force closure.
bool force_closure
# Grasp quality: radius of the largest origin-centred ball in the grasp wrench space
# (Ferrari-Canny epsilon) [-]; 0 without force closure.
float64 epsilon
# Names of the links in contact with the handle.
string[] contact_links
# Contact points, one per contact_links entry, in the solved handle's header.frame_id [m].
geometry_msgs/Point[] contact_points
