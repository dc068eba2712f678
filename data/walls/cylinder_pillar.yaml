# A round pillar of 0.25 m radius (water outside), from the floor to above the
# surface.
type: cylinder
cylinder:
  center_m: [1.2, 0.0]
  radius_m: 0.25
  z_min_m: -3.0
  z_max_m: 0.5
extent:
  tolerance_m: 5.0e-5         # the mesh's polygon stays within this of the circle
