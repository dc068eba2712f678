// The map of a touched wall: contact points fused into a point cloud with
// per-point covariance and normal, a triangle mesh of the touched surface, and
// an occupancy octree (OctoMap) whose free space is the water the rod swept.
//
// Point cloud. Contacts are fused per cubic voxel (MapOptions::fusion_voxel_m)
// in information form: a voxel holds Λ = Σ Σᵢ⁻¹ and η = Σ Σᵢ⁻¹ pᵢ, its point is
// Λ⁻¹η and its covariance Λ⁻¹, so n touches of one place with covariance Σ
// give one point with covariance Σ/n. Normals (BuildSurface) come from PCL's
// principal components of a kd-tree neighbourhood, oriented toward the
// tip-sphere centres of the voxel's contacts (they lie on the water side).
// Where the neighbourhood is not planar beyond the noise (a single tap is a
// short stroke of points, a line), the normal is the tip direction made
// orthogonal to the stroke.
//
// Surface. PCL's greedy projection triangulation of the fused points with
// their normals; the longest edge is tied to the spacing of the points
// (MapOptions::surface_edge_factor × median nearest-neighbour distance, at
// most surface_max_edge_m), so no surface spans unexplored gaps.
//
// Octree. Occupied at every contact's voxel; free along the rod in every
// sample (base → bend point → tip centre), with OctoMap's ray keys, stopped
// free_stop_m before the tip-sphere centre so that the voxel at the tip, which
// may straddle the wall, is never carved. Occupied voxels are never turned
// free by later rays.
//
// Not thread-safe; the Add* calls do not throw.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "feeler/contact/contact_types.h"
#include "feeler/geometry/triangle_mesh.h"

namespace feeler::mapping {

struct MapOptions {
  /// Edge of the cubic fusion voxel (m): contacts in one voxel fuse.
  double fusion_voxel_m = 0.005;
  /// OctoMap leaf size (m).
  double octree_resolution_m = 0.01;
  /// The free ray along the rod stops this far (m, along the rod) before the
  /// tip-sphere centre. It must exceed the tip radius plus a voxel diagonal
  /// (√3 × resolution) for the rod's last carved voxel to stay clear of the
  /// wall when the rod meets it head-on; the default leaves margin for
  /// oblique rods and the bend.
  double free_stop_m = 0.03;
  /// Radius of the neighbourhood for normal estimation (m).
  double normal_radius_m = 0.02;
  /// The neighbourhood counts as planar (its smallest principal axis is the
  /// normal) when it has at least 5 points and its second principal standard
  /// deviation is at least this many times the points' own (from their
  /// covariance): a plane through a noisy line is noise. Else the normal is
  /// the tip direction made orthogonal to the principal direction.
  double planar_extent_sigmas = 3.0;
  /// Longest surface edge as a multiple of the median nearest-neighbour
  /// distance of the fused points.
  double surface_edge_factor = 3.0;
  /// Upper bound on the longest surface edge (m).
  double surface_max_edge_m = 0.03;
  /// Contacts whose covariance has a standard deviation above this (m) along
  /// any axis are refused (they would only blur the map).
  double max_contact_std_m = 0.05;

  /// False with `*error` naming the first field out of range.
  bool IsValid(std::string* error) const;
};

/// One point of the fused cloud.
struct FusedPoint {
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();    ///< Fused position, W (m).
  Eigen::Matrix3d cov_W = Eigen::Matrix3d::Zero();  ///< Its covariance (m²).
  /// Outward unit normal (into the water); zero before BuildSurface.
  Eigen::Vector3d normal_W = Eigen::Vector3d::Zero();
  int count = 0;  ///< Contacts fused into it.
};

/// A leaf of the octree.
struct MapVoxel {
  Eigen::Vector3d center_W = Eigen::Vector3d::Zero();
  double size_m = 0.0;  ///< Edge (pruned leaves are larger than the resolution).
  bool occupied = false;
};

struct MapSummary {
  int64_t contacts_added = 0;
  int64_t contacts_rejected = 0;  ///< Non-finite, not positive definite or too uncertain.
  int64_t rod_samples_added = 0;
  int64_t rod_samples_skipped = 0;  ///< pose_valid false or non-finite.
  int64_t fused_points = 0;
  int64_t surface_triangles = 0;
  double surface_max_edge_m = 0.0;  ///< The edge bound the last BuildSurface used.
  int64_t occupied_leaves = 0;
  int64_t free_leaves = 0;
  std::size_t octree_bytes = 0;  ///< OcTree::memoryUsage().
  std::string BriefReport() const;
};

class WallMap {
 public:
  /// Aborts on invalid options (a programmer error; check IsValid first).
  explicit WallMap(const MapOptions& options = MapOptions());
  ~WallMap();
  WallMap(WallMap&&) noexcept;
  WallMap& operator=(WallMap&&) noexcept;
  WallMap(const WallMap&) = delete;
  WallMap& operator=(const WallMap&) = delete;

  /// Fuses one contact (p_W, cov_W; p_WT orients the normal) into the cloud
  /// and marks its octree voxel occupied. Returns false, and changes nothing,
  /// for a non-finite point, a covariance that is not symmetric positive
  /// definite, or a standard deviation above max_contact_std_m.
  bool AddContact(const contact::ContactPoint& contact);

  /// Carves the water the rod passed through (base, bend point, tip centre,
  /// W). Returns false, and changes nothing, when pose_valid is false or a
  /// point is not finite.
  bool AddRodSample(const contact::RodSample& sample);

  /// Starts loading the surface's module (PCL) in a second thread, so that
  /// the first BuildSurface or Write finds it loaded; they load it otherwise.
  static void PreloadSurfaceModule();

  /// Estimates the normals and triangulates the surface from the current
  /// cloud (may be called again after more contacts). An empty or tiny cloud
  /// gives an empty surface, not an error; false only when PCL fails (or its
  /// module cannot be loaded).
  bool BuildSurface(std::string* error);

  /// Writes `dir`/map.pcd (binary PCD: x y z, normal_x normal_y normal_z,
  /// curvature, cov_xx cov_xy cov_xz cov_yy cov_yz cov_zz in m², count),
  /// `dir`/surface.ply (binary PLY) and `dir`/map.bt (OctoMap binary). Creates
  /// `dir`. Calls BuildSurface first if it has not run since the last
  /// contact. False with `*error` on an unwritable directory or file.
  bool Write(const std::string& dir, std::string* error);

  /// Applies the pending free-space updates, brings the octree's inner nodes
  /// up to date and prunes it, as Write does. After it (and BuildSurface),
  /// Write and the const queries change nothing, so that they may run in
  /// several threads at once until the next Add.
  void Finalize();

  /// The fused cloud (normals valid after BuildSurface).
  std::vector<FusedPoint> FusedPoints() const;
  /// The surface of the last BuildSurface (W, faces CCW seen from the water).
  const geometry::TriangleMesh& surface() const;
  /// Every known leaf of the octree.
  std::vector<MapVoxel> Voxels() const;
  /// Calls `visit` on every known leaf of the octree, in the order of
  /// Voxels(), without building the vector.
  void VisitVoxels(const std::function<void(const MapVoxel&)>& visit) const;
  /// Occupancy of the leaf containing p_W: +1 occupied, 0 free, −1 unknown.
  int Occupancy(const Eigen::Vector3d& p_W) const;
  /// Tip-sphere centres visited by valid rod samples, one per 2 mm cell (the
  /// first sample in it): the sweep that completeness is measured over.
  std::vector<Eigen::Vector3d> TipPath() const;
  /// Tip-sphere radius of the rod samples (m; the largest seen).
  double tip_radius_m() const;
  std::size_t octree_memory_bytes() const;
  MapSummary Summary() const;
  const MapOptions& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace feeler::mapping
