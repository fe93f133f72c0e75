<!--
  Fly the gate policy: gate_policy_node + (sim:=true) the realtime gate_sim as OptiTrack + PX4
  stand-in, or (sim:=false) the policy side only, on top of vehicle.launch (mavros, VRPN client,
  vision-pose relay), which runs in its own terminal and survives policy-node restarts.

    roslaunch gate_bringup flight.launch                                  # sim, trained actor
    roslaunch gate_bringup flight.launch controller:=pd auto_offboard:=true rviz:=true
    roslaunch gate_bringup vehicle.launch fcu_url:=/dev/ttyACM0:921600 vision_pose:=true  # once
    roslaunch gate_bringup flight.launch sim:=false gate_x:=1.0 gate_y:=0.0 gate_z:=1.5 \
        gate_yaw:=0.0 geofence_world:="[[-4, 4], [-3, 3], [0.2, 2.8]]" \
        record:=$HOME/flights/run1.bag                                     # vehicle, per flight
    roslaunch gate_bringup flight.launch course:=hairpin controller:=pd auto_offboard:=true
    roslaunch gate_bringup flight.launch sim:=false course:=$HOME/lab_course.yaml   # vehicle

  course:=NAME|FILE (a shipped course: single, slalom, hairpin, or a course file; docs/course.md):
  the policy node flies the gates in order (~gate_index), the geofence is the course's flight
  volume; in the simulator the realtime gate_sim flies the same course from its start pose (start:=
  overrides it); on the vehicle the course replaces the gate args (docs/real_vehicle.md, surveying
  a course). The single-gate args keep working when course is empty (the default).

  sim:=false: the gate pose (gate_x, gate_y, gate_z, gate_yaw) has no default (unless course:= is
  given); the launch stops
  before anything starts when one is missing (the node, started without them or without ~sim,
  exits with status 2). vehicle:=true includes vehicle.launch here (one
  terminal): less safe, since a Ctrl-C of this launch then also stops mavros and the mocap feed.
  No node is required: a policy node that exits leaves the simulator / vehicle stack running
  (the PX4 stand-in holds after COM_OF_LOSS_T); docs/real_vehicle.md, exits.

  Sequence (gate_policy/flight.py): zero setpoints for stream_zero_s, then OFFBOARD (pilot, or
  auto_offboard), then the controller flies until the gate is passed, hovers, and asks for
  AUTO.LOITER. E-stop: rostopic pub -1 /gate_policy/estop std_msgs/Empty.
  Plots of a recording: rosrun gate_policy plot_flight BAG.
-->
<launch>
  <arg name="sim" default="true"
       doc="true: realtime gate_sim (mocap + PX4/mavros stand-in); false: the policy side on the vehicle (vehicle.launch runs separately)"/>
  <arg name="vehicle" default="false"
       doc="sim:=false: also include vehicle.launch (mavros, VRPN, relay) here; one terminal, less safe: stopping this launch stops mavros too"/>
  <arg name="policy" default="$(env HOME)/.ros/gate_td3/latest/actor.tflite"
       doc="actor.tflite (its actor.json beside it); default the latest training run's"/>
  <arg name="controller" default="tflite" doc="tflite (the trained actor) | pd (PD baseline) | racer (the course racer, courses only)"/>
  <arg name="course" default=""
       doc="empty: the single gate (gate_x..gate_yaw); else a race course: a shipped name (single, slalom, hairpin) or a course file (YAML, docs/course.md); it replaces the gate args, in the simulator and on the vehicle"/>
  <!-- the gate pose: empty is unset (the nodes then take 0.0 in the simulator; on the vehicle
       require_args stops the launch) -->
  <arg name="gate_x" default="" doc="gate centre in the world ENU frame, m (empty: 0.0 in the simulator; sim:=false: required; ignored with course:=); the policy node's ~gate_x and gate_sim's (declared once: gate_sim/ros/interface.py gate_pose_params)"/>
  <arg name="gate_y" default="" doc="gate centre in the world ENU frame, m (empty: 0.0 in the simulator; sim:=false: required; ignored with course:=); the policy node's ~gate_y and gate_sim's (declared once: gate_sim/ros/interface.py gate_pose_params)"/>
  <arg name="gate_z" default="" doc="gate centre in the world ENU frame, m (empty: 0.0 in the simulator; sim:=false: required; ignored with course:=); the policy node's ~gate_z and gate_sim's (declared once: gate_sim/ros/interface.py gate_pose_params)"/>
  <arg name="gate_yaw" default="" doc="gate normal (direction of passage), rad from east, in [-pi, pi] (empty: 0.0 in the simulator; sim:=false: required; ignored with course:=); the policy node's ~gate_yaw and gate_sim's (declared once: gate_sim/ros/interface.py gate_pose_params)"/>
  <arg name="body" default="drone" doc="mocap rigid body: pose on /vrpn_client_node/BODY/pose"/>
  <arg name="pose_topic" default="" doc="pose topic of the policy node (empty: /vrpn_client_node/BODY/pose)"/>
  <arg name="velocity_source" default="mavros" doc="mavros (velocity_local) | pose_diff (filtered pose difference)"/>
  <arg name="fcu_url" default="/dev/ttyACM0:57600" doc="sim:=false vehicle:=true: mavros FCU connection (vehicle.launch)"/>
  <arg name="gcs_url" default="" doc="sim:=false vehicle:=true: mavros GCS bridge (e.g. udp://@192.168.1.10)"/>
  <arg name="mocap" default="vrpn" doc="sim:=false vehicle:=true: vrpn (vrpn_client_ros sample.launch) | none (pose from elsewhere)"/>
  <arg name="vrpn_server" default="localhost" doc="sim:=false vehicle:=true, mocap:=vrpn: the OptiTrack (Motive) VRPN server"/>
  <arg name="vision_pose" default="false" doc="sim:=false vehicle:=true: relay the mocap pose to /mavros/vision_pose/pose (topic_tools)"/>
  <arg name="geofence_world" default="" doc="the room's box in the world ENU frame, [[xmin, xmax], [ymin, ymax], [zmin, zmax]] m (empty: the yaml's ~geofence_world); sim:=false without a course: required (the node exits with status 2)"/>
  <arg name="auto_offboard" default="false" doc="request OFFBOARD after the zero-setpoint stream (else the pilot switches)"/>
  <arg if="$(arg sim)" name="auto_arm" default="$(arg auto_offboard)"
       doc="request arming too (default: only in the simulation with auto_offboard); the policy node's ~auto_arm (gate_policy/config/gate_policy.yaml)"/>
  <arg unless="$(arg sim)" name="auto_arm" default="false"
       doc="request arming too (default: only in the simulation with auto_offboard); the policy node's ~auto_arm (gate_policy/config/gate_policy.yaml)"/>
  <arg name="record" default="" doc="empty: off; a path: rosbag record of the flight topics to it"/>
  <arg name="rviz" default="false" doc="start RViz with the gate, bounds and drone markers"/>
  <arg name="start" default="" doc="sim: start [x, y, z, yaw] in the world (empty: seeded draw in front of the gate; on a course: the course file's start)"/>
  <arg name="gate_offsets" default="" doc="sim, a course: the real gates stand off the course file (drawn from seed; empty: off); the realtime gate_sim then reports them on ~gate_poses within gate_reveal_m, which the policy node takes (gate_sim/ros/sim_params.py)"/>
  <arg name="gate_offset_m" default="" doc="sim: the bounds [x, y, z] m of those offsets (empty: 0.15 m)"/>
  <arg name="gate_offset_yaw_rad" default="" doc="sim: the bound of the yaw error, rad (empty: 0.2)"/>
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
      <arg name="course" value="$(arg course)"/>
      <arg name="stochastic" value="$(arg stochastic)"/>
      <arg name="seed" value="$(arg seed)"/>
      <arg name="start" value="$(arg start)"/>
      <arg name="gate_offsets" value="$(arg gate_offsets)"/>
      <arg name="gate_offset_m" value="$(arg gate_offset_m)"/>
      <arg name="gate_offset_yaw_rad" value="$(arg gate_offset_yaw_rad)"/>
      <!-- not required: a policy node that exits leaves the PX4 stand-in holding -->
      <arg name="required" value="false"/>
      <arg name="output" value="$(arg output)"/>
    </include>
  </group>

  <!-- ================= vehicle: the policy side; vehicle.launch runs on its own ============= -->
  <group unless="$(arg sim)">
    <!-- evaluated while this file is read: nothing starts without the gate pose (or a course) -->
    <param name="gate_flight/gate_pose"
           command="$(find gate_bringup)/scripts/require_args 'sim:=false has no default gate pose' 'unless:course=$(arg course)' gate_x=$(arg gate_x) gate_y=$(arg gate_y) gate_z=$(arg gate_z) gate_yaw=$(arg gate_yaw)"/>
    <include if="$(arg vehicle)" file="$(find gate_bringup)/launch/vehicle.launch">
      <arg name="fcu_url" value="$(arg fcu_url)"/>
      <arg name="gcs_url" value="$(arg gcs_url)"/>
      <arg name="mocap" value="$(arg mocap)"/>
      <arg name="vrpn_server" value="$(arg vrpn_server)"/>
      <arg name="body" value="$(arg body)"/>
      <arg name="vision_pose" value="$(arg vision_pose)"/>
    </include>
  </group>

  <!-- ================= the policy node ========================================================== -->
  <!-- not required: its exit (crash, Ctrl-C, bad policy: status 3) takes nothing else down -->
  <node pkg="gate_policy" type="gate_policy_node" name="gate_policy" output="$(arg output)"
        required="false">
    <rosparam command="load" file="$(find gate_policy)/config/gate_policy.yaml"/>
    <param name="sim" value="$(arg sim)"/>
    <param name="controller" value="$(arg controller)"/>
    <param name="policy" value="$(arg policy)"/>
    <param name="body" value="$(arg body)"/>
    <param name="pose_topic" value="$(arg pose_topic)"/>
    <param name="velocity_source" value="$(arg velocity_source)"/>
    <param name="course" value="$(arg course)"/>
    <param name="gate_x" value="$(arg gate_x)"/>
    <param name="gate_y" value="$(arg gate_y)"/>
    <param name="gate_z" value="$(arg gate_z)"/>
    <param name="gate_yaw" value="$(arg gate_yaw)"/>
    <param name="auto_offboard" value="$(arg auto_offboard)"/>
    <param name="auto_arm" value="$(arg auto_arm)"/>
    <param if="$(eval geofence_world != '')" name="geofence_world" type="yaml"
           value="$(arg geofence_world)"/>
    <!-- sim: the realtime gate_sim's camera stand-in reports the real gates (gate_offset_m) -->
    <remap if="$(arg sim)" from="~gate_poses" to="/gate_sim/gate_poses"/>
  </node>

  <!-- ================= recording and visualisation ============================================= -->
  <node if="$(eval record != '')" pkg="rosbag" type="record" name="flight_record"
        args="-O $(arg record) /vrpn_client_node/$(arg body)/pose /mavros/local_position/pose
              /mavros/local_position/velocity_local /mavros/setpoint_velocity/cmd_vel
              /mavros/state /gate_policy/state /gate_policy/observation /gate_policy/command
              /gate_policy/latency /gate_policy/gate_index /gate_policy/course
              /gate_policy/status /gate_sim/outcome /gate_sim/markers /rosout"/>
  <include if="$(arg rviz)" file="$(find gate_bringup)/launch/rviz.launch">
    <arg name="body" value="$(arg body)"/>
  </include>
</launch>
