// Wall geometry for the contact simulator: signed distance, closest point and
// normal, first contact along a segment (the rod's shaft), and a triangle mesh of
// the surface (truth/wall.ply).
//
// Frames and units: every point is in W (docs/SYSTEM.md §2), in metres. The
// signed distance is positive in the water (outside the solid), negative inside,
// zero on the surface. The normal returned with it is the outward unit normal,
// i.e. the gradient of the signed distance: (p − closest)/d away from the surface,
// the face normal on it. For a tip sphere of radius r centred at p_WT the touched
// wall point is p_WT − r·n (docs/SYSTEM.md §7), and the contact condition is
// SignedDistance(p_WT) <= r.
//
// Queries are const, thread-safe, and neither throw nor allocate. Bad
// configurations are rejected by MakeWall() with a message; they never abort.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>

#include "feeler/geometry/triangle_mesh.h"
#include "feeler/geometry/wall_config.h"

namespace feeler::geometry {

class Wall {
 public:
  virtual ~Wall() = default;

  /// Signed distance from `p_W` to the surface (m, + in the water). Optionally
  /// the closest surface point and the outward unit normal (see above). A
  /// non-finite `p_W` gives NaN.
  double SignedDistance(const Eigen::Vector3d& p_W, Eigen::Vector3d* closest_W = nullptr,
                        Eigen::Vector3d* normal_W = nullptr) const;

  /// Smallest t in [0, 1] such that a_W + t (b_W − a_W) is within `clearance` (m;
  /// may be negative: a penetration depth) of the wall, i.e. SignedDistance <=
  /// clearance. Returns false (and leaves `*t`) when no point of the segment is,
  /// or an input is not finite; true with *t = 0 when a_W already is. The
  /// generic implementation sphere-traces the signed distance (exact for a
  /// 1-Lipschitz distance, so it cannot step over a contact) and refines by
  /// bisection; t is accurate to 1e-9 m along the segment.
  bool FirstContactAlongSegment(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W,
                                double clearance, double* t) const;

  /// A triangle mesh of the surface (W, faces CCW seen from the water) over the
  /// configured extent, within extent.tolerance_m of the analytic surface.
  virtual TriangleMesh ToMesh() const = 0;

 protected:
  /// Both pointers are non-null; `p_W` is finite.
  virtual double DoSignedDistance(const Eigen::Vector3d& p_W, Eigen::Vector3d* closest_W,
                                  Eigen::Vector3d* normal_W) const = 0;
  /// Override with an exact intersection; inputs are finite, `t` non-null.
  virtual bool DoFirstContact(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W,
                              double clearance, double* t) const;
};

/// A wall given by a triangle mesh (W), with a bounding-volume hierarchy for
/// O(log n) closest-point queries. The distance is signed with the
/// angle-weighted pseudo-normal of the closest feature (Bærentzen & Aanæs),
/// which is exact for a closed, consistently oriented mesh; for an open patch it
/// is exact wherever the closest point is not on the patch's border. Degenerate
/// (zero-area) triangles are dropped.
class MeshWall : public Wall {
 public:
  /// Returns nullptr with `*error` set when the mesh is invalid or has no
  /// non-degenerate triangle.
  static std::unique_ptr<MeshWall> Create(TriangleMesh mesh_W, std::string* error);

  TriangleMesh ToMesh() const override { return bvh_.mesh(); }
  const TriangleMeshBvh& bvh() const { return bvh_; }

 protected:
  double DoSignedDistance(const Eigen::Vector3d& p_W, Eigen::Vector3d* closest_W,
                          Eigen::Vector3d* normal_W) const override;

 private:
  explicit MeshWall(TriangleMesh mesh_W);

  TriangleMeshBvh bvh_;
  std::vector<Eigen::Vector3d> face_normal_W_;    // Per triangle, unit.
  std::vector<Eigen::Vector3d> vertex_normal_W_;  // Angle-weighted, per vertex.
  std::vector<Eigen::Vector3d> edge_normal_W_;    // 3 per triangle: 01, 12, 20.
};

/// Builds the wall that `config` describes. `base_dir` is the directory of the
/// file the config came from (mesh files are looked up there first, then in
/// data/walls/). Returns nullptr with a one-line `*error` for an invalid config
/// or an unreadable mesh file.
std::unique_ptr<Wall> MakeWall(const WallConfig& config, const std::string& base_dir,
                               std::string* error);

/// Where MakeWall finds a mesh file: absolute paths as given, else `base_dir`/file
/// if it exists, else walls/file in the data directories (config/resources.h).
/// Empty if none exists.
std::string FindWallFile(const std::string& file, const std::string& base_dir);

}  // namespace feeler::geometry
