# Flight on the vehicle, in two services of the Raspberry Pi image (docker/pi.Dockerfile):
#   vehicle: `roslaunch gate_bringup vehicle.launch`: mavros (Pixhawk over serial or UDP), the VRPN
#            client (OptiTrack) and the vision-pose relay, plus the ROS master; start it once and
#            leave it up: PX4 keeps its mocap feed and the ground station its link.
#   policy:  `roslaunch --wait gate_bringup flight.launch sim:=false`: the gate policy node only;
#            stop, restart or crash it freely (PX4 falls back after COM_OF_LOSS_T to COM_OBL_RC_ACT).
# Read docs/real_vehicle.md first (PX4 parameters, geofence, kill switch, launch order, exits).
#
#   export ROS_IP=192.168.1.21                      # this Pi's address on the lab network
#   export ROS_MASTER_URI=http://192.168.1.21:11311 # where roscore runs (the vehicle service)
#   export VRPN_SERVER=192.168.1.5                  # the Motive PC
#   export POLICY_DIR=$HOME/policy                  # actor.tflite + actor.json (default docker/policy)
#   export GATE_X=0.0 GATE_Y=0.0 GATE_Z=1.5 GATE_YAW=0.0   # the gate (world ENU, m, rad): required
#   docker compose -f docker/compose.flight.yaml up -d vehicle    # once per session
#   docker compose -f docker/compose.flight.yaml run --rm policy  # per flight; Ctrl-C stops it
#
# More flight.launch arguments: FLIGHT_ARGS="auto_offboard:=false record:=/flights/run1.bag".
# UDP to the FCU instead of serial: FCU_URL=udp://:14540@192.168.1.30:14557 FCU_DEVICE=/dev/null.
x-ros: &ros
  build:
    context: ..
    dockerfile: docker/pi.Dockerfile
  image: gate-pi:local
  # ROS 1 opens a port per node and peers connect back to ROS_IP: only the host network works
  # without listing ports (never publish the master beyond the lab network: ROS 1 has no auth).
  network_mode: host
  environment:
    ROS_MASTER_URI: ${ROS_MASTER_URI:-http://localhost:11311}
    ROS_IP: ${ROS_IP:?set ROS_IP to this computer's address on the lab network}
  # roslaunch shuts its nodes down cleanly on SIGINT
  stop_signal: SIGINT
  stop_grace_period: 15s
  init: true

services:
  vehicle:
    <<: *ros
    # The Pixhawk's USB (/dev/ttyACM0) or TELEM UART (/dev/serial0 on the Pi).
    devices:
      - ${FCU_DEVICE:-/dev/ttyACM0}:${FCU_DEVICE:-/dev/ttyACM0}
    command: >-
      roslaunch gate_bringup vehicle.launch
      fcu_url:=${FCU_URL:-/dev/ttyACM0:921600}
      gcs_url:=${GCS_URL:-}
      vrpn_server:=${VRPN_SERVER:?set VRPN_SERVER to the OptiTrack Motive PC}
      body:=${BODY:-drone}
      vision_pose:=${VISION_POSE:-true}
    # the infrastructure comes back if it dies (mavros losing the serial port, say)
    restart: unless-stopped

  policy:
    <<: *ros
    depends_on:
      - vehicle
    volumes:
      - ${POLICY_DIR:-./policy}:/policy:ro
      - ${FLIGHTS_DIR:-./flights}:/flights
    # --wait: use the vehicle service's master, never start one that would die with this service
    command: >-
      roslaunch --wait gate_bringup flight.launch sim:=false
      body:=${BODY:-drone}
      policy:=/policy/actor.tflite
      gate_x:=${GATE_X:?set GATE_X} gate_y:=${GATE_Y:?set GATE_Y}
      gate_z:=${GATE_Z:?set GATE_Z} gate_yaw:=${GATE_YAW:?set GATE_YAW (rad)}
      ${FLIGHT_ARGS:-}
    # a policy node that exits is not restarted behind the pilot's back
    restart: "no"
