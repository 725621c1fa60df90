# ar601m_grasp_interfaces: the .msg/.srv/.action files of the ar601m_grasp pipeline.
# Builds the same way in a ROS 2 workspace (colcon, Jazzy/Kilted) and against the ROS 2
# wheels from PyPI installed in a Python venv (interfaces/build.sh).
# 3.21: the IMPORTED_TARGETS directory property, used by the include-path repair below.
cmake_minimum_required(VERSION 3.21)
project(ar601m_grasp_interfaces)

if(NOT CMAKE_C_STANDARD)
  set(CMAKE_C_STANDARD 99)
endif()
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)

# The interpreter rosidl_generator_py will pick: it, too, prefers the unversioned python3
# (CMP0094 is NEW with 3.15+); Python3_EXECUTABLE, when given, decides.
set(Python3_FIND_UNVERSIONED_NAMES FIRST)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)

set(msg_files
  msg/Cylinder.msg
  msg/ObjectPart.msg
  msg/Handle.msg
  msg/HandleArray.msg
  msg/HandTarget.msg
  msg/FingerSolution.msg
  msg/StageTiming.msg
)
set(srv_files
  srv/DetectHandles.srv
  srv/ComputeHandTarget.srv
  srv/SolveFingers.srv
  srv/PlanArm.srv
  srv/ResetScene.srv
  srv/GetGroundTruth.srv
)
set(action_files
  action/Grasp.action
)

# The .msg/.srv/.action files are turned into .idl files at configure time: make an edit of
# one re-run the configure step, so that a plain rebuild never uses stale definitions.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
  ${msg_files} ${srv_files} ${action_files})

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  ${srv_files}
  ${action_files}
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs trajectory_msgs action_msgs
)

# The wheels' imported targets name include folders of the machine they were built on:
# see cmake/repair_imported_include_dirs.cmake.
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/repair_imported_include_dirs.cmake)
ar601m_repair_imported_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
