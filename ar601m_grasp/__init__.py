"""ar601m_grasp: point cloud -> handle -> reach -> force-closure grasp -> lift, for the AR-601M.

The core (robot, perception, grasp, planning, sim, pipeline) imports no rclpy; the ROS 2
nodes under ``ar601m_grasp.ros`` are thin adapters around it.
"""

__version__ = '0.1.0'
