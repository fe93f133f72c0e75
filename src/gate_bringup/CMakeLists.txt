cmake_minimum_required(VERSION 3.0.2)
project(gate_bringup)

find_package(catkin REQUIRED)

# Pure launch package: no Python module, no executables of its own.
catkin_package()

# The rostest nodes in tests/ros (outside every package; `make test` runs tests/ros/*.test with
# --package=gate_bringup) get relays in devel/lib/gate_bringup, so that
# <test pkg="gate_bringup" type="NAME.py"/> finds them. Listed one by one.
if(CATKIN_ENABLE_TESTING)
  catkin_install_python(PROGRAMS
    ../../tests/ros/test_gate_sim_node.py
    ../../tests/ros/test_sim_train.py
    ../../tests/ros/test_gate_sim_course.py
    DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
  )
endif()

# The TwistStamped -> RViz arrow relay of rviz.launch.
catkin_install_python(PROGRAMS
  scripts/cmd_vel_marker
  scripts/sim_flights
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
)

foreach(dir launch config rviz)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir})
    install(DIRECTORY ${dir} DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
  endif()
endforeach()
