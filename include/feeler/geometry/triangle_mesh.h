// Triangle meshes of wall surfaces and exact closest-point queries on them.
//
// A TriangleMesh is an indexed triangle list in metres, in whatever frame its
// producer states (walls: W). Faces are wound counter-clockwise seen from the
// water: (v1 - v0) x (v2 - v0) points out of the wall, into the water.
//
// TriangleMeshBvh is a bounding-volume hierarchy (axis-aligned boxes, median
// split) built once over the triangles; ClosestPoint() is an exact point-triangle
// query (Ericson, Real-Time Collision Detection §5.1.5) that visits O(log n)
// nodes for points near the surface, and reports which feature (face, edge or
// vertex) the closest point lies on, so that a caller can sign the distance with
// the angle-weighted pseudo-normal (Bærentzen & Aanæs 2005).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

namespace feeler::geometry {

struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;   ///< Positions, m.
  std::vector<Eigen::Vector3i> triangles;  ///< Vertex indices, CCW seen from the water.

  /// Checks that every index is in range and every vertex is finite; the first
  /// problem goes to `*error` ("triangle 12: vertex index 40 out of range [0, 39]").
  bool IsValid(std::string* error) const;
  /// Outward unit normal of triangle `i` (zero for a degenerate triangle).
  Eigen::Vector3d FaceNormal(int i) const;
};

/// Which part of a triangle a closest point lies on.
enum class TriangleFeature : std::uint8_t {
  kFace,
  kEdge01,
  kEdge12,
  kEdge20,
  kVertex0,
  kVertex1,
  kVertex2,
};

/// Exact closest point on triangle (a, b, c) to p (Ericson's Voronoi-region
/// method). Works for degenerate triangles (returns a point on the segment or
/// vertex). `*feature` (optional) receives the region of the answer.
Eigen::Vector3d ClosestPointOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                       const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                                       TriangleFeature* feature = nullptr);

/// Bounding-volume hierarchy over the triangles of a mesh. The mesh is copied;
/// queries are const and thread-safe, and do not allocate.
class TriangleMeshBvh {
 public:
  struct Hit {
    int triangle = -1;  ///< Index into the mesh's triangles; -1 for an empty mesh.
    Eigen::Vector3d point = Eigen::Vector3d::Zero();  ///< Closest point, mesh frame.
    double squared_distance = 0.0;
    TriangleFeature feature = TriangleFeature::kFace;
  };

  TriangleMeshBvh() = default;
  /// Builds the tree. The mesh must be valid (TriangleMesh::IsValid); aborts
  /// otherwise (a programmer error: validate user meshes first).
  explicit TriangleMeshBvh(TriangleMesh mesh);

  /// The closest point of the whole mesh to `p`. Ties between triangles at
  /// exactly the same distance go to the one found first.
  Hit ClosestPoint(const Eigen::Vector3d& p) const;
  /// The same by scanning every triangle: the reference for tests.
  Hit ClosestPointBruteForce(const Eigen::Vector3d& p) const;

  const TriangleMesh& mesh() const { return mesh_; }
  int num_nodes() const { return static_cast<int>(nodes_.size()); }

 private:
  struct Node {
    Eigen::Vector3d lo, hi;  // Box of the node's triangles.
    int left = -1;           // Children (inner node); -1 for a leaf.
    int right = -1;
    int begin = 0, end = 0;  // Leaf: range into order_.
  };
  int Build(int begin, int end, std::vector<Eigen::Vector3d>* centroids);
  void TestTriangle(int tri, const Eigen::Vector3d& p, Hit* best) const;

  TriangleMesh mesh_;
  std::vector<Node> nodes_;
  std::vector<int> order_;  // Triangle indices, leaves hold contiguous ranges.
  std::vector<Eigen::Vector3d> corners_;  // 6 per entry of order_ (triangle_mesh.cc).
};

}  // namespace feeler::geometry
