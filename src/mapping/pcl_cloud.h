// The PCL side of the wall map (normals, triangulation, PCD output), behind
// plain types so that only pcl_cloud.cc compiles PCL headers.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "feeler/geometry/triangle_mesh.h"
#include "feeler/mapping/wall_map.h"

namespace feeler::mapping::internal {

/// Normals of `points` (their p_W) from the principal components of the
/// neighbours within `radius_m` (PCL kd-tree, pcl::computeMeanAndCovarianceMatrix,
/// pcl::eigen33: the computation of pcl::NormalEstimation). `prior[i]` is a
/// direction toward the water at point i (unit or zero); it orients the
/// normal and replaces it, made orthogonal to the principal direction, where
/// the neighbourhood is not planar (fewer than 5 points, or a second principal
/// standard deviation below `planar_extent_sigmas` × the neighbours' mean
/// standard deviation √(tr Σ / 3)). Writes points[i].normal_W and
/// curvature[i] (λ₀ / Σλ, NaN where not planar).
void EstimateNormals(const std::vector<Eigen::Vector3d>& prior, double radius_m,
                     double planar_extent_sigmas, std::vector<FusedPoint>* points,
                     std::vector<float>* curvature);

/// Median distance from each point to its nearest other point (0 for fewer
/// than two points).
double MedianSpacing(const std::vector<FusedPoint>& points);

/// Greedy projection triangulation of the points with their normals, edges
/// at most `max_edge_m`; faces wound CCW seen along the normals. False with
/// `*error` if PCL throws.
bool Triangulate(const std::vector<FusedPoint>& points, double max_edge_m,
                 geometry::TriangleMesh* mesh, std::string* error);

/// Binary PCD with the fields of WallMap::Write.
bool WritePcd(const std::string& path, const std::vector<FusedPoint>& points,
              const std::vector<float>& curvature, std::string* error);

}  // namespace feeler::mapping::internal
