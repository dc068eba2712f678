#include "feeler/geometry/triangle_mesh.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "feeler/common/check.h"

namespace feeler::geometry {
namespace {

constexpr int kLeafSize = 4;
constexpr int kCornerStride = 6;  // Vectors per entry of TriangleMeshBvh::corners_.
constexpr int kMaxDepth = 64;

// Closest point on segment [a, b]; `*at_a` / `*at_b` tell whether it is an end.
Eigen::Vector3d ClosestOnSegment(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                 const Eigen::Vector3d& b, double* t_out) {
  const Eigen::Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  double t = len2 > 0.0 ? (p - a).dot(ab) / len2 : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  *t_out = t;
  return a + t * ab;
}

double BoxSquaredDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& lo,
                          const Eigen::Vector3d& hi) {
  double d2 = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double v = p[k] < lo[k] ? lo[k] - p[k] : (p[k] > hi[k] ? p[k] - hi[k] : 0.0);
    d2 += v * v;
  }
  return d2;
}

}  // namespace

bool TriangleMesh::IsValid(std::string* error) const {
  const int n = static_cast<int>(vertices.size());
  for (int i = 0; i < n; ++i) {
    if (!vertices[i].allFinite()) {
      if (error) *error = "vertex " + std::to_string(i) + ": not a finite position";
      return false;
    }
  }
  for (size_t t = 0; t < triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int v = triangles[t][k];
      if (v < 0 || v >= n) {
        if (error) {
          std::ostringstream s;
          s << "triangle " << t << ": vertex index " << v << " out of range [0, " << n - 1
            << "]";
          *error = s.str();
        }
        return false;
      }
    }
  }
  return true;
}

Eigen::Vector3d TriangleMesh::FaceNormal(int i) const {
  const Eigen::Vector3i& t = triangles[i];
  const Eigen::Vector3d n =
      (vertices[t[1]] - vertices[t[0]]).cross(vertices[t[2]] - vertices[t[0]]);
  const double len = n.norm();
  return len > 0.0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d::Zero();
}

namespace {

// ClosestPointOnTriangle's test for a segment or a point.
bool IsDegenerate(const Eigen::Vector3d& ab, const Eigen::Vector3d& ac) {
  const double scale2 = std::max({ab.squaredNorm(), ac.squaredNorm(), 1e-300});
  return ab.cross(ac).squaredNorm() <= 1e-24 * scale2 * scale2;
}

// Ericson, Real-Time Collision Detection, ClosestPtPointTriangle, for a
// triangle that is not degenerate, with its edges ab = b − a and ac = c − a.
inline Eigen::Vector3d ClosestOnProperTriangle(
    const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
    const Eigen::Vector3d& c, const Eigen::Vector3d& ab, const Eigen::Vector3d& ac,
    TriangleFeature* f) {
  const Eigen::Vector3d ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0.0 && d2 <= 0.0) {
    *f = TriangleFeature::kVertex0;
    return a;
  }
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0.0 && d4 <= d3) {
    *f = TriangleFeature::kVertex1;
    return b;
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    *f = TriangleFeature::kEdge01;
    return a + (d1 / (d1 - d3)) * ab;
  }
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0.0 && d5 <= d6) {
    *f = TriangleFeature::kVertex2;
    return c;
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    *f = TriangleFeature::kEdge20;
    return a + (d2 / (d2 - d6)) * ac;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    *f = TriangleFeature::kEdge12;
    return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  }
  const double denom = 1.0 / (va + vb + vc);
  *f = TriangleFeature::kFace;
  return a + ab * (vb * denom) + ac * (vc * denom);
}

}  // namespace

Eigen::Vector3d ClosestPointOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                       const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                                       TriangleFeature* feature) {
  TriangleFeature dummy;
  TriangleFeature* f = feature ? feature : &dummy;
  const Eigen::Vector3d ab = b - a, ac = c - a;
  if (IsDegenerate(ab, ac)) {
    // Degenerate (a segment or a point): the best of the three edges.
    const Eigen::Vector3d* v[3] = {&a, &b, &c};
    const TriangleFeature edges[3] = {TriangleFeature::kEdge01, TriangleFeature::kEdge12,
                                      TriangleFeature::kEdge20};
    const TriangleFeature ends[3][2] = {
        {TriangleFeature::kVertex0, TriangleFeature::kVertex1},
        {TriangleFeature::kVertex1, TriangleFeature::kVertex2},
        {TriangleFeature::kVertex2, TriangleFeature::kVertex0}};
    double best = std::numeric_limits<double>::infinity();
    Eigen::Vector3d out = a;
    for (int e = 0; e < 3; ++e) {
      double t;
      const Eigen::Vector3d q = ClosestOnSegment(p, *v[e], *v[(e + 1) % 3], &t);
      const double d2 = (p - q).squaredNorm();
      if (d2 < best) {
        best = d2;
        out = q;
        *f = t <= 0.0 ? ends[e][0] : (t >= 1.0 ? ends[e][1] : edges[e]);
      }
    }
    return out;
  }
  return ClosestOnProperTriangle(p, a, b, c, ab, ac, f);
}

TriangleMeshBvh::TriangleMeshBvh(TriangleMesh mesh) : mesh_(std::move(mesh)) {
  std::string error;
  FEELER_CHECK(mesh_.IsValid(&error)) << "TriangleMeshBvh: invalid mesh: " << error;
  const int n = static_cast<int>(mesh_.triangles.size());
  if (n == 0) return;
  order_.resize(n);
  std::vector<Eigen::Vector3d> centroids(n);
  for (int i = 0; i < n; ++i) {
    order_[i] = i;
    const Eigen::Vector3i& t = mesh_.triangles[i];
    centroids[i] =
        (mesh_.vertices[t[0]] + mesh_.vertices[t[1]] + mesh_.vertices[t[2]]) / 3.0;
  }
  nodes_.reserve(2 * (n / kLeafSize + 1));
  Build(0, n, &centroids);
  // Each entry's corners, its two edges from a (as ClosestPointOnTriangle
  // computes them) and whether it is degenerate (x of the sixth: 1).
  corners_.resize(kCornerStride * n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3i& t = mesh_.triangles[order_[i]];
    Eigen::Vector3d* e = &corners_[kCornerStride * i];
    for (int k = 0; k < 3; ++k) e[k] = mesh_.vertices[t[k]];
    e[3] = e[1] - e[0];
    e[4] = e[2] - e[0];
    e[5] = Eigen::Vector3d(IsDegenerate(e[3], e[4]) ? 1.0 : 0.0, 0.0, 0.0);
  }
}

int TriangleMeshBvh::Build(int begin, int end, std::vector<Eigen::Vector3d>* centroids) {
  const int index = static_cast<int>(nodes_.size());
  nodes_.emplace_back();
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  Eigen::Vector3d clo = lo, chi = hi;
  for (int i = begin; i < end; ++i) {
    const Eigen::Vector3i& t = mesh_.triangles[order_[i]];
    for (int k = 0; k < 3; ++k) {
      lo = lo.cwiseMin(mesh_.vertices[t[k]]);
      hi = hi.cwiseMax(mesh_.vertices[t[k]]);
    }
    clo = clo.cwiseMin((*centroids)[order_[i]]);
    chi = chi.cwiseMax((*centroids)[order_[i]]);
  }
  nodes_[index].lo = lo;
  nodes_[index].hi = hi;
  if (end - begin <= kLeafSize) {
    nodes_[index].begin = begin;
    nodes_[index].end = end;
    return index;
  }
  int axis = 0;
  (chi - clo).maxCoeff(&axis);
  const int mid = begin + (end - begin) / 2;
  std::nth_element(
      order_.begin() + begin, order_.begin() + mid, order_.begin() + end,
      [&](int x, int y) { return (*centroids)[x][axis] < (*centroids)[y][axis]; });
  const int left = Build(begin, mid, centroids);
  const int right = Build(mid, end, centroids);
  nodes_[index].left = left;
  nodes_[index].right = right;
  return index;
}

void TriangleMeshBvh::TestTriangle(int entry, const Eigen::Vector3d& p, Hit* best) const {
  // The same point as ClosestPointOnTriangle, without recomputing the
  // edges and the degeneracy test of every triangle at every query.
  const Eigen::Vector3d* e = &corners_[kCornerStride * entry];
  TriangleFeature feature;
  const Eigen::Vector3d q =
      e[5].x() != 0.0
          ? ClosestPointOnTriangle(p, e[0], e[1], e[2], &feature)
          : ClosestOnProperTriangle(p, e[0], e[1], e[2], e[3], e[4], &feature);
  const double d2 = (p - q).squaredNorm();
  if (d2 < best->squared_distance) {
    best->squared_distance = d2;
    best->point = q;
    best->triangle = order_[entry];
    best->feature = feature;
  }
}

TriangleMeshBvh::Hit TriangleMeshBvh::ClosestPoint(const Eigen::Vector3d& p) const {
  Hit best;
  best.squared_distance = std::numeric_limits<double>::infinity();
  if (nodes_.empty()) {
    best.squared_distance = 0.0;
    return best;
  }
  // Depth-first, nearer child first; a subtree is skipped when its box is
  // farther than the best triangle so far.
  int stack[2 * kMaxDepth];
  double stack_d2[2 * kMaxDepth];
  int top = 0;
  stack[top] = 0;
  stack_d2[top++] = BoxSquaredDistance(p, nodes_[0].lo, nodes_[0].hi);
  while (top > 0) {
    --top;
    if (stack_d2[top] > best.squared_distance) continue;
    const Node& node = nodes_[stack[top]];
    if (node.left < 0) {
      for (int i = node.begin; i < node.end; ++i) TestTriangle(i, p, &best);
      continue;
    }
    const double dl = BoxSquaredDistance(p, nodes_[node.left].lo, nodes_[node.left].hi);
    const double dr = BoxSquaredDistance(p, nodes_[node.right].lo, nodes_[node.right].hi);
    // Push the farther child first so that the nearer one is popped next.
    if (dl <= dr) {
      if (dr <= best.squared_distance) {
        stack[top] = node.right;
        stack_d2[top++] = dr;
      }
      if (dl <= best.squared_distance) {
        stack[top] = node.left;
        stack_d2[top++] = dl;
      }
    } else {
      if (dl <= best.squared_distance) {
        stack[top] = node.left;
        stack_d2[top++] = dl;
      }
      if (dr <= best.squared_distance) {
        stack[top] = node.right;
        stack_d2[top++] = dr;
      }
    }
  }
  return best;
}

TriangleMeshBvh::Hit TriangleMeshBvh::ClosestPointBruteForce(
    const Eigen::Vector3d& p) const {
  Hit best;
  best.squared_distance = std::numeric_limits<double>::infinity();
  if (order_.empty()) {
    best.squared_distance = 0.0;
    return best;
  }
  for (int i = 0; i < static_cast<int>(order_.size()); ++i) TestTriangle(i, p, &best);
  return best;
}

}  // namespace feeler::geometry
