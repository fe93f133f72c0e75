cmake_minimum_required(VERSION 3.0.2)
project(gate_td3)

find_package(catkin REQUIRED COMPONENTS gate_sim gate_policy)

# Python package src/gate_td3 (REP-8 layout), see setup.py.
catkin_python_setup()

catkin_package(
  CATKIN_DEPENDS gate_sim gate_policy
)

catkin_install_python(PROGRAMS
  nodes/train
  nodes/evaluate
  nodes/sweep
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
)

# presets/: the trainer's presets (gate_td3.config.presets_dir() finds them next to the source,
# or in share/gate_td3/presets of an install).
foreach(dir config launch presets)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir})
    install(DIRECTORY ${dir} DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
  endif()
endforeach()
