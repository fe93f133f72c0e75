<!--
  Step-input test for system identification (the paper's step-response tests): the step_test node
  (gate_policy/step_test.py) flies, per axis, +step / 0 / -step / 0 with position hold between
  axes, inside a safety box around the point where the FCU first reports armed + OFFBOARD, and
  rosbag records setpoints, velocity, pose and state. Then fit tau and the delay:

    roslaunch gate_bringup step_test.launch                       # simulation (realtime gate_sim)
    rosrun gate_sim identify ~/.ros/step_test.bag   (flags: out tau.yaml, plot fit.png; see -h)

    roslaunch gate_bringup step_test.launch sim:=false bag:=$HOME/flights/step1.bag   # vehicle

  sim:=true (default): gate_sim in realtime mode (gate_sim.launch mode:=realtime) is the OptiTrack
  and PX4/mavros stand-in, and the node requests OFFBOARD and arming itself. sim_config:=FILE
  flies the simulator with other taus / latency (e.g. an earlier identify result, to check it).

  sim:=false: mavros must already be running and connected (`roslaunch gate_bringup
  vehicle.launch fcu_url:=... vision_pose:=true`) and the mocap pose must be on
  /vrpn_client_node/BODY/pose (vrpn_client_ros); PX4 should fuse it (vision pose) so that
  /mavros/local_position/velocity_local is the mocap-based velocity in the same ENU frame. The
  pilot takes off and hovers in POSCTL at a safe spot with room (box, default +-1.5 m) around it,
  then arms/switches to OFFBOARD on the RC: the test starts from there, streams zero setpoints
  until then, and ends (or aborts on leaving the box / a stale pose / a pilot override) with zero
  setpoints and an AUTO.LOITER request. Switching out of OFFBOARD on the RC takes over at any time.

  The step_test node exits when the test is over and the FCU has left OFFBOARD; it is required,
  so the launch ends and the bag is closed (the recorder gets SIGINT).
-->
<launch>
  <arg name="sim" default="true" doc="true: realtime gate_sim as mocap + PX4/mavros stand-in; false: mavros already running"/>
  <arg name="bag" default="$(env HOME)/.ros/step_test.bag" doc="rosbag output path (rosbag record -O)"/>
  <arg name="record" default="true" doc="record the bag"/>
  <arg name="axes" default="vx,vy,vz,yaw_rate" doc="axes to test, in order"/>
  <arg name="step" default="[0.5, 0.5, 0.3, 0.5]" doc="step height per axis (vx, vy, vz m/s, yaw_rate rad/s)"/>
  <arg name="step_s" default="[1.5, 1.5, 1.0, 1.0]" doc="length of each +step / -step per axis, s"/>
  <arg name="zero_s" default="1.0" doc="zero command after each step, s"/>
  <arg name="hold_s" default="2.0" doc="position hold back to the start between axes, s"/>
  <arg name="settle_s" default="1.0" doc="position hold at the start before the first step, s"/>
  <arg name="repeat" default="1" doc="times the axis sequence is flown"/>
  <arg name="box" default="1.5" doc="safety box half size around the start, m (1 or [x, y, z])"/>
  <arg name="body" default="drone" doc="mocap rigid body: pose on /vrpn_client_node/BODY/pose"/>
  <arg name="pose_topic" default="" doc="pose topic (empty: /vrpn_client_node/BODY/pose)"/>
  <arg name="auto_offboard" default="$(arg sim)" doc="request OFFBOARD after the zero stream (vehicle: the pilot switches)"/>
  <arg name="auto_arm" default="$(arg sim)" doc="request arming (vehicle: the pilot arms)"/>
  <arg name="required" default="true" doc="end the launch (and close the bag) when the step test node exits"/>
  <!-- simulation only -->
  <arg name="start" default="[-5.0, 0.0, 0.5, 0.0]" doc="sim: start [x, y, z, yaw] in the world (2 m above the sim floor)"/>
  <arg name="sim_config" default="" doc="sim: gate_sim YAML (SimConfig keys: tau, latency ...)"/>
  <arg name="stochastic" default="false" doc="sim: the paper's stochastic model (tau drawn, noise)"/>
  <arg name="seed" default="0" doc="sim: seed"/>
  <arg name="output" default="screen" doc="screen | log"/>

  <group if="$(arg sim)">
    <include file="$(find gate_bringup)/launch/gate_sim.launch">
      <arg name="node_name" value="gate_sim"/>
      <arg name="mode" value="realtime"/>
      <arg name="body" value="$(arg body)"/>
      <arg name="stochastic" value="$(arg stochastic)"/>
      <arg name="seed" value="$(arg seed)"/>
      <arg name="sim_config" value="$(arg sim_config)"/>
      <arg name="required" value="true"/>
      <arg name="output" value="$(arg output)"/>
    </include>
    <!-- realtime-only private parameter of /gate_sim (gate_sim.launch has no arg for it) -->
    <param name="gate_sim/start" type="yaml" value="$(arg start)"/>
  </group>

  <node pkg="gate_policy" type="step_test" name="step_test" output="$(arg output)"
        required="$(arg required)">
    <param name="axes" value="$(arg axes)"/>
    <param name="step" type="yaml" value="$(arg step)"/>
    <param name="step_s" type="yaml" value="$(arg step_s)"/>
    <param name="zero_s" value="$(arg zero_s)"/>
    <param name="hold_s" value="$(arg hold_s)"/>
    <param name="settle_s" value="$(arg settle_s)"/>
    <param name="repeat" value="$(arg repeat)"/>
    <param name="box_m" type="yaml" value="$(arg box)"/>
    <param name="body" value="$(arg body)"/>
    <param name="pose_topic" value="$(arg pose_topic)"/>
    <param name="auto_offboard" value="$(arg auto_offboard)"/>
    <param name="auto_arm" value="$(arg auto_arm)"/>
  </node>

  <node if="$(arg record)" pkg="rosbag" type="record" name="step_test_record"
        args="-O $(arg bag) /mavros/setpoint_velocity/cmd_vel /mavros/local_position/velocity_local
              /vrpn_client_node/$(arg body)/pose /mavros/local_position/pose /mavros/state
              /step_test/status"/>
</launch>
