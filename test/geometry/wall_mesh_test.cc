// Triangle closest points, the BVH against brute force, and the mesh wall.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "feeler/geometry/ply_io.h"
#include "feeler/geometry/triangle_mesh.h"
#include "feeler/geometry/wall.h"

namespace feeler::geometry {
namespace {

std::string ShippedMeshPath() {
  return std::string(FEELER_SOURCE_DIR) + "/data/walls/rough_quay_wall.ply";
}

Eigen::Vector3d Uniform(std::mt19937* rng, double lo, double hi) {
  std::uniform_real_distribution<double> u(lo, hi);
  return Eigen::Vector3d(u(*rng), u(*rng), u(*rng));
}

TEST(TriangleClosestPoint, IsNoFartherThanAnyPointOfTheTriangle) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d a = Uniform(&rng, -1, 1), b = Uniform(&rng, -1, 1),
                          c = Uniform(&rng, -1, 1), p = Uniform(&rng, -2, 2);
    TriangleFeature feature;
    const Eigen::Vector3d q = ClosestPointOnTriangle(p, a, b, c, &feature);
    const double d = (p - q).norm();
    // q is in the triangle: its barycentric coordinates are in [0, 1].
    Eigen::Matrix<double, 3, 2> m;
    m << b - a, c - a;
    const Eigen::Vector2d bc = m.colPivHouseholderQr().solve(q - a);
    EXPECT_GE(bc.minCoeff(), -1e-9);
    EXPECT_LE(bc.sum(), 1.0 + 1e-9);
    for (int k = 0; k < 2000; ++k) {
      double s = u(rng), t = u(rng);
      if (s + t > 1) s = 1 - s, t = 1 - t;
      EXPECT_LE(d, (p - (a + s * (b - a) + t * (c - a))).norm() + 1e-12);
    }
    if (feature == TriangleFeature::kVertex0) EXPECT_EQ(q, a);
    if (feature == TriangleFeature::kVertex1) EXPECT_EQ(q, b);
    if (feature == TriangleFeature::kVertex2) EXPECT_EQ(q, c);
    if (feature == TriangleFeature::kFace) {
      EXPECT_GT(bc.minCoeff(), -1e-12);
      // Inside the face, p − q is along the normal.
      EXPECT_LT((p - q).cross((b - a).cross(c - a)).norm(), 1e-9 * (1 + d));
    }
  }
}

TEST(TriangleClosestPoint, DegenerateTrianglesGiveTheClosestPointOfTheSegment) {
  const Eigen::Vector3d a(0, 0, 0), b(1, 0, 0), c(2, 0, 0);  // Collinear.
  const Eigen::Vector3d q = ClosestPointOnTriangle({0.5, 1, 0}, a, b, c);
  EXPECT_LT((q - Eigen::Vector3d(0.5, 0, 0)).norm(), 1e-15);
  EXPECT_TRUE(ClosestPointOnTriangle({3, 1, 0}, a, a, a).isApprox(a));
}

TEST(Bvh, ClosestPointEqualsBruteForceOnTheShippedMesh) {
  TriangleMesh mesh;
  std::string error;
  ASSERT_TRUE(ReadPly(ShippedMeshPath(), &mesh, &error)) << error;
  const TriangleMeshBvh bvh(mesh);
  std::mt19937 rng(22);
  std::uniform_real_distribution<double> x(-0.5, 0.5), y(-2.0, 2.0), z(-2.5, 0.5);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d p(x(rng), y(rng), z(rng));
    const TriangleMeshBvh::Hit fast = bvh.ClosestPoint(p);
    const TriangleMeshBvh::Hit slow = bvh.ClosestPointBruteForce(p);
    EXPECT_NEAR(std::sqrt(fast.squared_distance), std::sqrt(slow.squared_distance),
                1e-12);
    EXPECT_LT((fast.point - slow.point).norm(), 1e-12) << p.transpose();
  }
}

TEST(Bvh, ClosestPointEqualsBruteForceOnATriangleSoup) {
  std::mt19937 rng(23);
  TriangleMesh soup;
  for (int i = 0; i < 3000; ++i) {
    const Eigen::Vector3d centre = Uniform(&rng, -1, 1);
    const int base = static_cast<int>(soup.vertices.size());
    for (int k = 0; k < 3; ++k)
      soup.vertices.push_back(centre + Uniform(&rng, -0.05, 0.05));
    soup.triangles.emplace_back(base, base + 1, base + 2);
  }
  const TriangleMeshBvh bvh(soup);
  EXPECT_GT(bvh.num_nodes(), 1000);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d p = Uniform(&rng, -1.5, 1.5);
    const TriangleMeshBvh::Hit fast = bvh.ClosestPoint(p);
    const TriangleMeshBvh::Hit slow = bvh.ClosestPointBruteForce(p);
    EXPECT_NEAR(std::sqrt(fast.squared_distance), std::sqrt(slow.squared_distance),
                1e-12);
    EXPECT_LT((fast.point - slow.point).norm(), 1e-12);
    EXPECT_EQ(fast.triangle, slow.triangle);
  }
}

TEST(MeshWall, ShippedQuayWallFacesMinusXAndIsSignedByPseudoNormals) {
  TriangleMesh mesh;
  std::string error;
  ASSERT_TRUE(ReadPly(ShippedMeshPath(), &mesh, &error)) << error;
  EXPECT_EQ(mesh.vertices.size(), 5100u);
  EXPECT_EQ(mesh.triangles.size(), 9900u);
  Eigen::Vector3d lo = mesh.vertices[0], hi = mesh.vertices[0];
  for (const auto& v : mesh.vertices) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
  EXPECT_NEAR(hi.y() - lo.y(), 3.0, 1e-9);
  EXPECT_NEAR(hi.z() - lo.z(), 2.0, 1e-9);
  EXPECT_LT(hi.x() - lo.x(), 0.1);
  for (int i = 0; i < static_cast<int>(mesh.triangles.size()); ++i)
    ASSERT_LT(mesh.FaceNormal(i).x(), -0.5) << "triangle " << i;
  auto wall = MeshWall::Create(mesh, &error);
  ASSERT_TRUE(wall) << error;
  // In front of the face (x < −0.05) is water, behind it (x > 0.05) is solid.
  std::mt19937 rng(24);
  std::uniform_real_distribution<double> y(-1.4, 1.4), z(-1.9, -0.1), off(0.05, 0.3);
  for (int i = 0; i < 500; ++i) {
    const double o = off(rng);
    Eigen::Vector3d c, n;
    const double d_front = wall->SignedDistance({-o, y(rng), z(rng)}, &c, &n);
    EXPECT_GT(d_front, 0.0);
    EXPECT_LT(n.x(), 0.0);
    EXPECT_LT(wall->SignedDistance({o, y(rng), z(rng)}), 0.0);
  }
}

TEST(MeshWall, FinelyMeshedCylinderAgreesWithTheAnalyticWallIncludingInside) {
  WallConfig c;
  c.type = "cylinder";
  c.cylinder.center_m = Eigen::Vector2d(0.2, -0.1);
  c.cylinder.radius_m = 0.4;
  c.cylinder.z_min_m = -1;
  c.cylinder.z_max_m = 1;
  c.extent.tolerance_m = 2e-5;
  std::string error;
  auto analytic = MakeWall(c, "", &error);
  ASSERT_TRUE(analytic) << error;
  auto meshed = MeshWall::Create(analytic->ToMesh(), &error);
  ASSERT_TRUE(meshed) << error;
  std::mt19937 rng(25);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d p = Uniform(&rng, -1.0, 1.2);
    const double d = analytic->SignedDistance(p);
    Eigen::Vector3d n_a, n_m;
    analytic->SignedDistance(p, nullptr, &n_a);
    const double dm = meshed->SignedDistance(p, nullptr, &n_m);
    // The inscribed polygon is inside the circle by at most the tolerance.
    EXPECT_NEAR(dm, d, 2e-5 + 1e-12) << p.transpose();
    if (std::abs(d) > 0.01) EXPECT_LT((n_a - n_m).norm(), 0.01);
  }
}

TEST(MeshWall, InvalidMeshesAreRejectedWithAMessage) {
  std::string error;
  EXPECT_FALSE(MeshWall::Create(TriangleMesh(), &error));
  EXPECT_NE(error.find("no triangle"), std::string::npos) << error;
  TriangleMesh bad;
  bad.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  bad.triangles = {{0, 1, 3}};
  EXPECT_FALSE(MeshWall::Create(bad, &error));
  EXPECT_EQ(error, "invalid mesh: triangle 0: vertex index 3 out of range [0, 2]");
  bad.triangles = {{0, 1, 1}};  // Zero area only.
  EXPECT_FALSE(MeshWall::Create(bad, &error));
}

TEST(MeshWall, SegmentContactOnAMeshedPlaneMatchesThePlane) {
  WallConfig c;  // Default: plane x = 0 facing −x.
  std::string error;
  auto plane = MakeWall(c, "", &error);
  ASSERT_TRUE(plane) << error;
  auto meshed = MeshWall::Create(plane->ToMesh(), &error);
  ASSERT_TRUE(meshed) << error;
  std::mt19937 rng(26);
  std::uniform_real_distribution<double> x(-0.6, 0.1), yz(-1.0, 0.0);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d a(x(rng), yz(rng), yz(rng) - 0.5),
        b(x(rng), yz(rng), yz(rng) - 0.5);
    double t1 = -1, t2 = -1;
    const bool h1 = plane->FirstContactAlongSegment(a, b, 0.004, &t1);
    const bool h2 = meshed->FirstContactAlongSegment(a, b, 0.004, &t2);
    ASSERT_EQ(h1, h2) << a.transpose() << " -> " << b.transpose();
    if (h1) EXPECT_NEAR(t1, t2, 1e-9);
  }
}

}  // namespace
}  // namespace feeler::geometry
