<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ar601m_grasp</name>
  <version>0.1.0</version>
  <description>
    Point cloud to lifted object for the AR-601M humanoid's right arm and five-fingered
    mimic-joint hand: handle detection, hand target pose, finger mimic-joint solver with force
    closure, RRTConnect arm planning, and a PyBullet stand-in for Gazebo and the Kinect.
  </description>
  <maintainer email="dev@ar601m-grasp.invalid">ar601m_grasp developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>ar601m_grasp_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>shape_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>ompl</exec_depend>
  <!-- No rosdep keys exist for these; install them with pip (see requirements.txt). -->
  <!-- open3d, pybullet, yourdfpy, toppra, python-lzf (PCD binary_compressed), mcap and
       mcap-ros2-support (--record) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
