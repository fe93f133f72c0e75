<!--
  RViz view of the gate task: `roslaunch gate_bringup rviz.launch [config:=FILE] [body:=NAME]`.

  Shows (fixed frame world) the gate_sim markers (/gate_sim/markers: gate, bounds, simulated
  drone), the mocap pose (/vrpn_client_node/BODY/pose) and the commanded velocity
  (/mavros/setpoint_velocity/cmd_vel) as an arrow at the drone. RViz has no TwistStamped display,
  so the small relay gate_bringup/cmd_vel_marker turns the setpoints into a Marker
  (/cmd_vel_marker/marker); set cmd_vel_marker:=false to leave it out.

  Included by flight.launch / sim_train.launch with rviz:=true:
    <include if="$(arg rviz)" file="$(find gate_bringup)/launch/rviz.launch"/>

  RViz runs where there is a screen (the ground station), never on the Pi; it is not a
  package.xml dependency of gate_bringup so that the vehicle image stays without it.
-->
<launch>
  <arg name="config" default="$(find gate_bringup)/rviz/gate.rviz" doc="RViz config file (.rviz)"/>
  <arg name="body" default="drone" doc="mocap body of the velocity arrow: /vrpn_client_node/BODY/pose (the .rviz pose display uses drone: edit it for another body)"/>
  <arg name="cmd_vel_marker" default="true" doc="start the TwistStamped -> Marker relay for the commanded velocity"/>

  <node if="$(arg cmd_vel_marker)" pkg="gate_bringup" type="cmd_vel_marker" name="cmd_vel_marker">
    <param name="body" value="$(arg body)"/>
  </node>
  <!-- not required: closing the RViz window leaves the rest of the launch running -->
  <node pkg="rviz" type="rviz" name="rviz" args="-d $(arg config)" required="false"/>
</launch>
