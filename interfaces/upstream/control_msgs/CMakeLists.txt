# control_msgs, only FollowJointTrajectory and the two tolerance messages it needs, for machines
# whose ROS 2 comes from the PyPI wheels (which have no control_msgs). The three files under
# action/ and msg/ are verbatim copies of ros-controls/control_msgs's
# control_msgs/action/FollowJointTrajectory.action, msg/JointTolerance.msg and
# msg/JointComponentTolerance.msg at commit 13dacdd8 (tag 6.8.0, branch master: the branch
# Kilted is released from, its CI builds Kilted and Rolling; jazzy's branch has 5.x, whose
# feedback lacks the 'index' fields added in 6.3.0). Kilted matches endpoints by type hash and
# the hash is computed from the definitions, so ours talks to real controllers only if the files
# are unchanged (test/test_control_msgs.py checks the hash). The other control_msgs types are
# left out: nothing here needs them (GripperCommand neither: the hand is a multi-joint
# trajectory controller), and each type's hash depends on its own definition only.
# A ROS 2 install has control_msgs already (ros-<distro>-control-msgs): build this only where it
# is missing (build.sh).
cmake_minimum_required(VERSION 3.21)
project(control_msgs)

if(NOT CMAKE_C_STANDARD)
  set(CMAKE_C_STANDARD 99)
endif()
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

set(Python3_FIND_UNVERSIONED_NAMES FIRST)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)

set(interface_files
  msg/JointComponentTolerance.msg
  msg/JointTolerance.msg
  action/FollowJointTrajectory.action
)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${interface_files})
rosidl_generate_interfaces(${PROJECT_NAME}
  ${interface_files}
  DEPENDENCIES action_msgs builtin_interfaces geometry_msgs std_msgs trajectory_msgs
)

include(${CMAKE_CURRENT_SOURCE_DIR}/../../cmake/repair_imported_include_dirs.cmake)
ar601m_repair_imported_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
