name: corner
description: inner pool corner (walls x = 1 m and y = 1.2 m); the ROV follows the first wall into the corner at two depths, tapping on its right
setup: mission
medium: water
duration_s: 50
seed: 3
wall:
  type: corner
  corner:
    vertex_m: [1.0, 1.2]
    heading_1_rad: 3.14159265
    heading_2_rad: -1.5707963
  extent:
    along_m: [-1.5, 2.5]
    z_m: [-1.4, 0.0]
start: {x_m: 0.58, y_m: -0.8, depth_m: 0.5, yaw_rad: 1.5707963}
motion:
  type: waypoints
  speed_m_s: 0.08
  waypoints:
    - [0.58,  0.45, 0.5, 1.5707963]
    - [0.58,  0.45, 0.9, 1.5707963]
    - [0.58, -0.8,  0.9, 1.5707963]
motor:
  type: sweep
  min_angle_rad: -1.11
  max_angle_rad: -0.57
  speed_rad_s: 0.5
