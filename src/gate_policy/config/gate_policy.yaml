# Defaults of the gate_policy node's private parameters (gate_policy/policy_node.py); loaded by
# gate_bringup/launch/flight.launch with <rosparam>, whose args override some of them. Every value
# here is the node's own built-in default too, so the node is safe to start without this file.
# Units: SI (m, s, rad, m/s, rad/s). World frame: ENU.

# --- controller ---------------------------------------------------------------------------------
controller: tflite        # tflite (the trained actor) | pd (gate_policy.pd.PDController baseline)
policy: ""                # actor.tflite path (its actor.json beside it); "" = ~/.ros/gate_td3/latest/actor.tflite
                          # missing / corrupt / sha256 mismatch: the node exits (status 3) before
                          # it advertises anything, so nothing is ever armed or switched
action_repeat: 0          # setpoint periods each actor decision is held; 0 = actor.json
                          # training_config.action_repeat (default 1); the PD decides every period
pd_gains: {}              # PD gain overrides (gate_policy.pd.PDGains: kp_x, kp_y, kd_y, kp_z, kd_z,
                          # kp_yaw, kd_yaw, v_forward_max, v_forward_min, align_m)

# --- gate (world ENU, m and rad): the observation is the drone's state in this gate's frame -----
gate_x: 0.0
gate_y: 0.0
gate_z: 0.0
gate_yaw: 0.0             # gate normal (direction of passage), counter-clockwise from east

# --- topics and timing ---------------------------------------------------------------------------
body: drone               # mocap body: pose topic /vrpn_client_node/<body>/pose
pose_topic: ""            # "" = /vrpn_client_node/<body>/pose
velocity_topic: ""        # "" = /mavros/local_position/velocity_local
rate: 50.0                # setpoint rate on /mavros/setpoint_velocity/cmd_vel, Hz (the policy's 1/Ts)
trigger: pose             # pose: compute each setpoint in the pose callback (lowest latency; a
                          # fallback timer keeps zero / hold setpoints flowing without poses)
                          # timer: compute on a fixed-rate timer from the latest pose
frame_id: map             # header.frame_id of the setpoints (mavros's local frame)
velocity_source: mavros   # mavros: /mavros/local_position/velocity_local
                          # pose_diff: low-pass filtered finite difference of the mocap pose
pose_diff_tau_s: 0.05     # pose_diff low-pass time constant, s (0 = unfiltered)

# --- sequence ------------------------------------------------------------------------------------
stream_zero_s: 1.5        # zero setpoints streamed (with valid poses) before any OFFBOARD request
                          # (PX4 accepts OFFBOARD only after > 1 s of > 2 Hz setpoints); >= 1
auto_offboard: false      # request OFFBOARD after the zero stream (false: the pilot switches)
auto_arm: false           # request arming after the zero stream (simulation; never on the vehicle)
request_interval_s: 1.0   # minimum time between two identical FCU requests, s
passed_hover_s: 2.0       # after the gate (gate-frame x > spec.GATE_PASSED_X_M): hover (zero
                          # setpoints) this long, then STOP: request stop_mode
stop_mode: AUTO.LOITER    # PX4 mode requested at STOP
hold_mode: AUTO.LOITER    # PX4 mode requested on a safety HOLD (while the FCU is in OFFBOARD)

# --- safety: any of these while in control -> HOLD (zero velocity + hold_mode), final ----------
stale_pose_s: 0.2         # no pose for longer than this
max_pose_jump_m: 0.5      # consecutive poses further apart than this (a NaN pose always holds)
stale_velocity_s: 0.5     # no mavros velocity for longer than this (velocity_source: mavros)
geofence_gate:            # box in the gate frame, rows x, y, z: [min, max] (m); default the
  - [-10.0, 2.0]          # simulation bounds (gate_sim.spec.BOUNDS_M), i.e. the bounds mapped into
  - [-3.0, 3.0]           # the world through the gate frame
  - [-1.5, 2.5]
geofence_world: []        # optional extra box in the world frame, same layout ([] = none),
                          # e.g. the lab's walls: [[-4, 4], [-3, 3], [0.2, 2.8]]
# E-stop: publish std_msgs/Empty on ~estop (rostopic pub -1 /gate_policy/estop std_msgs/Empty).
# The FCU leaving OFFBOARD or disarming (pilot override) also holds, without a mode request.
