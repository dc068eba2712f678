# An outer (convex) corner of a pier at (1, 0): the solid is the quadrant
# x > 1, y > 0. Wall 1 leaves the edge along +y, wall 2 along +x; the water fills
# the 270 deg sector swept counter-clockwise from heading_1 (+y) to heading_2 (+x).
type: corner
corner:
  vertex_m: [1.0, 0.0]
  heading_1_rad: 1.5707963267948966   # wall 1 along +y (its face looks at -x)
  heading_2_rad: 0.0                  # wall 2 along +x (its face looks at -y)
extent:
  along_m: [-1.5, 1.5]
  z_m: [-2.0, 0.0]
