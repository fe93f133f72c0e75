<?xml version="1.0"?>
<package format="3">
  <name>gate_policy</name>
  <version>0.1.0</version>
  <description>Runs a trained gate policy as a ROS node.</description>
  <maintainer email="gate-team@users.noreply.github.com">gate team</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <depend>gate_sim</depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>mavros_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
</package>
