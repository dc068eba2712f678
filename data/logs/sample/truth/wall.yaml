type: plane
plane:
  point_m: [1, 0, 0]
  normal: [-1, 0, 0]
extent:
  along_m: [-1.6, 1.6]
  z_m: [-1.4, 0]
  tolerance_m: 5e-05
  max_edge_m: 0.25
