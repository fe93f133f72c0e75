# The gate_policy node's private parameters, GENERATED from gate_policy/node_params.py PARAMS and
# gate_policy/flight.py FlightParams by scripts/gen_params.py: edit those, not this file.
# Loaded by gate_bringup/launch/flight.launch with <rosparam>, whose args override some of them.
# Every value here is the node's own built-in default too, so the node is safe to start without
# this file. Units: SI (m, s, rad, m/s, rad/s). World frame: ENU.

# --- controller -----------------------------------------------------------------------------------
controller: tflite        # tflite (the trained actor) | pd (gate_policy.pd.PDController baseline) |
                          # racer (gate_policy.racer.Racer, the course preset's demonstrator;
                          # courses only)
policy: ""                # actor.tflite path (its actor.json beside it); "" =
                          # ~/.ros/gate_td3/latest/actor.tflite; missing / corrupt / sha256
                          # mismatch: the node exits (status 3) before it advertises anything, so
                          # nothing is ever armed or switched
action_repeat: 0          # setpoint periods each actor decision is held; 0 = actor.json
                          # training_config.action_repeat (missing: 1, with a warning; malformed:
                          # the node exits, status 3); the PD decides every period
pd_gains: {}              # PD gain overrides (gate_policy.pd.PDGains: kp_x, kp_y, kd_y, kp_z, kd_z,
                          # kp_yaw, kd_yaw, v_forward_max, v_forward_min, align_m;
                          # config/pd_gains.yaml)

# --- race course (issue 11; docs/flight.md "Flying a course") -------------------------------------
course: ""                # "": the single gate below; else a shipped course name (single, slalom,
                          # hairpin) or a course file (docs/course.md): the gates in order
                          # (~gate_index), the course's flight volume as the geofence, the course
                          # generator's start rules before FLY, max_fly_s per gate; the gate_*
                          # params are then ignored (logged). A bad course: exit status 2, naming
                          # the key or gates[i], before anything is advertised

# --- gate (world ENU): the observation is the drone's state in this gate's frame ------------------
# Not set here on purpose: in the simulation (sim: true) they default to 0 (the gate at the origin);
# on the vehicle (sim: false) each must be given (the node exits with status 2 naming the missing
# ones; flight.launch sim:=false stops before anything starts).
# gate_x (not set here): m: gate position, world ENU
# gate_y (not set here): m: gate position, world ENU
# gate_z (not set here): m: gate position, world ENU
# gate_yaw (not set here): rad: gate normal (direction of passage), counter-clockwise from east, in
# [-pi, pi] (a value outside is an error: degrees are a common slip)

# --- topics and timing ----------------------------------------------------------------------------
body: drone               # mocap body: pose topic /vrpn_client_node/<body>/pose
pose_topic: ""            # "" = /vrpn_client_node/<body>/pose
velocity_topic: ""        # "" = /mavros/local_position/velocity_local
rate: 50.0                # Hz: setpoint rate on /mavros/setpoint_velocity/cmd_vel (the policy's
                          # 1/Ts), 1 to 500
trigger: pose             # pose: compute each setpoint in the pose callback (lowest latency; a
                          # fallback timer keeps zero / hold setpoints flowing without poses);
                          # timer: compute on a fixed-rate timer from the latest pose
frame_id: map             # header.frame_id of the setpoints (mavros's local frame)
velocity_source: mavros   # mavros: /mavros/local_position/velocity_local; pose_diff: low-pass
                          # filtered finite difference of the mocap pose
pose_diff_tau_s: 0.05     # s: pose_diff low-pass time constant (0 = unfiltered)

# --- simulator or vehicle -------------------------------------------------------------------------
sim: ""                   # required: true: the realtime gate_sim (a missing battery / local pose is
                          # a warning, auto_offboard needs no IN_AIR, no world floor / ceiling);
                          # false: the vehicle, strict (each of those refuses FLY; the gate pose
                          # must be given). "" (unset): the node exits with status 2 naming ~sim, no
                          # guess; flight.launch sets it from its sim arg

# --- sequence -------------------------------------------------------------------------------------
stream_zero_s: 1.5        # s: zero setpoints streamed (with valid poses) before any OFFBOARD or
                          # arming request (PX4 accepts OFFBOARD only after > 1 s of > 2 Hz
                          # setpoints); >= 1
auto_offboard: false      # request OFFBOARD after the zero stream (false: the pilot switches), only
                          # when armed and (vehicle) landed_state IN_AIR, every pre-flight check
                          # passes, and never again once the pilot left OFFBOARD
auto_arm: false           # request arming after the zero stream (simulation; on the vehicle the
                          # pilot arms)
request_interval_s: 1.0   # s: minimum time between two identical FCU requests
passed_hover_s: 2.0       # s: after the gate (gate-frame x > spec.GATE_PASSED_X_M): hover (zero
                          # setpoints) this long, then STOP: request stop_mode
stop_mode: AUTO.LOITER    # PX4 mode requested at STOP, by the hold_mode rule (a repeat is logged)
max_fly_s: 40.0           # s: FLY longer than this without passing the (target) gate: HOLD (the
                          # training horizon; per gate on a course)
hold_mode: AUTO.LOITER    # PX4 mode requested on a safety HOLD: once when it starts if the last
                          # /mavros/state showed OFFBOARD; again (every request_interval_s) only
                          # while a /mavros/state received after the request still shows OFFBOARD;
                          # never after one that shows another mode (the pilot's)

# --- safety: any of these while in control -> HOLD (zero velocity + hold_mode), final -------------
stale_pose_s: 0.2         # s: no pose for longer than this: HOLD (ages from header stamps where set
                          # and not in the future, else arrival times; the node logs which)
max_pose_jump_m: 0.5      # m: consecutive poses further apart than max(this, 1.5 * 3 m/s * dt):
                          # HOLD (a NaN pose or an all-zero quaternion always holds)
max_yaw_jump_rad: 0.3     # rad: consecutive yaws further apart than max(this, 1.5 * pi/2 rad/s *
                          # dt): HOLD
frozen_pose_frames: 25    # more identical poses in a row than this while commanded to move: stale
                          # (HOLD)
stale_velocity_s: 0.5     # s: no mavros velocity for longer than this: HOLD (velocity_source
                          # mavros)
stale_fcu_state_s: 3.0    # s: no /mavros/state (PX4's ~1 Hz heartbeat through mavros) for longer
                          # than this: mavros or the link is dead: no FLY, HOLD if flying (any
                          # velocity_source)
stale_battery_s: 5.0      # s: no /mavros/battery for longer than this, after one came: the same
# m: geofence box in the gate frame, rows x, y, z: [min, max]: HOLD outside; default the simulation
# bounds (gate_sim.core.spec.BOUNDS_M), mapped into the world through the gate frame (not on a
# course)
geofence_gate: [[-10.0, 2.0], [-3.0, 3.0], [-1.5, 2.5]]
geofence_world: []        # m: optional extra box in the world ENU frame, same layout ([] = none),
                          # e.g. the lab's walls: [[-4, 4], [-3, 3], [0.2, 2.8]]; on a course:
                          # intersected with its flight volume
world_floor_z_m: 0.3      # m: vehicle (sim false): world floor of the fence; HOLD when z - |vz| *
                          # (fence_brake_tau_s + fence_latency_s) crosses it
world_ceiling_z_m: 2.5    # m: the same for the ceiling (z + the margin)
fence_brake_tau_s: 0.4    # s: a zero command stops within about v * tau (first-order response)
fence_latency_s: 0.1      # s: plus v * the pose-to-setpoint latency
min_battery_fraction: 0.25  # /mavros/battery percentage (0-1) below this: no FLY, HOLD if flying
min_battery_voltage_v: 0.0  # V: battery voltage below this (0 = off): no FLY, HOLD if flying
# rad: before FLY: mocap yaw vs /mavros/local_position/pose yaw (5 deg)
frame_yaw_tol_rad: 0.08726646259971647
frame_velocity_tol_mps: 0.3  # m/s: before FLY: mavros velocity vs pose-difference velocity
start_max_speed_mps: 0.3  # m/s: before FLY: the drone's speed (velocity_source) must be at most
                          # this: every training episode starts at rest
start_max_yaw_rate_rad_s: 0.3  # rad/s: before FLY: the same for the yaw rate

# --- gate poses in flight (~gate_poses, geometry_msgs/PoseArray, world ENU) -----------------------
gate_max_jump_m: 0.5      # m: ~gate_poses: a gate further than this from its last pose is rejected
                          # (nothing changes): HOLD in flight, FLY refused before, until a set
                          # within it arrives
# rad: ~gate_poses: a gate tilted further than this out of the horizontal (roll / pitch) is rejected
# (5 deg)
gate_max_tilt_rad: 0.08726646259971647

# Before FLY the node also refuses: the drone outside the trained start region (actor.json
# training_config start_region, else gate_sim.core.spec.START_REGION), another publisher of
# /mavros/setpoint_velocity/cmd_vel, mavros setpoint_velocity/mav_frame other than LOCAL_NED
# (absent: mavros's default LOCAL_NED; read at start-up and every second).
# E-stop: publish std_msgs/Empty on ~estop (rostopic pub -1 /gate_policy/estop std_msgs/Empty)
# or on the global /estop.
# The FCU leaving OFFBOARD or disarming (pilot override) also holds, without a mode request.
