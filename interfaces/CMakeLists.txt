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
  action/ExecuteTrajectory.action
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

# Imported targets exported by a binary build done on another machine (the PyPI ROS wheels
# are built in /opt/python/cp311-cp311/...) may name include folders that do not exist here;
# CMake refuses to link against such a target. Where an imported target carries an include
# folder that does not exist, replace a Python or NumPy include folder by this machine's and
# drop any other missing one (with a warning). A regular ROS 2 install has no missing
# folders, so there this loop changes nothing.
function(ar601m_repair_imported_include_dirs)
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    # Generator expressions cannot be checked at configure time: leave such targets alone.
    if(NOT _dirs OR _dirs MATCHES [[\$<]])
      continue()
    endif()
    set(_repaired "")
    set(_changed FALSE)
    foreach(_dir IN LISTS _dirs)
      if(EXISTS "${_dir}")
        list(APPEND _repaired "${_dir}")
        continue()
      endif()
      set(_changed TRUE)
      if(_dir MATCHES "numpy")
        list(APPEND _repaired ${Python3_NumPy_INCLUDE_DIRS})
      elseif(_dir MATCHES "/include/python[0-9]")
        list(APPEND _repaired ${Python3_INCLUDE_DIRS})
      else()
        message(WARNING "${_target}: dropping the missing include folder '${_dir}'")
      endif()
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _repaired)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_repaired}")
      message(STATUS "${_target}: include folders set to '${_repaired}'")
    endif()
  endforeach()
endfunction()
ar601m_repair_imported_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
