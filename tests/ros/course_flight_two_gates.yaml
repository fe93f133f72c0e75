# A short two-gate course for tests/ros/course_flight.test: the second gate 5 m beyond the first,
# 1 m to the left, 0.3 m higher and yawed 0.2 rad (the PD controller chained gate by gate flies
# it). World ENU, metres and radians (docs/course.md).
name: two_gates
flight_volume: {x: [-8.0, 8.0], y: [-6.0, 6.0], z: [0.0, 3.5]}
floor_z: 0.0
start: [-5.0, 0.0, 1.5, 0.0]
gates:
  - [-1.0, 0.0, 1.5, 0.0]
  - [4.0, 1.0, 1.8, 0.2]
