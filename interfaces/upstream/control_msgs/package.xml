<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!-- ros-controls/control_msgs (6.8.0), reduced to FollowJointTrajectory; see CMakeLists.txt. -->
<package format="3">
  <name>control_msgs</name>
  <version>6.8.0</version>
  <description>control_msgs (FollowJointTrajectory and its tolerances only), built from its
    upstream definitions</description>
  <maintainer email="dev@ar601m-grasp.invalid">ar601m_grasp developers</maintainer>
  <license>BSD-3-Clause</license>
  <url type="website">https://github.com/ros-controls/control_msgs</url>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>
  <depend>trajectory_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
