name: calib_yaw
description: planar pool wall at x = 1 m; as calib_wall, but the heading turns by ±0.17 rad at every 0.1 m along the wall (yaw gain 3 /s, rates up to 0.5 rad/s) while the ROV weaves 0.555–0.605 m from the wall and taps on its right, so that the tip moves along the wall normal fast at fixed motor angle (the time offset's information) and the body turns often (the lever arm's); two depths
setup: mission
medium: water
duration_s: 40
seed: 21
wall:
  type: plane
  plane:
    point_m: [1.0, 0.0, 0.0]
    normal: [-1.0, 0.0, 0.0]
  extent:
    along_m: [-1.6, 1.6]
    z_m: [-1.4, 0.0]
start: {x_m: 0.58, y_m: -0.9, depth_m: 0.5, yaw_rad: 1.5707963}
motion:
  type: waypoints
  speed_m_s: 0.08
  yaw_gain_per_s: 3.0
  arrive_radius_m: 0.04
  waypoints:
    - [0.555, -0.80, 0.5, 1.4008]
    - [0.605, -0.70, 0.5, 1.7408]
    - [0.555, -0.60, 0.5, 1.4008]
    - [0.605, -0.50, 0.5, 1.7408]
    - [0.555, -0.40, 0.5, 1.4008]
    - [0.605, -0.30, 0.5, 1.7408]
    - [0.555, -0.20, 0.5, 1.4008]
    - [0.605, -0.10, 0.5, 1.7408]
    - [0.555,  0.00, 0.5, 1.4008]
    - [0.605,  0.10, 0.5, 1.7408]
    - [0.555,  0.20, 0.5, 1.4008]
    - [0.605,  0.30, 0.5, 1.7408]
    - [0.555,  0.40, 0.5, 1.4008]
    - [0.605,  0.50, 0.5, 1.7408]
    - [0.555,  0.60, 0.5, 1.4008]
    - [0.605,  0.60, 0.9, 1.7408]
    - [0.555,  0.50, 0.9, 1.4008]
    - [0.605,  0.40, 0.9, 1.7408]
    - [0.555,  0.30, 0.9, 1.4008]
    - [0.605,  0.20, 0.9, 1.7408]
    - [0.555,  0.10, 0.9, 1.4008]
    - [0.605,  0.00, 0.9, 1.7408]
    - [0.555, -0.10, 0.9, 1.4008]
    - [0.605, -0.20, 0.9, 1.7408]
    - [0.555, -0.30, 0.9, 1.4008]
    - [0.605, -0.40, 0.9, 1.7408]
    - [0.555, -0.50, 0.9, 1.4008]
    - [0.605, -0.60, 0.9, 1.7408]
    - [0.555, -0.70, 0.9, 1.4008]
    - [0.605, -0.80, 0.9, 1.7408]
motor:
  type: sweep
  min_angle_rad: -1.11
  max_angle_rad: -0.57
  speed_rad_s: 0.5
