# A box around a part of an object beside its handle (the ladle's bowl), for the planner's
# obstacle. Frame: the header of the message that carries it (Handle).

# Centre and orientation of the box; its x axis runs along the handle's axis.
geometry_msgs/Pose pose
# Full sides along the box's own x, y, z [m], each > 0.
geometry_msgs/Vector3 size
