# Flight on the vehicle: mavros (Pixhawk over serial or UDP), the VRPN client (OptiTrack) and the
# gate policy node, all started by `roslaunch gate_bringup flight.launch sim:=false` inside the
# Raspberry Pi image (docker/pi.Dockerfile). Read docs/real_vehicle.md first (PX4 parameters,
# geofence, kill switch, launch order).
#
#   export ROS_IP=192.168.1.21                      # this Pi's address on the lab network
#   export ROS_MASTER_URI=http://192.168.1.21:11311 # where roscore runs (Pi or ground station)
#   export VRPN_SERVER=192.168.1.5                  # the Motive PC
#   export POLICY_DIR=$HOME/policy                  # actor.tflite + actor.json (default docker/policy)
#   docker compose -f docker/compose.flight.yaml up           # Ctrl-C stops (SIGINT to roslaunch)
#
# More flight.launch arguments: FLIGHT_ARGS="auto_offboard:=false record:=/flights/run1.bag".
# UDP to the FCU instead of serial: FCU_URL=udp://:14540@192.168.1.30:14557 FCU_DEVICE=/dev/null.
services:
  flight:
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
    # The Pixhawk's USB (/dev/ttyACM0) or TELEM UART (/dev/serial0 on the Pi).
    devices:
      - ${FCU_DEVICE:-/dev/ttyACM0}:${FCU_DEVICE:-/dev/ttyACM0}
    volumes:
      - ${POLICY_DIR:-./policy}:/policy:ro
      - ${FLIGHTS_DIR:-./flights}:/flights
    command: >-
      roslaunch gate_bringup flight.launch sim:=false
      fcu_url:=${FCU_URL:-/dev/ttyACM0:921600}
      vrpn_server:=${VRPN_SERVER:?set VRPN_SERVER to the OptiTrack Motive PC}
      body:=${BODY:-drone}
      vision_pose:=${VISION_POSE:-true}
      policy:=/policy/actor.tflite
      gate_x:=${GATE_X:-0.0} gate_y:=${GATE_Y:-0.0} gate_z:=${GATE_Z:-0.0} gate_yaw:=${GATE_YAW:-0.0}
      ${FLIGHT_ARGS:-}
    # roslaunch shuts its nodes down cleanly on SIGINT (the policy node then stops streaming
    # setpoints: PX4 falls back after COM_OF_LOSS_T to COM_OBL_RC_ACT).
    stop_signal: SIGINT
    stop_grace_period: 15s
    restart: "no"
    init: true
