# Four gates alternating left and right of the x axis, all facing +x, at one height
# (the drone weaves between them). World ENU, metres and radians (docs/course.md).
name: slalom
flight_volume: {x: [-8.0, 8.0], y: [-6.0, 6.0], z: [0.0, 3.5]}
floor_z: 0.0
start: [-7.0, 0.0, 1.5, 0.0]
gates:
  - [-4.0, 1.0, 1.5, 0.0]
  - [-0.5, -1.0, 1.5, 0.0]
  - [3.0, 1.0, 1.5, 0.0]
  - [6.5, -1.0, 1.5, 0.0]
