// MeshWall: signed distance to a triangle mesh through its BVH, signed with the
// angle-weighted pseudo-normals of Bærentzen & Aanæs (IEEE TVCG 2005).
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <map>
#include <utility>

#include "feeler/geometry/wall.h"

namespace feeler::geometry {
namespace {

constexpr double kOnSurface = 1e-9;  // m; see wall.cc.

// Removes zero-area triangles (they have no normal and add no surface).
TriangleMesh DropDegenerate(TriangleMesh mesh) {
  std::vector<Eigen::Vector3i> kept;
  kept.reserve(mesh.triangles.size());
  for (int i = 0; i < static_cast<int>(mesh.triangles.size()); ++i) {
    if (mesh.FaceNormal(i).squaredNorm() > 0.5) kept.push_back(mesh.triangles[i]);
  }
  mesh.triangles = std::move(kept);
  return mesh;
}

}  // namespace

std::unique_ptr<MeshWall> MeshWall::Create(TriangleMesh mesh_W, std::string* error) {
  std::string why;
  if (!mesh_W.IsValid(&why)) {
    *error = "invalid mesh: " + why;
    return nullptr;
  }
  TriangleMesh clean = DropDegenerate(std::move(mesh_W));
  if (clean.triangles.empty()) {
    *error = "the mesh has no triangle of non-zero area";
    return nullptr;
  }
  return std::unique_ptr<MeshWall>(new MeshWall(std::move(clean)));
}

MeshWall::MeshWall(TriangleMesh mesh_W) : bvh_(std::move(mesh_W)) {
  const TriangleMesh& mesh = bvh_.mesh();
  const int nt = static_cast<int>(mesh.triangles.size());
  face_normal_W_.resize(nt);
  vertex_normal_W_.assign(mesh.vertices.size(), Eigen::Vector3d::Zero());
  edge_normal_W_.assign(3 * nt, Eigen::Vector3d::Zero());
  std::map<std::pair<int, int>, Eigen::Vector3d> edge_sum;
  for (int i = 0; i < nt; ++i) {
    const Eigen::Vector3i& t = mesh.triangles[i];
    const Eigen::Vector3d n = mesh.FaceNormal(i);
    face_normal_W_[i] = n;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d& v = mesh.vertices[t[k]];
      const Eigen::Vector3d e1 = (mesh.vertices[t[(k + 1) % 3]] - v).normalized();
      const Eigen::Vector3d e2 = (mesh.vertices[t[(k + 2) % 3]] - v).normalized();
      const double angle = std::acos(std::clamp(e1.dot(e2), -1.0, 1.0));
      vertex_normal_W_[t[k]] += angle * n;
      const std::pair<int, int> key(std::min(t[k], t[(k + 1) % 3]),
                                    std::max(t[k], t[(k + 1) % 3]));
      auto it = edge_sum.emplace(key, Eigen::Vector3d::Zero()).first;
      it->second += n;
    }
  }
  for (Eigen::Vector3d& n : vertex_normal_W_) {
    if (n.squaredNorm() > 0) n.normalize();
  }
  for (int i = 0; i < nt; ++i) {
    const Eigen::Vector3i& t = mesh.triangles[i];
    for (int k = 0; k < 3; ++k) {
      const std::pair<int, int> key(std::min(t[k], t[(k + 1) % 3]),
                                    std::max(t[k], t[(k + 1) % 3]));
      const Eigen::Vector3d& s = edge_sum.at(key);
      edge_normal_W_[3 * i + k] =
          s.squaredNorm() > 0 ? s.normalized() : face_normal_W_[i];
    }
  }
}

double MeshWall::DoSignedDistance(const Eigen::Vector3d& p_W, Eigen::Vector3d* closest_W,
                                  Eigen::Vector3d* normal_W) const {
  const TriangleMeshBvh::Hit hit = bvh_.ClosestPoint(p_W);
  const Eigen::Vector3i& t = bvh_.mesh().triangles[hit.triangle];
  Eigen::Vector3d pseudo = face_normal_W_[hit.triangle];
  switch (hit.feature) {
    case TriangleFeature::kFace:
      break;
    case TriangleFeature::kEdge01:
      pseudo = edge_normal_W_[3 * hit.triangle];
      break;
    case TriangleFeature::kEdge12:
      pseudo = edge_normal_W_[3 * hit.triangle + 1];
      break;
    case TriangleFeature::kEdge20:
      pseudo = edge_normal_W_[3 * hit.triangle + 2];
      break;
    case TriangleFeature::kVertex0:
      pseudo = vertex_normal_W_[t[0]];
      break;
    case TriangleFeature::kVertex1:
      pseudo = vertex_normal_W_[t[1]];
      break;
    case TriangleFeature::kVertex2:
      pseudo = vertex_normal_W_[t[2]];
      break;
  }
  const Eigen::Vector3d diff = p_W - hit.point;
  const double dist = std::sqrt(hit.squared_distance);
  const double d = diff.dot(pseudo) < 0 ? -dist : dist;
  *closest_W = hit.point;
  *normal_W = std::abs(d) > kOnSurface ? Eigen::Vector3d(diff / d) : pseudo;
  return d;
}

}  // namespace feeler::geometry
