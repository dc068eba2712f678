name: calib_encoder
description: planar pool wall at x = 1 m; the ROV zig-zags between x = 0.58 m (0.42 m from the wall) facing along it and x = 0.785 m (0.215 m from the wall) with its heading turned 0.30 rad away, every 0.1 m along the wall, tapping on its right, so that the same stretch of wall is touched with chord levers 0.26 to 0.39 m
setup: mission
# The encoder zero δθ turns the chord about the motor axis and moves a tip at
# lever l (the chord's reach along the wall) by δθ·l along the wall normal; a
# wall patch's own turn and shift absorb what is affine along it, so δθ is
# seen only where one patch is touched with different levers. The far leg's
# heading (+0.30 rad) keeps its push past first touch near the near leg's
# (≈ 0.1–0.15 rad of the sweep). 80 s, 3 ticks (4.602 mrad), seeds 1–3:
# 5.96, 6.46, 4.64 ± 1.03–1.21 mrad (26 taps).
medium: water
duration_s: 80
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
  waypoints:
    - [0.580, -0.80, 0.5, 1.5708]
    - [0.785, -0.70, 0.5, 1.8730]
    - [0.580, -0.60, 0.5, 1.5708]
    - [0.785, -0.50, 0.5, 1.8730]
    - [0.580, -0.40, 0.5, 1.5708]
    - [0.785, -0.30, 0.5, 1.8730]
    - [0.580, -0.20, 0.5, 1.5708]
    - [0.785, -0.10, 0.5, 1.8730]
    - [0.580, 0.00, 0.5, 1.5708]
    - [0.785, 0.10, 0.5, 1.8730]
    - [0.580, 0.20, 0.5, 1.5708]
    - [0.785, 0.30, 0.5, 1.8730]
    - [0.580, 0.40, 0.5, 1.5708]
    - [0.785, 0.50, 0.5, 1.8730]
    - [0.580, 0.60, 0.5, 1.5708]
    - [0.785, 0.55, 0.5, 1.8730]
    - [0.580, 0.45, 0.5, 1.5708]
    - [0.785, 0.35, 0.5, 1.8730]
    - [0.580, 0.25, 0.5, 1.5708]
    - [0.785, 0.15, 0.5, 1.8730]
    - [0.580, 0.05, 0.5, 1.5708]
    - [0.785, -0.05, 0.5, 1.8730]
    - [0.580, -0.15, 0.5, 1.5708]
    - [0.785, -0.25, 0.5, 1.8730]
    - [0.580, -0.35, 0.5, 1.5708]
    - [0.785, -0.45, 0.5, 1.8730]
    - [0.580, -0.55, 0.5, 1.5708]
    - [0.785, -0.65, 0.5, 1.8730]
    - [0.580, -0.75, 0.5, 1.5708]
    - [0.785, -0.85, 0.5, 1.8730]
motor:
  type: sweep
  min_angle_rad: -1.11
  max_angle_rad: -0.57
  speed_rad_s: 0.5
