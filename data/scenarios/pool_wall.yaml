name: pool_wall
description: planar pool wall at x = 1 m; two passes along it at 0.5 m and 0.9 m depth, tapping sweep on the right
setup: mission
medium: water
duration_s: 70
seed: 1
wall:
  type: plane
  plane:
    point_m: [1.0, 0.0, 0.0]
    normal: [-1.0, 0.0, 0.0]
  extent:
    along_m: [-1.6, 1.6]
    z_m: [-1.4, 0.0]
start: {x_m: 0.58, y_m: -1.0, depth_m: 0.5, yaw_rad: 1.5707963}
motion:
  type: waypoints
  speed_m_s: 0.08
  waypoints:
    - [0.58,  1.0, 0.5, 1.5707963]
    - [0.58,  1.0, 0.9, 1.5707963]
    - [0.58, -1.0, 0.9, 1.5707963]
motor:
  type: sweep
  min_angle_rad: -1.11
  max_angle_rad: -0.57
  speed_rad_s: 0.5
