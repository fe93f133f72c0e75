<?xml version="1.0"?>
<package format="3">
  <name>gate_sim</name>
  <version>0.1.0</version>
  <description>
    Gate flight task: point-mass quadcopter with a Tustin velocity response and the
    Algorithm 1 reward, as a numpy core, a gymnasium environment and a ROS node;
    defines the Reset service and the EpisodeOutcome message.
  </description>
  <maintainer email="gate-team@users.noreply.github.com">gate team</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <exec_depend>message_runtime</exec_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>mavros_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
</package>
