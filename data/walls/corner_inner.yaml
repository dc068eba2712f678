# An inner (concave) pool corner at (1, 1): the water is the quadrant x < 1,
# y < 1. Wall 1 leaves the edge along -x, wall 2 along -y; the water fills the
# sector swept counter-clockwise from heading_1 to heading_2 (here 90 deg: an
# opening below pi is an inner corner, above pi an outer one).
type: corner
corner:
  vertex_m: [1.0, 1.0]
  heading_1_rad: 3.141592653589793    # wall 1 along -x (its face looks at -y)
  heading_2_rad: -1.5707963267948966  # wall 2 along -y (its face looks at -x)
extent:
  along_m: [-1.5, 1.5]        # arc length from the edge: < 0 on wall 2, > 0 on wall 1
  z_m: [-2.0, 0.0]
