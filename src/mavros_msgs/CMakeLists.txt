cmake_minimum_required(VERSION 3.0.2)
project(mavros_msgs)

# Wire-compatible subset of mavros 1.x mavros_msgs (ROS 1 Noetic): the message and service
# definitions below are byte-identical copies of mavros's, so the md5sums match and nodes built
# against the real package talk to ours. Only built where no real mavros_msgs is installed:
# scripts/bootstrap.sh writes src/mavros_msgs/CATKIN_IGNORE when one is found (see README.md).

find_package(catkin REQUIRED COMPONENTS
  message_generation
  std_msgs
  geometry_msgs
)

add_message_files(FILES
  ExtendedState.msg
  PositionTarget.msg
  State.msg
)
add_service_files(FILES
  CommandBool.srv
  SetMode.srv
)
generate_messages(DEPENDENCIES
  std_msgs
  geometry_msgs
)

catkin_package(
  CATKIN_DEPENDS message_runtime std_msgs geometry_msgs
)
