# tf2_msgs, only its TFMessage, for machines whose ROS 2 comes from the PyPI wheels (which
# have no tf2_msgs). msg/TFMessage.msg is a verbatim copy of ros2/geometry2's
# tf2_msgs/msg/TFMessage.msg (commit 1b005c65, tag 0.39.1; the file is the same on jazzy):
# Kilted matches publishers and subscriptions by type hash, and the hash is computed from
# the definition, so ours talks to real tf2 nodes only if the file is unchanged
# (test/test_tf2_msgs.py checks the hash). TF2Error, FrameGraph and LookupTransform are left
# out: nothing here needs them, and each type's hash depends on its own definition only.
# A ROS 2 install has tf2_msgs already: build this only where it is missing (build.sh).
cmake_minimum_required(VERSION 3.21)
project(tf2_msgs)

if(NOT CMAKE_C_STANDARD)
  set(CMAKE_C_STANDARD 99)
endif()
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

set(Python3_FIND_UNVERSIONED_NAMES FIRST)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)

set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS msg/TFMessage.msg)
rosidl_generate_interfaces(${PROJECT_NAME}
  msg/TFMessage.msg
  DEPENDENCIES builtin_interfaces geometry_msgs
)

include(${CMAKE_CURRENT_SOURCE_DIR}/../../cmake/repair_imported_include_dirs.cmake)
ar601m_repair_imported_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
