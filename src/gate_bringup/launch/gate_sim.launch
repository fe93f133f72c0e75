<!--
  The gate_sim node alone (a mavros-style node.launch: include it, set the args you need).

    <include file="$(find gate_bringup)/launch/gate_sim.launch">
      <arg name="stochastic" value="true"/>
    </include>

  Parameter defaults come from gate_sim/config/gate_sim.yaml; the args below override them.
  Lockstep mode publishes /clock: set /use_sim_time true in the including launch file
  (sim_train.launch does). Topics: /mavros/setpoint_velocity/cmd_vel in,
  /vrpn_client_node/<body>/pose and /mavros/local_position/velocity_local out; service
  /<node_name>/reset; /<node_name>/outcome at each episode end (see gate_sim/lockstep_node.py).

  course:=NAME|FILE|random:N flies a race course instead of the single gate (gate_x.. are then
  unused; docs/course.md "ROS"): the realtime mode starts at the course's start (start:=
  overrides), detects passes and crashes on all gates, says `finished` after the last one and
  draws every gate in ~markers; the lockstep mode gives course episodes (a reset's course field
  picks another course per episode). A bad course: the node exits 2 with the message.
-->
<launch>
  <arg name="node_name" default="gate_sim" doc="node name; the bridge expects /gate_sim"/>
  <arg name="mode" default="lockstep" doc="lockstep (one Ts per command, publishes /clock) | realtime"/>
  <arg name="body" default="drone" doc="VRPN body name: pose on /vrpn_client_node/BODY/pose"/>
  <arg name="gate_x" default="0.0" doc="gate position in the world ENU frame, m"/>
  <arg name="gate_y" default="0.0" doc="gate position in the world ENU frame, m"/>
  <arg name="gate_z" default="0.0" doc="gate position in the world ENU frame, m"/>
  <arg name="gate_yaw" default="0.0" doc="gate normal, rad counter-clockwise from east (0: facing +x)"/>
  <arg name="course" default="" doc="race course: a shipped name (single, slalom, hairpin), a course YAML file or random:N (drawn from seed); empty: the single gate gate_x.."/>
  <arg name="stochastic" default="false" doc="the paper's stochastic model (tau per episode, noise)"/>
  <arg name="seed" default="0" doc="seed of the node's generator (&lt; 0: random)"/>
  <arg name="sim_config" default="" doc="optional gate_sim YAML of SimConfig keys (empty: defaults)"/>
  <arg name="start" default="" doc="realtime mode: start [x, y, z, yaw] in the world, m and rad (empty: the course's start, else a seeded draw in front of the gate); the node's ~start, its text read as YAML (gate_sim/sim_params.py read_realtime_params, config/gate_sim.yaml)"/>
  <arg name="gate_offsets" default="" doc="realtime mode, a course: move the real gates off the course file (empty: the yaml's, false); the node's ~gate_offsets (gate_sim/ros/sim_params.py)"/>
  <arg name="gate_offset_m" default="" doc="their bounds [x, y, z] m (empty: the yaml's, 0.15 m); the node's ~gate_offset_m"/>
  <arg name="gate_offset_yaw_rad" default="" doc="the bound of the yaw error, rad (empty: the yaml's, 0.2); the node's ~gate_offset_yaw_rad"/>
  <arg name="drones" default="" doc="lockstep: drones flown in lockstep, 1-64 (N &gt; 1: drone i's topics below /drone_i, its reset and outcome below /NODE/drone_i; empty: one drone on the topics above; gate_sim/sim_params.py)"/>
  <arg name="required" default="false" doc="end the whole launch if the node exits"/>
  <arg name="output" default="screen" doc="screen | log"/>

  <node pkg="gate_sim" type="gate_sim_node" name="$(arg node_name)" output="$(arg output)"
        required="$(arg required)">
    <rosparam command="load" file="$(find gate_sim)/config/gate_sim.yaml"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="body" value="$(arg body)"/>
    <param name="gate_x" value="$(arg gate_x)"/>
    <param name="gate_y" value="$(arg gate_y)"/>
    <param name="gate_z" value="$(arg gate_z)"/>
    <param name="gate_yaw" value="$(arg gate_yaw)"/>
    <param name="course" type="str" value="$(arg course)"/>
    <param name="stochastic" value="$(arg stochastic)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="sim_config" value="$(arg sim_config)"/>
    <param name="start" type="str" value="$(arg start)"/>
    <param name="gate_offsets" type="str" value="$(arg gate_offsets)"/>
    <param name="gate_offset_m" type="str" value="$(arg gate_offset_m)"/>
    <param name="gate_offset_yaw_rad" type="str" value="$(arg gate_offset_yaw_rad)"/>
    <param name="drones" value="$(arg drones)"/>
  </node>
</launch>
