# Held out (issue 20): for evaluation only; no preset, curriculum or demonstration may use it,
# and the trainer refuses it (docs/course.md "Held-out courses").
# West to east in an S: a left hook, two right hooks and a left hook again (gates a quarter
# turn from the one before, 40-60 degrees off the straight line from it), climbing to 2.4 m
# and dropping to 1.2 m. World ENU, metres and radians (docs/course.md).
name: heldout_switchback
held_out: true
flight_volume: {x: [-8.0, 8.0], y: [-6.0, 6.0], z: [0.0, 3.5]}
floor_z: 0.0
start: [-7.0, -3.0, 1.5, 0.0]
gates:
  - [-4.5, -3.0, 1.5, 0.0]        # 0 deg off its approach
  - [-1.0, -0.5, 2.1, 1.5708]     # 54.5 deg off
  - [2.0, 2.0, 2.4, 0.0]          # -39.8 deg off
  - [4.5, -0.5, 1.8, -1.5708]     # -45.0 deg off
  - [6.5, -4.0, 1.2, 0.0]         # 60.3 deg off
