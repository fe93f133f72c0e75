cmake_minimum_required(VERSION 3.0.2)
project(gate_sim)

find_package(catkin REQUIRED COMPONENTS
  message_generation
  std_msgs
  geometry_msgs
)

# Python package src/gate_sim (REP-8 layout), see setup.py.
catkin_python_setup()

add_message_files(FILES
  EpisodeOutcome.msg
)
add_service_files(FILES
  Reset.srv
)
generate_messages(DEPENDENCIES
  std_msgs
  geometry_msgs
)

catkin_package(
  CATKIN_DEPENDS message_runtime std_msgs geometry_msgs
)

# Executables are listed one by one (no globs) as they land in nodes/ or scripts/:
catkin_install_python(PROGRAMS
  nodes/gate_sim_node
  nodes/identify
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
)

# courses/: the shipped race courses (gate_sim.core.course_file.courses_dir() finds them next to the
# source, or in share/gate_sim/courses of an install).
foreach(dir config launch courses)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir})
    install(DIRECTORY ${dir} DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
  endif()
endforeach()
