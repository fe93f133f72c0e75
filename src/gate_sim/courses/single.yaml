# The paper's single gate as a course: the gate 1.5 m above the floor, the flight volume the
# paper's bounds around it (gate frame x [-10, 2], y [-3, 3], z [-1.5, 2.5] m) and a typical
# start of the paper's start region. World ENU, metres and radians (docs/course.md).
name: single
flight_volume: {x: [-10.0, 2.0], y: [-3.0, 3.0], z: [0.0, 4.0]}
floor_z: 0.0
start: [-6.0, 1.0, 2.0, 0.3]
gates:
  - [0.0, 0.0, 1.5, 0.0]
