name: wall_follow
description: closed-loop wall following (SYSTEM.md §9) along a planar pool wall at x = 1 m, the wall on the right; the controller runs on the decoded frames and the motion capture
setup: mission
medium: water
duration_s: 40
seed: 11
wall:
  type: plane
  plane:
    point_m: [1.0, 0.0, 0.0]
    normal: [-1.0, 0.0, 0.0]
  extent:
    # The simulator's plane is unbounded; the extent bounds truth/wall.ply and
    # the evaluation. Following at 0.08 m/s from y = -1 for 40 s the ROV ends
    # near y = 2.7 and its rod touches up to y = 3.1: at 2.6 those contacts
    # were scored against the mesh's edge (map RMS 124 mm on seed 6).
    along_m: [-1.6, 3.6]
    z_m: [-1.4, 0.0]
start: {x_m: 0.55, y_m: -1.0, depth_m: 0.6, yaw_rad: 1.5707963}
motion:
  type: wall_follow
  wall_follow:
    speed_m_s: 0.08
    distance_m: 0.45
    distance_gain_per_s: 0.5
    yaw_gain_per_s: 1.0
    psi_target_rad: 0.05
    psi_gain_per_s: 3.0
    search_speed_rad_s: 0.5
    wall_side: -1
    min_angle_rad: -1.5
    max_angle_rad: 0.0
motor:
  type: hold
  min_angle_rad: -1.5
  max_angle_rad: -0.6
  speed_rad_s: 0.5
