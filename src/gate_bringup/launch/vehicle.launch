<!--
  The vehicle's infrastructure, started once per session and left running: mavros (px4.launch) to
  the flight controller, the VRPN client (OptiTrack pose) and the vision-pose relay into PX4's
  EKF2. The policy side (flight.launch sim:=false) comes and goes on top of it: a crash, a Ctrl-C
  or a restart of the policy node never takes PX4's mocap feed or the ground station link down.

    roslaunch gate_bringup vehicle.launch fcu_url:=/dev/serial0:921600 vrpn_server:=192.168.1.5 \
        vision_pose:=true gcs_url:=udp://@192.168.1.10                     # terminal 1, once
    roslaunch gate_bringup flight.launch sim:=false gate_x:=0 gate_y:=0 gate_z:=1.5 gate_yaw:=0
                                                                           # terminal 2, per flight
  Exits: docs/real_vehicle.md "What happens on each kind of exit".
-->
<launch>
  <arg name="fcu_url" default="/dev/ttyACM0:57600" doc="mavros FCU connection (e.g. /dev/serial0:921600 for TELEM2)"/>
  <arg name="gcs_url" default="" doc="mavros GCS bridge (e.g. udp://@192.168.1.10)"/>
  <arg name="mocap" default="vrpn" doc="vrpn (vrpn_client_ros sample.launch) | none (pose from elsewhere)"/>
  <arg name="vrpn_server" default="localhost" doc="mocap:=vrpn: the OptiTrack (Motive) VRPN server"/>
  <arg name="body" default="drone" doc="mocap rigid body: pose on /vrpn_client_node/BODY/pose"/>
  <arg name="vision_pose" default="false" doc="relay the mocap pose to /mavros/vision_pose/pose (topic_tools) for EKF2"/>

  <!-- evaluated while this file is read: a clear error instead of "Resource not found" -->
  <param name="gate_vehicle/mavros_path"
         command="$(find gate_bringup)/scripts/require_package mavros vehicle.launch starts mavros (px4.launch) to talk to the flight controller"/>
  <include file="$(find mavros)/launch/px4.launch">
    <arg name="fcu_url" value="$(arg fcu_url)"/>
    <arg name="gcs_url" value="$(arg gcs_url)"/>
  </include>
  <group if="$(eval mocap == 'vrpn')">
    <param name="gate_vehicle/vrpn_client_ros_path"
           command="$(find gate_bringup)/scripts/require_package vrpn_client_ros mocap:=vrpn starts the VRPN client for the OptiTrack pose (or use mocap:=none)"/>
    <include file="$(find vrpn_client_ros)/launch/sample.launch">
      <arg name="server" value="$(arg vrpn_server)"/>
    </include>
  </group>
  <node if="$(arg vision_pose)" pkg="topic_tools" type="relay" name="vision_pose_relay"
        args="/vrpn_client_node/$(arg body)/pose /mavros/vision_pose/pose"/>
</launch>
