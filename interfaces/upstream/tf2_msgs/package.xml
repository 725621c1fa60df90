<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!-- ros2/geometry2's tf2_msgs (0.39.1), reduced to TFMessage; see CMakeLists.txt. -->
<package format="3">
  <name>tf2_msgs</name>
  <version>0.39.1</version>
  <description>tf2_msgs (TFMessage only), built from its upstream definition</description>
  <maintainer email="dev@ar601m-grasp.invalid">ar601m_grasp developers</maintainer>
  <license>BSD</license>
  <url type="website">https://github.com/ros2/geometry2</url>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
