<!--
  TD3 training on the simulator: `roslaunch gate_bringup sim_train.launch [arg:=value ...]`.

  backend:=ros (default) trains through ROS exactly like the flight interface: /use_sim_time is
  set, the gate_sim node runs in lockstep mode (gate_sim.launch) and the trainer's bridge
  (gate_td3/bridge_env.py) sends one /mavros/setpoint_velocity/cmd_vel per 20 ms period and reads
  the pose and velocity back. backend:=local runs only the trainer, on the vectorised core env in
  its own process (much faster; the same task and reward).

  The trainer node is required: the launch ends when training ends. The run folder (printed as
  "artifacts: DIR" at the end) holds config.yaml, progress.csv, checkpoint.pt, actor.pt,
  actor.tflite + actor.json, learning_curve.png and summary.json (see docs/training.md).
  course:=NAME|FILE|random:N trains on a race course (docs/course.md): the trainer's config
  key course is set to it (its set flag), and the gate_sim node the same ~course; preset:=course trains on random 5-gate
  courses (its own course, random:5: the bridge asks the node for a new course per reset, drawn
  from a seed of the trainer's generator, so runs are reproducible).
  rviz:=true adds the RViz view (rviz.launch: mocap pose and commanded velocity; the lockstep
  node publishes no markers), at the speed of training.

  Examples:
    roslaunch gate_bringup sim_train.launch steps:=200000 seed:=1
    roslaunch gate_bringup sim_train.launch backend:=local run_dir:=/tmp/run1 preset:=robust
    roslaunch gate_bringup sim_train.launch preset:=course          (make train ARGS="preset:=course")
    roslaunch gate_bringup sim_train.launch preset:=course course:=slalom
  extra_args is passed to the trainer verbatim: its flags set KEY=VALUE, config FILE, minutes M
  (each written with its two leading hyphens, which an XML comment cannot show).
-->
<launch>
  <arg name="backend" default="ros" doc="ros: through the gate_sim node (lockstep, sim time); local: in-process vectorised env"/>
  <arg name="preset" default="default" doc="trainer preset (gate_td3/config.py): default | robust | paper | course"/>
  <arg name="course" default="" doc="race course for the trainer and the node: a shipped name, a course YAML file or random:N (empty: the preset's; the single gate for all but preset course)"/>
  <arg name="steps" default="" doc="total simulator steps, 50 Hz periods over all drones (empty: the preset's)"/>
  <arg name="seed" default="" doc="master seed (empty: the preset's, 0)"/>
  <arg name="stochastic" default="true" doc="train (and evaluate) on the paper's stochastic model"/>
  <arg name="run_dir" default="" doc="output folder (empty: ~/.ros/gate_td3/TIMESTAMP, with a 'latest' link)"/>
  <arg name="extra_args" default="" doc="more trainer flags, e.g. --set key=value, --config FILE, --minutes M"/>
  <arg name="sim_config" default="" doc="gate_sim YAML of SimConfig keys for the node (ros) and the trainer's evaluation (empty: defaults)"/>
  <arg name="bridge_timeout" default="5.0" doc="ros backend: seconds to wait for the gate_sim node before failing"/>
  <arg name="required" default="true" doc="end the launch when training ends (rostests set false to inspect the run folder)"/>
  <arg name="rviz" default="false" doc="also start RViz (rviz.launch; needs rviz installed)"/>
  <!-- gate_sim node (backend ros) -->
  <arg name="body" default="drone" doc="VRPN body name of the simulated drone"/>
  <arg name="gate_x" default="0.0" doc="gate pose in the world ENU frame (m, rad)"/>
  <arg name="gate_y" default="0.0"/>
  <arg name="gate_z" default="0.0"/>
  <arg name="gate_yaw" default="0.0"/>
  <arg name="sim_seed" default="0" doc="seed of the gate_sim node's own generator"/>

  <group if="$(eval backend == 'ros')">
    <param name="/use_sim_time" value="true"/>
    <include file="$(find gate_bringup)/launch/gate_sim.launch">
      <arg name="mode" value="lockstep"/>
      <arg name="body" value="$(arg body)"/>
      <arg name="gate_x" value="$(arg gate_x)"/>
      <arg name="gate_y" value="$(arg gate_y)"/>
      <arg name="gate_z" value="$(arg gate_z)"/>
      <arg name="gate_yaw" value="$(arg gate_yaw)"/>
      <arg name="course" value="$(arg course)"/>
      <arg name="stochastic" value="$(arg stochastic)"/>
      <arg name="seed" value="$(arg sim_seed)"/>
      <arg name="sim_config" value="$(arg sim_config)"/>
      <arg name="required" value="true"/>
    </include>
  </group>

  <include if="$(arg rviz)" file="$(find gate_bringup)/launch/rviz.launch">
    <arg name="body" value="$(arg body)"/>
  </include>

  <node pkg="gate_td3" type="train" name="trainer" required="$(arg required)" output="screen"
        args="$(eval ' '.join(['--preset', str(preset), '--backend', str(backend)]
                              + (['--steps', str(steps)] if str(steps) != '' else [])
                              + (['--seed', str(seed)] if str(seed) != '' else [])
                              + (['--stochastic'] if stochastic else ['--deterministic'])
                              + (['--set', 'course=&quot;' + str(course) + '&quot;'] if str(course) != '' else [])
                              + (['--run-dir', '&quot;' + str(run_dir) + '&quot;'] if str(run_dir) != '' else [])
                              + (['--sim-config', '&quot;' + str(sim_config) + '&quot;'] if str(sim_config) != '' else [])
                              + ([str(extra_args)] if str(extra_args) != '' else [])))">
    <param name="bridge_timeout" value="$(arg bridge_timeout)"/>
  </node>
</launch>
