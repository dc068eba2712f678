name: calib_wall
description: planar pool wall at x = 1 m; the ROV weaves towards and away from the wall (0.555–0.605 m) and turns its heading by ±0.17 rad while it taps on its right, at two depths, so that the calibration states are observable (wall-normal velocity for the time offset, rotation for the lever arm, varied deflection for the stiffness)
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
start: {x_m: 0.58, y_m: -1.0, depth_m: 0.5, yaw_rad: 1.5707963}
motion:
  type: waypoints
  speed_m_s: 0.08
  waypoints:
    - [0.555, -0.75, 0.5, 1.40]
    - [0.605, -0.50, 0.5, 1.74]
    - [0.555, -0.25, 0.5, 1.40]
    - [0.605,  0.00, 0.5, 1.74]
    - [0.555,  0.25, 0.5, 1.40]
    - [0.605,  0.50, 0.5, 1.74]
    - [0.58,  0.50, 0.9, 1.5707963]
    - [0.555,  0.25, 0.9, 1.40]
    - [0.605,  0.00, 0.9, 1.74]
    - [0.555, -0.25, 0.9, 1.40]
    - [0.605, -0.50, 0.9, 1.74]
motor:
  type: sweep
  min_angle_rad: -1.11
  max_angle_rad: -0.57
  speed_rad_s: 0.5
