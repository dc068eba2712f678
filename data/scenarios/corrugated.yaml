name: corrugated
description: corrugated (sheet-pile) wall at x = 1 m, 2 cm amplitude, 0.4 m wavelength; two passes
setup: mission
medium: water
duration_s: 70
seed: 5
wall:
  type: corrugated
  corrugated:
    point_m: [1.0, 0.0, 0.0]
    normal: [-1.0, 0.0, 0.0]
    along: [0.0, 1.0, 0.0]
    amplitude_m: 0.02
    wavelength_m: 0.4
    phase_rad: 0.0
  extent:
    along_m: [-1.6, 1.6]
    z_m: [-1.4, 0.0]
    tolerance_m: 2.0e-5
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
