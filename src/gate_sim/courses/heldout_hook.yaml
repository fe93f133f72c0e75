# Held out (issue 20): for evaluation only; no preset, curriculum or demonstration may use it,
# and the trainer refuses it (docs/course.md "Held-out courses").
# A counter-clockwise loop of 90 degree hooks: each gate after the first turns a quarter from
# the one before and stands 53-61 degrees off the straight line from it, so flying straight
# at its centre meets its frame from the side; the drone has to run on past it and turn in.
# World ENU, metres and radians (docs/course.md).
name: heldout_hook
held_out: true
flight_volume: {x: [-8.0, 8.0], y: [-6.0, 6.0], z: [0.0, 3.5]}
floor_z: 0.0
start: [-6.5, -4.0, 1.2, 0.0]
gates:
  - [-3.0, -4.0, 1.2, 0.0]        # 0 deg off its approach
  - [1.5, -1.5, 1.7, 1.5708]      # 60.9 deg off
  - [-1.5, 2.5, 2.2, 3.1416]      # 53.1 deg off
  - [-5.5, -0.5, 1.6, -1.5708]    # 53.1 deg off
