<?xml version="1.0"?>
<package format="3">
  <name>mavros_msgs</name>
  <version>1.16.0</version>
  <description>
    Stand-in for mavros 1.x mavros_msgs where mavros is not packaged (Debian 12): only State,
    ExtendedState, PositionTarget (msg) and CommandBool, SetMode (srv), with definitions
    identical to mavros 1.x (same md5sums). Ignored by the build (CATKIN_IGNORE, written by
    scripts/bootstrap.sh) wherever the real ros-noetic-mavros-msgs is installed.
  </description>
  <maintainer email="gate-team@users.noreply.github.com">gate team</maintainer>
  <license>GPLv3</license>
  <license>LGPLv3</license>
  <license>BSD</license>
  <!-- the same licenses as mavros, whose definitions these are -->
  <url type="website">https://github.com/mavlink/mavros</url>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <exec_depend>message_runtime</exec_depend>
</package>
