// Accuracy of a wall map against the true wall (truth/wall.ply of a simulated
// log): only the evaluation reads truth/.
//
// Definitions (all distances to the true mesh are exact closest-point
// distances through geometry::TriangleMeshBvh, signed with the pseudo-normal, +
// in the water):
//  - Cloud error: |distance| of every fused point: RMS, 95th percentile, max;
//    and the mean signed distance (a bias toward the water is > 0).
//  - Normal error: angle between each fused point's normal and the true normal
//    at its closest wall point (mean and 95th percentile).
//  - Swept region: the part of the true wall that the tip sphere came within
//    `swept_reach_m` of touching during the run, i.e. the wall points within
//    tip radius + swept_reach_m of a tip-sphere centre of some valid rod sample
//    (WallMap::TipPath). The wall is sampled at random, uniformly by area
//    (fixed seed), at one sample per sample_spacing_m².
//  - Touched region: the wall points within swept_reach_m of a true contact
//    point (truth/antenna.csv), i.e. the wall that the tip did touch. The swept
//    region also holds near misses (the tip passing within swept_reach_m of the
//    wall without touching it, at the ends of every tap), which no touch map
//    can cover.
//  - Completeness: the share of the touched region's area within
//    coverage_tolerance_m of the map. Reported for the cloud alone (nearest
//    fused point), for the surface alone (nearest point of the mesh) and for
//    their union (`completeness`); `swept_completeness` is the union's share
//    of the swept region. Without true contact points the touched region is
//    the swept one.
//  - OctoMap classification, per leaf (pruned leaves count once, with their
//    size): occupied leaves "on the wall" when the wall passes through the cube
//    (|distance of the centre| <= half its diagonal), else off it; free leaves
//    "inside the wall" when the centre lies behind the surface, and "touching"
//    the wall when the cube may reach it (distance of the centre < half the
//    diagonal; includes those inside).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "feeler/mapping/wall_map.h"

namespace feeler::evaluation {

struct MetricsOptions {
  double coverage_tolerance_m = 0.01;  ///< A wall point is covered within this (m).
  double swept_reach_m = 0.005;        ///< Beyond the tip-sphere surface (m).
  double sample_spacing_m = 0.002;     ///< One wall sample per spacing² (m).
  uint64_t seed = 1;                   ///< Of the wall sampling.
};

struct MapMetrics {
  int64_t fused_points = 0;
  double rms_m = 0.0;
  double p95_m = 0.0;
  double max_m = 0.0;
  double mean_signed_m = 0.0;
  double normal_mean_deg = 0.0;
  double normal_p95_deg = 0.0;

  double swept_area_m2 = 0.0;
  double touched_area_m2 = 0.0;
  double completeness = 0.0;        ///< Cloud or surface, share of touched area.
  double swept_completeness = 0.0;  ///< Cloud or surface, share of swept area.
  double cloud_completeness = 0.0;
  double surface_completeness = 0.0;
  double surface_area_m2 = 0.0;  ///< Area of the map's surface mesh.

  int64_t occupied_leaves = 0;
  int64_t occupied_on_wall = 0;
  int64_t occupied_off_wall = 0;
  int64_t free_leaves = 0;
  int64_t free_inside_wall = 0;
  int64_t free_touching_wall = 0;

  std::string BriefReport() const;
};

/// Evaluates `map` (its fused points, its surface as last built, its octree and
/// tip path) against the wall in `wall_ply`; `touched_W` are the true contact
/// points (empty: completeness over the swept region). False with `*error` for
/// an unreadable or invalid PLY or a mesh without a proper triangle; an empty
/// map gives zero figures, not an error.
bool EvaluateMap(const mapping::WallMap& map, const std::string& wall_ply,
                 std::vector<Eigen::Vector3d> touched_W, const MetricsOptions& options,
                 MapMetrics* metrics, std::string* error);
bool EvaluateMap(const mapping::WallMap& map, const std::string& wall_ply,
                 const MetricsOptions& options, MapMetrics* metrics, std::string* error);
/// As above, with the octree read only once `octree_ready()` has returned:
/// the caller may still be finishing it (WallMap::Finalize in another thread)
/// while the cloud, the surface and the tip path are evaluated.
bool EvaluateMap(const mapping::WallMap& map, const std::string& wall_ply,
                 std::vector<Eigen::Vector3d> touched_W, const MetricsOptions& options,
                 MapMetrics* metrics, std::string* error,
                 const std::function<void()>& octree_ready);

}  // namespace feeler::evaluation
