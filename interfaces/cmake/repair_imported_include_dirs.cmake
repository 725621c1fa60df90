# Shared by the interface packages built here (ar601m_grasp_interfaces and the upstream
# tf2_msgs): include() it after find_package(Python3 ... Development.Module NumPy) and
# rosidl_generate_interfaces, then call ar601m_repair_imported_include_dirs().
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
