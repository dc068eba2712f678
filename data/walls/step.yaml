# A vertical wall at x = 1 facing -x that steps 5 cm towards the water (to
# x = 0.95) for y >= 0.5.
type: step
step:
  point_m: [1.0, 0.0, 0.0]
  normal: [-1.0, 0.0, 0.0]
  along: [0.0, 1.0, 0.0]
  step_at_m: 0.5
  height_m: 0.05
extent:
  along_m: [-1.5, 1.5]
  z_m: [-2.0, 0.0]
