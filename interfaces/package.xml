<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ar601m_grasp_interfaces</name>
  <version>0.1.0</version>
  <description>
    Messages, services and actions of the ar601m_grasp pipeline: handles (sets of aligned
    cylinders) found in a point cloud, hand targets, finger mimic-joint solutions, arm plans,
    the simulated scene's reset and ground truth, and the grasp action.
  </description>
  <maintainer email="dev@ar601m-grasp.invalid">ar601m_grasp developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>trajectory_msgs</depend>
  <!-- The actions' generated code needs action_msgs (GoalInfo, GoalStatus). -->
  <depend>action_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
