# Held out (issue 20): for evaluation only; no preset, curriculum or demonstration may use it,
# and the trainer refuses it (docs/course.md "Held-out courses").
# Ten gates, one counter-clockwise lap of the room: straights along each wall, a hook into
# each new wall (gates 2, 4 and 6, 54-58 degrees off the straight line from the gate before),
# then in from the west wall across the middle. Gate heights 1.2 to 2.4 m. World ENU, metres
# and radians (docs/course.md).
name: heldout_loop10
held_out: true
flight_volume: {x: [-8.0, 8.0], y: [-6.0, 6.0], z: [0.0, 3.5]}
floor_z: 0.0
start: [-7.0, -4.5, 1.0, 0.0]
gates:
  - [-4.5, -4.5, 1.2, 0.0]        # 0 deg off its approach
  - [-0.5, -4.5, 1.6, 0.0]        # 0 deg off
  - [3.5, -2.0, 2.0, 1.5708]      # 58.0 deg off
  - [3.5, 1.5, 2.4, 1.5708]       # 0 deg off
  - [1.5, 4.3, 2.0, 3.1416]       # 54.5 deg off
  - [-2.5, 4.3, 1.8, 3.1416]      # 0 deg off
  - [-5.5, 2.3, 1.4, -1.5708]     # 56.3 deg off
  - [-5.5, -0.8, 1.2, -1.5708]    # 0 deg off
  - [-3.0, -2.3, 1.5, 0.0]        # 31.0 deg off
  - [1.0, -1.0, 1.8, 0.3491]      # 2.0 deg off
