# A graspable handle: a set of aligned cylindrical shells, or a box's graspable section.
# All geometry is in header.frame_id.

uint8 KIND_CYLINDER=0
uint8 KIND_BOX=1

# Frame and stamp of the cloud the handle came from.
std_msgs/Header header
# KIND_CYLINDER or KIND_BOX.
uint8 kind
# Centre of the handle, midway along its extent [m].
geometry_msgs/Point center
# Direction along the handle, unit length [-].
geometry_msgs/Vector3 axis
# Cylinder: radius [m]. Box: half the width across the fingers' wrap [m].
float64 radius
# Length along the axis [m].
float64 extent
# Detector's score, higher is better [-].
float64 score
# Boxes: full size along the box's own x, y, z axes [m]; zero for cylinders.
geometry_msgs/Vector3 box_size
# Boxes: orientation of the box's axes in header.frame_id (x, y, z, w); identity otherwise.
geometry_msgs/Quaternion box_orientation
# The aligned shells that make up the handle (empty for boxes).
Cylinder[] cylinders
# Index of the cloud cluster (object) the handle belongs to; -1 if unknown.
int32 cluster_id
# Number of cloud points supporting the handle [-].
uint32 num_points
# Where the whole object's points end along axis, from center [m] (min <= -extent/2,
# max >= extent/2): the planner's obstacle. Both 0: unknown (the handle's extent is used).
float64 object_span_min
float64 object_span_max
# Boxes around what lies beyond the handle's ends and is wider than it (the ladle's bowl):
# the planner's obstacle too. Empty: none seen.
ObjectPart[] object_parts
