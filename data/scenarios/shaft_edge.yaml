name: shaft_edge
description: a thin pillar (radius 0.03 m) 0.28 m from the antenna base, inside the rod's reach; the sweep bends the rod around it at mid-length (shaft contact), at two depths and two stand-offs
setup: mission
medium: water
duration_s: 20
seed: 6
wall:
  type: cylinder
  cylinder:
    center_m: [0.2009, 0.4951]
    radius_m: 0.03
    z_min_m: -1.5
    z_max_m: 0.0
  extent:
    tolerance_m: 2.0e-5
start: {x_m: 0.0, y_m: 0.0, depth_m: 0.5, yaw_rad: 1.5707963}
motion:
  type: waypoints
  speed_m_s: 0.02
  waypoints:
    - [0.0,  0.0,  0.5, 1.5707963]
    - [0.0, -0.03, 0.8, 1.5707963]
motor:
  type: sweep
  min_angle_rad: -0.85
  max_angle_rad: -0.45
  speed_rad_s: 0.5
effects:
  shaft_contact: {enabled: true, value: 0.0}
