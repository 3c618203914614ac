# csom_mapper debris world (sim_bridge.world); metres, radians
format: csom_world
version: 1
name: paper
description: generate_world(seed=2, size=(8, 8))
seed: 2
bounds: [-0.5, -0.5, 7.5, 7.5]
cell_size: 1.0
robot_radius: 0.1
entrance: [0.0, 0.0]
walls:
- center: [3.5, -0.45, 0.2]
  half_extents: [4.0, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [3.5, 7.45, 0.2]
  half_extents: [4.0, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [-0.45, 3.5, 0.2]
  half_extents: [0.05, 3.9, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [7.45, 3.5, 0.2]
  half_extents: [0.05, 3.9, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [0.5, 0.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [0.5, 3.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [0.5, 5.5, 0.2]
  half_extents: [0.05, 1.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [1.5, 4.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [1.5, 6.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [2.5, 2.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [2.5, 7.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [3.5, 2.5, 0.2]
  half_extents: [0.05, 2.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [3.5, 6.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [4.5, 2.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [4.5, 5.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [5.5, 2.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [5.5, 4.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [5.5, 6.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [6.5, 2.0, 0.2]
  half_extents: [0.05, 1.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [6.5, 7.0, 0.2]
  half_extents: [0.05, 0.55, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [2.0, 0.5, 0.2]
  half_extents: [1.55, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [5.5, 0.5, 0.2]
  half_extents: [1.05, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [1.0, 1.5, 0.2]
  half_extents: [1.55, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [5.0, 1.5, 0.2]
  half_extents: [0.55, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [1.0, 2.5, 0.2]
  half_extents: [0.55, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [3.0, 3.5, 0.2]
  half_extents: [0.55, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [5.0, 3.5, 0.2]
  half_extents: [0.55, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [1.0, 4.5, 0.2]
  half_extents: [0.55, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [3.0, 4.5, 0.2]
  half_extents: [0.55, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [6.5, 4.5, 0.2]
  half_extents: [1.05, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [2.5, 5.5, 0.2]
  half_extents: [1.05, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [5.5, 5.5, 0.2]
  half_extents: [1.05, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [1.0, 6.5, 0.2]
  half_extents: [0.55, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
- center: [5.0, 6.5, 0.2]
  half_extents: [0.55, 0.05, 0.2]
  yaw: 0.0
  tilt: 0.0
rubble:
- center: [6.068, 2.8713, 0.0526]
  half_extents: [0.2739, 0.1059, 0.02]
  yaw: 2.5738
  tilt: 0.3232
- center: [6.7384, 3.8109, 0.1094]
  half_extents: [0.1402, 0.1684, 0.1094]
  yaw: -0.2719
  tilt: 0.0
- center: [4.1944, 3.0281, 0.0884]
  half_extents: [0.1087, 0.1769, 0.0884]
  yaw: 1.8375
  tilt: 0.0
- center: [0.2296, 7.0356, 0.0721]
  half_extents: [0.1508, 0.1549, 0.02]
  yaw: 1.3423
  tilt: 0.3512
- center: [4.2441, 0.1025, 0.0921]
  half_extents: [0.1613, 0.1466, 0.02]
  yaw: -1.8534
  tilt: 0.5364
- center: [4.2663, -0.1532, 0.047]
  half_extents: [0.1032, 0.1437, 0.047]
  yaw: 0.8846
  tilt: 0.0
- center: [5.0759, 3.1157, 0.0712]
  half_extents: [0.089, 0.0784, 0.0712]
  yaw: 2.4591
  tilt: 0.0
- center: [2.1263, 4.1431, 0.0738]
  half_extents: [0.0921, 0.0911, 0.0738]
  yaw: 2.9702
  tilt: 0.0
- center: [3.271, 1.7921, 0.1131]
  half_extents: [0.1413, 0.1192, 0.1131]
  yaw: 0.1128
  tilt: 0.0
- center: [0.7671, 4.8175, 0.0411]
  half_extents: [0.1595, 0.1755, 0.0411]
  yaw: -2.7288
  tilt: 0.0
- center: [4.8701, -0.0075, 0.0684]
  half_extents: [0.0892, 0.1162, 0.0684]
  yaw: 2.4601
  tilt: 0.0
- center: [-0.1409, 4.7071, 0.0523]
  half_extents: [0.1748, 0.0804, 0.0523]
  yaw: 2.4669
  tilt: 0.0
- center: [4.2934, 3.2781, 0.0749]
  half_extents: [0.0895, 0.1319, 0.0749]
  yaw: 3.0653
  tilt: 0.0
- center: [2.8012, 0.9151, 0.065]
  half_extents: [0.1441, 0.1045, 0.02]
  yaw: -2.5885
  tilt: 0.468
- center: [1.0158, 2.9547, 0.0798]
  half_extents: [0.2692, 0.1353, 0.02]
  yaw: 1.0
  tilt: 0.4758
- center: [1.0706, 0.7952, 0.0645]
  half_extents: [0.0791, 0.0815, 0.0645]
  yaw: -1.5265
  tilt: 0.0
- center: [1.1429, 1.8081, 0.0833]
  half_extents: [0.129, 0.1756, 0.02]
  yaw: -1.2536
  tilt: 0.3774
victims:
- {x: 5.0, y: 1.7, radius: 0.1, height: 0.25}
- {x: 5.3, y: 6.0, radius: 0.1, height: 0.25}
- {x: 3.3, y: 4.0, radius: 0.1, height: 0.25}
- {x: 7.0, y: 7.3, radius: 0.1, height: 0.25}
- {x: 1.0, y: 6.3, radius: 0.1, height: 0.25}
path:
- [0.0, 0.0]
- [0.33, 0.67]
- [0.41, 0.71]
- [0.95, 1.03]
- [2.63, 1.29]
- [2.71, 1.39]
- [2.71, 2.95]
- [2.29, 3.39]
- [2.29, 3.63]
- [2.39, 3.71]
- [2.85, 4.0]
- [2.17, 3.87]
- [1.95, 3.91]
- [1.87, 3.99]
- [1.69, 4.65]
- [1.29, 5.41]
- [0.922, 5.857]
- [1.35, 5.31]
- [1.57, 5.27]
- [3.73, 5.29]
- [4.77, 5.93]
- [4.857, 5.922]
- [4.31, 6.35]
- [4.27, 6.57]
- [4.35, 6.69]
- [4.57, 6.73]
- [5.97, 6.69]
- [6.39, 6.29]
- [6.63, 6.29]
- [6.91, 6.69]
- [6.922, 6.857]
- [6.71, 5.37]
- [6.31, 5.09]
- [5.33, 4.67]
- [4.07, 3.51]
- [4.05, 3.41]
- [3.83, 3.13]
- [3.85, 2.85]
- [3.97, 2.73]
- [4.07, 2.71]
- [4.63, 2.71]
- [4.71, 2.61]
- [5.078, 2.143]
