# One cylindrical shell fitted to a patch of the point cloud (ten Pas and Platt, 2014).
# Frame: the header of the message that carries it (HandleArray/Handle).

# Centre of the shell, midway along its extent [m].
geometry_msgs/Point center
# Axis direction, unit length [-].
geometry_msgs/Vector3 axis
# Radius [m].
float64 radius
# Length along the axis [m].
float64 extent
