# The rough masonry patch of rough_quay_wall.ply (3 m x 2 m, facing -x, made by
# scripts/make_wall_mesh.py), moved so that its mean face is at x = 1 m.
type: mesh
mesh:
  file: rough_quay_wall.ply   # relative to this file's directory, else data/walls/
  transform:                  # p_W = Rz(yaw_rad) p_file + translation_m
    translation_m: [1.0, 0.0, 0.0]
    yaw_rad: 0.0
