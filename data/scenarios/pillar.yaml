name: pillar
description: a vertical pillar (radius 0.25 m at x = 1.2 m); the ROV passes it on its right at two depths
setup: mission
medium: water
duration_s: 50
seed: 4
wall:
  type: cylinder
  cylinder:
    center_m: [1.2, 0.0]
    radius_m: 0.25
    z_min_m: -1.5
    z_max_m: 0.0
  extent:
    tolerance_m: 2.0e-5
start: {x_m: 0.53, y_m: -0.9, depth_m: 0.5, yaw_rad: 1.5707963}
motion:
  type: waypoints
  speed_m_s: 0.08
  waypoints:
    - [0.53,  0.6, 0.5, 1.5707963]
    - [0.53,  0.6, 0.9, 1.5707963]
    - [0.53, -0.9, 0.9, 1.5707963]
motor:
  type: sweep
  min_angle_rad: -1.2
  max_angle_rad: -0.57
  speed_rad_s: 0.5
