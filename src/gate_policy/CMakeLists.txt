cmake_minimum_required(VERSION 3.0.2)
project(gate_policy)

find_package(catkin REQUIRED COMPONENTS gate_sim)

# Python package src/gate_policy (REP-8 layout), see setup.py.
catkin_python_setup()

catkin_package(
  CATKIN_DEPENDS gate_sim
)

# Executables are listed one by one (no globs) as they land in nodes/ or scripts/:
catkin_install_python(PROGRAMS
  nodes/gate_policy_node
  nodes/latency_probe
  nodes/plot_flight
  nodes/replay
  nodes/step_test
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
)

# The flight rostest nodes in tests/ros (outside every package) get relays in
# devel/lib/gate_policy, so that <test pkg="gate_policy" type="NAME.py"/> finds them.
if(CATKIN_ENABLE_TESTING)
  catkin_install_python(PROGRAMS
    ../../tests/ros/course_flight_check.py
    ../../tests/ros/course_survey_check.py
    ../../tests/ros/flight_check.py
    ../../tests/ros/flight_faults_check.py
    ../../tests/ros/flight_safety_check.py
    ../../tests/ros/flight_stall_check.py
    ../../tests/ros/flight_takeover_check.py
    ../../tests/ros/step_test_check.py
    DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
  )
endif()

foreach(dir config launch actors)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir})
    install(DIRECTORY ${dir} DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
  endif()
endforeach()
