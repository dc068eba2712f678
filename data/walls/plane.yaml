# A flat vertical wall at x = 1 m, facing -x (the ROV works at x < 1).
type: plane
plane:
  point_m: [1.0, 0.0, -1.0]   # any point of the surface, W
  normal: [-1.0, 0.0, 0.0]    # out of the wall, into the water
extent:                       # what truth/wall.ply covers
  along_m: [-2.0, 2.0]        # along the horizontal tangent, from point_m
  z_m: [-2.0, 0.0]
