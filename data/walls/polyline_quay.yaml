# A quay wall with a bend: vertical, through the (x, y) path below, extruded
# from z_min_m to z_max_m. The water is on the LEFT walking from the first vertex
# to the last (here: at x < 1); the end segments continue as rays.
type: polyline
polyline:
  vertices_m: [[1.0, -2.0], [1.0, 0.0], [1.5, 1.0], [1.5, 2.0]]
  z_min_m: -2.5
  z_max_m: 0.2
extent:
  tolerance_m: 5.0e-5
  max_edge_m: 0.25
