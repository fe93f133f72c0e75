<!--
  Fly the gate policy: gate_policy_node + (sim:=true) the realtime gate_sim as OptiTrack + PX4
  stand-in, or (sim:=false) mavros (px4.launch) and the VRPN client on the vehicle.

    roslaunch gate_bringup flight.launch                                  # sim, trained actor
    roslaunch gate_bringup flight.launch controller:=pd auto_offboard:=true rviz:=true
    roslaunch gate_bringup flight.launch sim:=false fcu_url:=/dev/ttyACM0:921600 \
        gate_x:=1.0 gate_z:=1.5 record:=$HOME/flights/run1.bag              # vehicle

  Sequence (gate_policy/flight.py): zero setpoints for stream_zero_s, then OFFBOARD (pilot, or
  auto_offboard), then the controller flies until the gate is passed, hovers, and asks for
  AUTO.LOITER. E-stop: rostopic pub -1 /gate_policy/estop std_msgs/Empty.
  Plots of a recording: rosrun gate_policy plot_flight BAG.
-->
<launch>
  <arg name="sim" default="true"
       doc="true: realtime gate_sim (mocap + PX4/mavros stand-in); false: mavros px4.launch + mocap"/>
  <arg name="policy" default="$(env HOME)/.ros/gate_td3/latest/actor.tflite"
       doc="actor.tflite (its actor.json beside it); default the latest training run's"/>
  <arg name="controller" default="tflite" doc="tflite (the trained actor) | pd (PD baseline)"/>
  <arg name="gate_x" default="0.0" doc="gate centre in the world ENU frame, m"/>
  <arg name="gate_y" default="0.0" doc="gate centre in the world ENU frame, m"/>
  <arg name="gate_z" default="0.0" doc="gate centre in the world ENU frame, m"/>
  <arg name="gate_yaw" default="0.0" doc="gate normal (direction of passage), rad from east"/>
  <arg name="body" default="drone" doc="mocap rigid body: pose on /vrpn_client_node/BODY/pose"/>
  <arg name="pose_topic" default="" doc="pose topic of the policy node (empty: /vrpn_client_node/BODY/pose)"/>
  <arg name="velocity_source" default="mavros" doc="mavros (velocity_local) | pose_diff (filtered pose difference)"/>
  <arg name="fcu_url" default="/dev/ttyACM0:57600" doc="sim:=false: mavros FCU connection"/>
  <arg name="gcs_url" default="" doc="sim:=false: mavros GCS bridge (e.g. udp://@192.168.1.10)"/>
  <arg name="mocap" default="vrpn" doc="sim:=false: vrpn (vrpn_client_ros sample.launch) | none (pose from elsewhere)"/>
  <arg name="vrpn_server" default="localhost" doc="sim:=false, mocap:=vrpn: the OptiTrack (Motive) VRPN server"/>
  <arg name="vision_pose" default="false" doc="sim:=false: relay the mocap pose to /mavros/vision_pose/pose (topic_tools)"/>
  <arg name="auto_offboard" default="false" doc="request OFFBOARD after the zero-setpoint stream (else the pilot switches)"/>
  <arg name="auto_arm" default="$(eval arg('sim') and arg('auto_offboard'))"
       doc="request arming too (default: only in the simulation with auto_offboard)"/>
  <arg name="record" default="" doc="empty: off; a path: rosbag record of the flight topics to it"/>
  <arg name="rviz" default="false" doc="start RViz with the gate, bounds and drone markers"/>
  <arg name="start" default="" doc="sim: start [x, y, z, yaw] in the world (empty: seeded draw in front of the gate)"/>
  <arg name="stochastic" default="false" doc="sim: the paper's stochastic model"/>
  <arg name="seed" default="0" doc="sim: seed of the start draw and noise"/>
  <arg name="output" default="screen" doc="screen | log"/>

  <!-- ================= simulation: gate_sim realtime (VRPN pose + PX4/mavros) ================== -->
  <group if="$(arg sim)">
    <include file="$(find gate_bringup)/launch/gate_sim.launch">
      <arg name="node_name" value="gate_sim"/>
      <arg name="mode" value="realtime"/>
      <arg name="body" value="$(arg body)"/>
      <arg name="gate_x" value="$(arg gate_x)"/>
      <arg name="gate_y" value="$(arg gate_y)"/>
      <arg name="gate_z" value="$(arg gate_z)"/>
      <arg name="gate_yaw" value="$(arg gate_yaw)"/>
      <arg name="stochastic" value="$(arg stochastic)"/>
      <arg name="seed" value="$(arg seed)"/>
      <arg name="start" value="$(arg start)"/>
      <arg name="required" value="true"/>
      <arg name="output" value="$(arg output)"/>
    </include>
  </group>

  <!-- ================= vehicle: mavros + mocap ================================================= -->
  <group unless="$(arg sim)">
    <!-- evaluated while this file is read: a clear error instead of "Resource not found" -->
    <param name="gate_flight/mavros_path"
           command="$(find gate_bringup)/scripts/require_package mavros sim:=false starts mavros (px4.launch) to talk to the flight controller"/>
    <include file="$(find mavros)/launch/px4.launch">
      <arg name="fcu_url" value="$(arg fcu_url)"/>
      <arg name="gcs_url" value="$(arg gcs_url)"/>
    </include>
    <group if="$(eval mocap == 'vrpn')">
      <param name="gate_flight/vrpn_client_ros_path"
             command="$(find gate_bringup)/scripts/require_package vrpn_client_ros mocap:=vrpn starts the VRPN client for the OptiTrack pose (or use mocap:=none)"/>
      <include file="$(find vrpn_client_ros)/launch/sample.launch">
        <arg name="server" value="$(arg vrpn_server)"/>
      </include>
    </group>
    <node if="$(arg vision_pose)" pkg="topic_tools" type="relay" name="vision_pose_relay"
          args="/vrpn_client_node/$(arg body)/pose /mavros/vision_pose/pose"/>
  </group>

  <!-- ================= the policy node ========================================================== -->
  <node pkg="gate_policy" type="gate_policy_node" name="gate_policy" output="$(arg output)"
        required="true">
    <rosparam command="load" file="$(find gate_policy)/config/gate_policy.yaml"/>
    <param name="sim" value="$(arg sim)"/>
    <param name="controller" value="$(arg controller)"/>
    <param name="policy" value="$(arg policy)"/>
    <param name="body" value="$(arg body)"/>
    <param name="pose_topic" value="$(arg pose_topic)"/>
    <param name="velocity_source" value="$(arg velocity_source)"/>
    <param name="gate_x" value="$(arg gate_x)"/>
    <param name="gate_y" value="$(arg gate_y)"/>
    <param name="gate_z" value="$(arg gate_z)"/>
    <param name="gate_yaw" value="$(arg gate_yaw)"/>
    <param name="auto_offboard" value="$(arg auto_offboard)"/>
    <param name="auto_arm" value="$(arg auto_arm)"/>
  </node>

  <!-- ================= recording and visualisation ============================================= -->
  <node if="$(eval record != '')" pkg="rosbag" type="record" name="flight_record"
        args="-O $(arg record) /vrpn_client_node/$(arg body)/pose /mavros/local_position/pose
              /mavros/local_position/velocity_local /mavros/setpoint_velocity/cmd_vel
              /mavros/state /gate_policy/state /gate_policy/observation /gate_policy/command
              /gate_policy/latency /gate_sim/outcome /gate_sim/markers /rosout"/>
  <include if="$(arg rviz)" file="$(find gate_bringup)/launch/rviz.launch">
    <arg name="body" value="$(arg body)"/>
  </include>
</launch>
