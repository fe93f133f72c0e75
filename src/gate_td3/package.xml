<?xml version="1.0"?>
<package format="3">
  <name>gate_td3</name>
  <version>0.1.0</version>
  <description>TD3 agent for the gate task: actor and critic networks, replay buffer and trainer.</description>
  <maintainer email="gate-team@users.noreply.github.com">gate team</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <depend>gate_sim</depend>
  <depend>gate_policy</depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
</package>
