# Out along y = -3, a climbing 180 degree turn at the east end, back along y = +3 and down:
# gate heights 1.0 to 2.5 m, 225 degrees of total turn. World ENU, metres and radians
# (docs/course.md).
name: hairpin
flight_volume: {x: [-8.0, 8.0], y: [-6.0, 6.0], z: [0.0, 3.5]}
floor_z: 0.0
start: [-6.5, -3.0, 1.0, 0.0]
gates:
  - [-2.5, -3.0, 1.0, 0.0]
  - [1.5, -3.0, 1.6, 0.0]
  - [4.5, -1.5, 2.2, 1.0472]
  - [4.5, 1.8, 2.5, 2.0944]
  - [1.0, 3.0, 2.0, 3.1416]
  - [-3.0, 3.0, 1.4, 3.1416]
  - [-6.0, 1.0, 1.2, -2.3562]
