# The gate_sim node's private parameters, GENERATED from gate_sim/sim_params.py PARAMS by
# scripts/gen_params.py: edit that, not this file. Loaded by gate_bringup/launch/gate_sim.launch
# with <rosparam>; the launch file's args override the ones it sets. Units: SI; world frame ENU.
mode: lockstep            # lockstep (one Ts per command, publishes /clock) | realtime (the
                          # OptiTrack + PX4 stand-in, gate_sim/realtime_node.py)
body: drone               # pose topic /vrpn_client_node/<body>/pose
gate_x: 0.0               # m: gate position, world ENU
gate_y: 0.0               # m: gate position, world ENU
gate_z: 0.0               # m: gate position, world ENU
gate_yaw: 0.0             # rad: gate normal (direction of passage), counter-clockwise from east, in
                          # [-pi, pi] (a value outside is an error: degrees are a common slip)
stochastic: false         # the paper's stochastic model (tau per episode, velocity/position noise)
seed: 0                   # the node's generator (start-up episode, resets with seed < 0); < 0:
                          # random
sim_config: ""            # optional gate_sim YAML (SimConfig keys); ~stochastic overrides its key
publish_clock: true       # lockstep: publish /clock (sim time) for /use_sim_time
frame_id: world           # header.frame_id of pose and velocity
course: ""                # race course (docs/course.md "ROS"): a shipped name, a course YAML file
                          # or random:N (drawn from seed); empty: the single gate (gate_x/y/z/yaw)
drones: 1                 # lockstep: drones flown in lockstep, 1-64; 1: one drone on the topics
                          # above; N > 1: drone i's topics below /drone_<i> (e.g.
                          # /drone_3/mavros/setpoint_velocity/cmd_vel), its ~drone_<i>/reset and
                          # ~drone_<i>/outcome, ~reset resets all; the clock advances once all N
                          # commands of a period arrived
drone_timeout: 1.0        # s: lockstep, drones > 1: wall time after a period's first command before
                          # the node reports the drones whose command is missing (rosout error and
                          # ~fault)

# --- realtime mode only (the OptiTrack + PX4 stand-in, gate_sim/realtime_node.py) -----------------
# start: [-5.0, 0.0, 0.5, 0.0]  # m, rad: world [x, y, z, yaw] (also a string "x, y, z, yaw");
                                # unset: a seeded draw from the start region in front of the gate
                                # (gate_sim.launch start:=...)
pose_rate: 100.0          # Hz: /vrpn_client_node/<body>/pose (the VRPN client's default)
state_rate: 2.0           # Hz: /mavros/state (also at once on every arming / mode change)
marker_rate: 10.0         # Hz: ~markers (RViz)
# floor_z: 0.0            # m: world floor height; unset: the gate frame's ground (z = -1.5)
offboard_loss_timeout: 1.0  # s: without setpoints before the OFFBOARD failsafe (PX4 COM_OF_LOSS_T)

# --- realtime fault injection (defaults: none; docs/flight.md "Fault injection") ------------------
battery_start: 1.0        # /mavros/battery: remaining fraction at start-up (0-1)
battery_drain_per_s: 0.0  # 1/s: fraction lost per second while armed (0: never drains)
px4_frame_yaw: 0.0        # rad: in [-pi, pi]: PX4's local frame (/mavros/local_position/*) rotated
                          # against the mocap frame; the velocity setpoints are flown in that frame,
                          # as PX4 would
px4_frame_offset: [0.0, 0.0, 0.0]  # m: [x, y, z]: PX4's local frame shifted against the mocap frame

# --- gates off their survey (a course; defaults: off; docs/course.md) -----------------------------
gate_offsets: false       # course only: move each real gate off the course file, drawn from ~seed
                          # (gate_sim.core.survey.GateOffsets); false: the ~sim_config's
                          # gate_offsets
gate_offset_m: [0.15, 0.15, 0.15]  # m: [x, y, z] bounds of each real gate's offset, U(-b, b)
gate_offset_yaw_rad: 0.2  # rad: the same for the yaw error, in [0, pi]
gate_reveal_m: 1.5        # m: ~gate_poses carries a gate's real pose once the drone is within this
                          # of it (a camera's), else its last seen (at first its surveyed) pose
gate_poses_rate_hz: 10.0  # Hz: ~gate_poses (geometry_msgs/PoseArray, world; only with the gates off
                          # their survey, and only while a gate is revealed)
gate_poses_noise_m: 0.02  # m: Gaussian noise (sigma) on each revealed position
gate_poses_delay_s: 0.1   # s: a ~gate_poses message carries the poses seen this long before
