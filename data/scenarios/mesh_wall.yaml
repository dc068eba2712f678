name: mesh_wall
description: rough masonry quay wall (data/walls/rough_quay_wall.ply, mean face at x = 1 m); two passes
setup: mission
medium: water
duration_s: 70
seed: 6
wall:
  type: mesh
  mesh:
    file: rough_quay_wall.ply
    transform:
      translation_m: [1.0, 0.0, 0.0]
      yaw_rad: 0.0
start: {x_m: 0.565, y_m: -1.0, depth_m: 0.5, yaw_rad: 1.5707963}
motion:
  type: waypoints
  speed_m_s: 0.08
  waypoints:
    - [0.565, 1.0, 0.5, 1.5707963]
    - [0.565, 1.0, 0.9, 1.5707963]
    - [0.565, -1.0, 0.9, 1.5707963]
motor:
  type: sweep
  min_angle_rad: -1.11
  max_angle_rad: -0.57
  speed_rad_s: 0.5
