<?xml version="1.0"?>
<package format="3">
  <name>gate_bringup</name>
  <version>0.1.0</version>
  <description>Launch files that bring up the gate simulator, trainer and policy.</description>
  <maintainer email="gate-team@users.noreply.github.com">gate team</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <exec_depend>gate_sim</exec_depend>
  <exec_depend>gate_td3</exec_depend>
  <exec_depend>gate_policy</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <test_depend>rostest</test_depend>
</package>
