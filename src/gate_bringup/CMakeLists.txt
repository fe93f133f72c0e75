cmake_minimum_required(VERSION 3.0.2)
project(gate_bringup)

find_package(catkin REQUIRED)

# Pure launch package: no Python module, no executables.
catkin_package()

foreach(dir launch config)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir})
    install(DIRECTORY ${dir} DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
  endif()
endforeach()
