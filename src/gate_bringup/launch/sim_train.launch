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
  drones:=N (1-64) flies N drones in the one lockstep gate_sim node, drone i's topics below
  /drone_i (/drone_3/mavros/setpoint_velocity/cmd_vel ...), and trains on all of them (the
  bridge is a vectorised env as the local backend's: drone i seeded seed + i); empty (the
  default): as many as the trainer's num_envs (the preset's, 32 for default / robust / course;
  a config file or a set num_envs=N in extra_args count), which the trainer's print-config flag
  gives the node's ~drones while the launch is read, before any node starts. One drone (drones:=1, or preset:=paper) flies the
  un-namespaced topics, as the flight.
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
  <arg name="backend" default="ros" doc="ros: through the gate_sim node (lockstep, sim time); local: in-process vectorised env; --backend (the trainer's ~backend: gate_td3/cli_args.py launch_train_argv)"/>
  <arg name="preset" default="default" doc="trainer preset (gate_td3/presets/*.yaml): default | robust | paper | course; --preset (the trainer's ~preset: gate_td3/cli_args.py launch_train_argv)"/>
  <arg name="course" default="" doc="race course for the trainer and the node: a shipped name, a course YAML file or random:N (empty: the preset's; the single gate for all but preset course); the node's ~course and the trainer's --set course=... (the trainer's ~course: gate_td3/cli_args.py launch_train_argv)"/>
  <arg name="steps" default="" doc="total simulator steps, 50 Hz periods over all drones (empty: the preset's); --steps (the trainer's ~steps: gate_td3/cli_args.py launch_train_argv)"/>
  <arg name="seed" default="" doc="master seed (empty: the preset's, 0); --seed (the trainer's ~seed: gate_td3/cli_args.py launch_train_argv)"/>
  <arg name="stochastic" default="true" doc="train (and evaluate) on the paper's stochastic model; --stochastic / --deterministic (the trainer's ~stochastic: gate_td3/cli_args.py launch_train_argv), and the node's ~stochastic"/>
  <arg name="run_dir" default="" doc="output folder (empty: ~/.ros/gate_td3/TIMESTAMP, with a 'latest' link); --run-dir (the trainer's ~run_dir: gate_td3/cli_args.py launch_train_argv)"/>
  <arg name="extra_args" default="" doc="more trainer flags, e.g. --set key=value, --config FILE, --minutes M, split as a shell would (the trainer's ~extra_args: gate_td3/cli_args.py launch_train_argv)"/>
  <arg name="sim_config" default="" doc="gate_sim YAML of SimConfig keys for the node (ros) and the trainer's evaluation (empty: defaults); the node's ~sim_config and --sim-config (the trainer's ~sim_config: gate_td3/cli_args.py launch_train_argv)"/>
  <arg name="drones" default="" doc="ros: drones the gate_sim node flies in lockstep, 1-64, each below /drone_&lt;i&gt; (N &gt; 1; one: on the un-namespaced topics), the node's ~drones; both backends: the trainer's --set num_envs=N (the trainer's ~drones: gate_td3/cli_args.py launch_train_argv); empty: the trainer's num_envs (the preset's) for both"/>
  <arg name="bridge_batch" default="false" doc="ros, drones &gt; 1: the bridge's batched option, all drones' commands in one /gate_sim/commands and their states in one /gate_sim/states message per period (the per-drone topics keep publishing; the trainer's ~bridge_batch: gate_td3/backends.py)"/>
  <arg name="bridge_timeout" default="" doc="ros backend: seconds to wait for the gate_sim node before failing (empty: 5 s, gate_td3/bridge_env.py DEFAULT_TIMEOUT_S; the trainer's ~bridge_timeout: gate_td3/backends.py)"/>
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
      <arg name="drones" value="$(arg drones)"/>
      <arg name="required" value="true"/>
    </include>
    <!-- drones empty: the node flies the trainer's num_envs, which the trainer's own config code
         resolves (preset, then extra_args' config flags) while the launch is read -->
    <param if="$(eval drones == '')" name="gate_sim/drones" type="int"
           command="$(find gate_td3)/nodes/train --print-config num_envs --preset $(arg preset) $(arg extra_args)"/>
  </group>

  <include if="$(arg rviz)" file="$(find gate_bringup)/launch/rviz.launch">
    <arg name="body" value="$(arg body)"/>
  </include>

  <!-- the trainer's from-params flag: it reads these private params and builds its command line
       from them (gate_td3/cli_args.py launch_train_argv: an empty steps keeps the preset's ...) -->
  <node pkg="gate_td3" type="train" name="trainer" required="$(arg required)" output="screen"
        args="--from-params">
    <param name="preset" value="$(arg preset)"/>
    <param name="backend" value="$(arg backend)"/>
    <param name="steps" value="$(arg steps)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="stochastic" value="$(arg stochastic)"/>
    <param name="course" value="$(arg course)"/>
    <param name="run_dir" value="$(arg run_dir)"/>
    <param name="sim_config" value="$(arg sim_config)"/>
    <param name="extra_args" value="$(arg extra_args)"/>
    <param name="drones" value="$(arg drones)"/>
    <param name="bridge_timeout" value="$(arg bridge_timeout)"/>
    <param name="bridge_batch" value="$(arg bridge_batch)"/>
  </node>
</launch>
