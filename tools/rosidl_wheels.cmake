# Included after project() when tools/build_interfaces.py builds an interface package against
# the ROS 2 wheels of a venv (CMAKE_PROJECT_INCLUDE). The wheels' exported rosidl_generator_py
# targets name the include paths of the machine that built them
# (/opt/python/cp311-cp311/include/python3.11 and that prefix's numpy include), and CMake
# refuses an imported target whose include path does not exist. At the end of the top
# directory, once every find_package has run, each such path is mapped to this machine's
# Python and numpy include folders; installed files are never edited.

if(NOT DEFINED CSOM_PYTHON_INCLUDE OR NOT DEFINED CSOM_NUMPY_INCLUDE)
  message(FATAL_ERROR "rosidl_wheels.cmake needs CSOM_PYTHON_INCLUDE and CSOM_NUMPY_INCLUDE")
endif()

function(csom_map_wheel_include_paths)
  get_property(targets DIRECTORY "${CMAKE_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  set(mapped 0)
  foreach(target IN LISTS targets)
    get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT dirs)
      continue()
    endif()
    set(fixed "")
    set(changed FALSE)
    foreach(dir IN LISTS dirs)
      if(NOT EXISTS "${dir}" AND dir MATCHES "/include/python3\\.[0-9]+$")
        list(APPEND fixed "${CSOM_PYTHON_INCLUDE}")
        set(changed TRUE)
      elseif(NOT EXISTS "${dir}" AND dir MATCHES "/numpy/(_core|core)/include$")
        list(APPEND fixed "${CSOM_NUMPY_INCLUDE}")
        set(changed TRUE)
      else()
        list(APPEND fixed "${dir}")
      endif()
    endforeach()
    if(changed)
      set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${fixed}")
      math(EXPR mapped "${mapped} + 1")
    endif()
  endforeach()
  message(STATUS "rosidl_wheels: mapped the build machine's include paths of ${mapped} "
                 "imported target(s) to ${CSOM_PYTHON_INCLUDE} and ${CSOM_NUMPY_INCLUDE}")
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL csom_map_wheel_include_paths)
