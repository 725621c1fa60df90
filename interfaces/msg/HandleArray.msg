# The handles found in one point cloud, best first.

# Frame and stamp of the cloud.
std_msgs/Header header
# The handles, ordered by score (best first).
Handle[] handles
