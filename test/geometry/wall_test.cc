// Analytic walls against closed forms, and generic properties of every type.
#include "feeler/geometry/wall.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

namespace feeler::geometry {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::unique_ptr<Wall> Make(const WallConfig& c) {
  std::string error;
  std::unique_ptr<Wall> w = MakeWall(c, "", &error);
  EXPECT_TRUE(w) << error;
  return w;
}

Eigen::Vector3d RandomPoint(std::mt19937* rng, const Eigen::Vector3d& lo,
                            const Eigen::Vector3d& hi) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  return Eigen::Vector3d(lo.x() + (hi.x() - lo.x()) * u(*rng),
                         lo.y() + (hi.y() - lo.y()) * u(*rng),
                         lo.z() + (hi.z() - lo.z()) * u(*rng));
}

// Properties every wall must have at a query point p: |p − closest| = |d|, the
// closest point is on the surface, the normal is a unit vector equal to the
// numerical gradient where the distance is smooth.
void ExpectConsistentAt(const Wall& wall, const Eigen::Vector3d& p) {
  Eigen::Vector3d c, n;
  const double d = wall.SignedDistance(p, &c, &n);
  ASSERT_TRUE(std::isfinite(d));
  EXPECT_NEAR((p - c).norm(), std::abs(d), 1e-12) << p.transpose();
  EXPECT_NEAR(wall.SignedDistance(c), 0.0, 1e-9) << p.transpose();
  EXPECT_NEAR(n.norm(), 1.0, 1e-12);
  const double h = 1e-6;
  Eigen::Vector3d grad;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e[k] = h;
    grad[k] = (wall.SignedDistance(p + e) - wall.SignedDistance(p - e)) / (2 * h);
  }
  if (std::abs(grad.norm() - 1.0) < 1e-4)  // Not on a ridge of the distance.
    EXPECT_LT((grad - n).norm(), 1e-4) << p.transpose() << " grad " << grad.transpose();
}

TEST(PlaneWall, SignedDistanceClosestPointAndNormalAreExact) {
  WallConfig c;
  c.type = "plane";
  c.plane.point_m = Eigen::Vector3d(1.0, 0.5, -1.0);
  c.plane.normal = Eigen::Vector3d(-2.0, 1.0, 0.5);  // Not unit: normalised on use.
  auto wall = Make(c);
  const Eigen::Vector3d n = c.plane.normal.normalized();
  std::mt19937 rng(1);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d p = RandomPoint(&rng, {-3, -3, -3}, {3, 3, 3});
    Eigen::Vector3d closest, normal;
    const double d = wall->SignedDistance(p, &closest, &normal);
    const double expected = n.dot(p - c.plane.point_m);
    EXPECT_NEAR(d, expected, 1e-12);
    EXPECT_LT((closest - (p - expected * n)).norm(), 1e-12);
    EXPECT_LT((normal - n).norm(), 1e-15);
  }
}

TEST(CylinderWall, DistanceIsRadialDistanceMinusRadiusInsideTheHeightRange) {
  WallConfig c;
  c.type = "cylinder";
  c.cylinder.center_m = Eigen::Vector2d(1.0, -0.5);
  c.cylinder.radius_m = 0.3;
  c.cylinder.z_min_m = -2.0;
  c.cylinder.z_max_m = 0.0;
  auto wall = Make(c);
  std::mt19937 rng(2);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d p = RandomPoint(&rng, {-0.5, -2, -1.9}, {2.5, 1, -0.1});
    const Eigen::Vector2d r = p.head<2>() - c.cylinder.center_m;
    const double radial = r.norm() - 0.3;
    const double cap = std::max(-2.0 - p.z(), p.z() - 0.0);
    Eigen::Vector3d closest, normal;
    const double d = wall->SignedDistance(p, &closest, &normal);
    // Outside radially: |p − c| − R; inside: the nearer of side and caps.
    EXPECT_NEAR(d, radial > 0 ? radial : std::max(radial, cap), 1e-12);
    if (radial > 0) {
      EXPECT_LT((normal.head<2>() - r.normalized()).norm(), 1e-12);
      EXPECT_NEAR(normal.z(), 0.0, 1e-15);
      EXPECT_NEAR((closest.head<2>() - c.cylinder.center_m).norm(), 0.3, 1e-12);
    }
    ExpectConsistentAt(*wall, p);
  }
  // Above the top and off the axis: the distance to the rim circle.
  const Eigen::Vector3d above(1.0 + 0.7, -0.5, 0.4);
  EXPECT_NEAR(wall->SignedDistance(above), std::hypot(0.4, 0.4), 1e-12);
  // Above the top over the cap: straight down.
  Eigen::Vector3d closest, normal;
  EXPECT_NEAR(wall->SignedDistance({1.1, -0.5, 0.25}, &closest, &normal), 0.25, 1e-12);
  EXPECT_LT((normal - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
}

// Plane distances d1, d2 of the two walls of a 90° corner at the origin.
TEST(CornerWall, InnerCornerIsMinOfPlanesInWaterAndVertexDistanceInSolid) {
  WallConfig c;
  c.type = "corner";
  c.corner.vertex_m = Eigen::Vector2d(1.0, 1.0);
  c.corner.heading_1_rad = kPi;       // Wall 1 along −x, facing −y.
  c.corner.heading_2_rad = -kPi / 2;  // Wall 2 along −y, facing −x.
  auto wall = Make(c);
  std::mt19937 rng(3);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d p = RandomPoint(&rng, {-1, -1, -2}, {3, 3, 0});
    const double d1 = 1.0 - p.y(), d2 = 1.0 - p.x();
    const double expected = (d1 > 0 && d2 > 0)
                                ? std::min(d1, d2)
                                : -std::hypot(std::min(d1, 0.0), std::min(d2, 0.0));
    EXPECT_NEAR(wall->SignedDistance(p), expected, 1e-12) << p.transpose();
    ExpectConsistentAt(*wall, p);
  }
}

TEST(CornerWall, OuterCornerIsMaxOfPlanesInSolidAndVertexDistanceInWater) {
  WallConfig c;
  c.type = "corner";
  c.corner.vertex_m = Eigen::Vector2d(1.0, 0.0);
  c.corner.heading_1_rad = kPi / 2;  // Wall 1 along +y, facing −x.
  c.corner.heading_2_rad = 0.0;      // Wall 2 along +x, facing −y.
  auto wall = Make(c);
  std::mt19937 rng(4);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d p = RandomPoint(&rng, {-1, -2, -2}, {3, 2, 0});
    const double d1 = 1.0 - p.x(), d2 = -p.y();
    const double expected = (d1 < 0 && d2 < 0)
                                ? std::max(d1, d2)
                                : std::hypot(std::max(d1, 0.0), std::max(d2, 0.0));
    EXPECT_NEAR(wall->SignedDistance(p), expected, 1e-12) << p.transpose();
    ExpectConsistentAt(*wall, p);
  }
}

TEST(PolylineWall, LShapedPathEqualsTheInnerCornerWithinItsHeight) {
  WallConfig poly;
  poly.type = "polyline";
  poly.polyline.vertices_m.resize(3, 2);
  poly.polyline.vertices_m << 1.0, -1.0, 1.0, 1.0, -1.0, 1.0;  // Water on the left.
  poly.polyline.z_min_m = -2.0;
  poly.polyline.z_max_m = 0.0;
  WallConfig corner;
  corner.type = "corner";
  corner.corner.vertex_m = Eigen::Vector2d(1.0, 1.0);
  corner.corner.heading_1_rad = kPi;
  corner.corner.heading_2_rad = -kPi / 2;
  auto a = Make(poly), b = Make(corner);
  std::mt19937 rng(5);
  for (int i = 0; i < 1000; ++i) {
    // Well inside the height range, so the caps are farther than the side.
    const Eigen::Vector3d p = RandomPoint(&rng, {-0.5, -0.5, -1.3}, {1.5, 1.5, -0.7});
    EXPECT_NEAR(a->SignedDistance(p), b->SignedDistance(p), 1e-12) << p.transpose();
    ExpectConsistentAt(*a, p);
  }
  // Above the top: over the water the distance is to the top edge, over the
  // solid it is straight down to the top face.
  EXPECT_NEAR(a->SignedDistance({0.0, 0.0, 0.3}), std::hypot(1.0, 0.3), 1e-12);
  Eigen::Vector3d closest;
  EXPECT_NEAR(a->SignedDistance({2.0, 2.0, 0.3}, &closest), 0.3, 1e-12);
  EXPECT_LT((closest - Eigen::Vector3d(2.0, 2.0, 0.0)).norm(), 1e-12);
  EXPECT_NEAR(a->SignedDistance({2.0, 2.0, -1.0}), -1.0, 1e-12);  // Inside: nearest cap.
}

TEST(PolylineWall, ZigZagPathHasConsistentSignAndGradient) {
  WallConfig c;
  c.type = "polyline";
  c.polyline.vertices_m.resize(5, 2);
  c.polyline.vertices_m << 0.0, -2.0, 0.3, -1.0, 0.0, 0.0, 0.4, 0.5, 0.2, 2.0;
  auto wall = Make(c);
  std::mt19937 rng(6);
  for (int i = 0; i < 1000; ++i)
    ExpectConsistentAt(*wall, RandomPoint(&rng, {-1, -2.5, -1.5}, {1.5, 2.5, -0.5}));
  EXPECT_GT(wall->SignedDistance({-0.5, 0.0, -1.0}), 0.0);  // Left of the path: water.
  EXPECT_LT(wall->SignedDistance({0.5, 0.0, -1.0}), 0.0);
}

// Reference: minimise (σ − s)² + (f(σ) − h)² over a fine grid, then refine.
double CorrugatedReference(double s, double h, double a, double k) {
  auto g = [&](double x) { return std::hypot(x - s, a * std::sin(k * x) - h); };
  double best = s, gbest = g(s);
  for (double x = s - 1.0; x <= s + 1.0; x += 1e-4) {
    if (g(x) < gbest) gbest = g(x), best = x;
  }
  double lo = best - 2e-4, hi = best + 2e-4;
  for (int it = 0; it < 200; ++it) {  // Golden section.
    const double m1 = hi - 0.618033988749895 * (hi - lo);
    const double m2 = lo + 0.618033988749895 * (hi - lo);
    (g(m1) < g(m2) ? hi : lo) = (g(m1) < g(m2) ? m2 : m1);
  }
  const double d = g(0.5 * (lo + hi));
  return h >= a * std::sin(k * s) ? d : -d;
}

TEST(CorrugatedWall, DistanceMatchesBruteForceMinimisationOfTheProfile) {
  WallConfig c;
  c.type = "corrugated";
  c.corrugated.point_m = Eigen::Vector3d(1.0, 0.0, 0.0);
  c.corrugated.normal = Eigen::Vector3d(-1.0, 0.0, 0.0);
  c.corrugated.along = Eigen::Vector3d(0.0, 1.0, 0.0);
  c.corrugated.amplitude_m = 0.03;
  c.corrugated.wavelength_m = 0.25;
  auto wall = Make(c);
  const double k = 2 * kPi / 0.25;
  std::mt19937 rng(7);
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d p = RandomPoint(&rng, {0.6, -1, -2}, {1.1, 1, 0});
    // Local coordinates: s along +y, h along −x from x = 1.
    const double expected = CorrugatedReference(p.y(), 1.0 - p.x(), 0.03, k);
    EXPECT_NEAR(wall->SignedDistance(p), expected, 1e-9) << p.transpose();
    ExpectConsistentAt(*wall, p);
  }
}

TEST(StepWall, DistanceMatchesTheTwoLevelProfileForBothStepSigns) {
  for (const double height : {0.05, -0.08}) {
    WallConfig c;
    c.type = "step";
    c.step.point_m = Eigen::Vector3d(1.0, 0.0, 0.0);
    c.step.normal = Eigen::Vector3d(-1.0, 0.0, 0.0);
    c.step.along = Eigen::Vector3d(0.0, 1.0, 0.0);
    c.step.step_at_m = 0.5;
    c.step.height_m = height;
    auto wall = Make(c);
    // Profile in (s, h) = (y, 1 − x): three pieces (rays as long segments).
    const Eigen::Vector2d v[4] = {
        {-100.0, 0.0}, {0.5, 0.0}, {0.5, height}, {100.0, height}};
    std::mt19937 rng(8);
    for (int i = 0; i < 1000; ++i) {
      const Eigen::Vector3d p = RandomPoint(&rng, {0.7, -0.5, -2}, {1.2, 1.5, 0});
      const Eigen::Vector2d q(p.y(), 1.0 - p.x());
      double best = 1e9;
      for (int j = 0; j < 3; ++j) {
        const Eigen::Vector2d e = v[j + 1] - v[j];
        const double t = std::clamp((q - v[j]).dot(e) / e.squaredNorm(), 0.0, 1.0);
        best = std::min(best, (q - v[j] - t * e).norm());
      }
      const bool solid = q.y() < (q.x() >= 0.5 ? height : 0.0);
      EXPECT_NEAR(wall->SignedDistance(p), solid ? -best : best, 1e-12)
          << "height " << height << " p " << p.transpose();
      ExpectConsistentAt(*wall, p);
    }
  }
}

// The mesh of each analytic wall: faces point into the water, and a MeshWall
// over it agrees with the analytic distance within the mesh tolerance.
void ExpectMeshMatches(const WallConfig& c, const Eigen::Vector3d& lo,
                       const Eigen::Vector3d& hi) {
  auto wall = Make(c);
  ASSERT_TRUE(wall);
  const TriangleMesh mesh = wall->ToMesh();
  ASSERT_GT(mesh.triangles.size(), 0u);
  std::string error;
  ASSERT_TRUE(mesh.IsValid(&error)) << error;
  for (size_t i = 0; i < mesh.triangles.size(); i += 7) {
    const Eigen::Vector3i& t = mesh.triangles[i];
    const Eigen::Vector3d centroid =
        (mesh.vertices[t[0]] + mesh.vertices[t[1]] + mesh.vertices[t[2]]) / 3.0;
    Eigen::Vector3d n;
    wall->SignedDistance(centroid, nullptr, &n);
    EXPECT_GT(mesh.FaceNormal(static_cast<int>(i)).dot(n), 0.9)
        << c.type << " face " << i;
  }
  auto mesh_wall = MeshWall::Create(mesh, &error);
  ASSERT_TRUE(mesh_wall) << error;
  std::mt19937 rng(9);
  const double tol = c.extent.tolerance_m;
  int checked = 0;
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d p = RandomPoint(&rng, lo, hi);
    const double d = wall->SignedDistance(p);
    if (std::abs(d) < 2 * tol) continue;  // Sign is ambiguous within the chord error.
    EXPECT_NEAR(mesh_wall->SignedDistance(p), d, tol + 1e-9)
        << c.type << " " << p.transpose();
    ++checked;
  }
  EXPECT_GT(checked, 1000);
}

TEST(WallMesh, EveryAnalyticTypeIsMeshedWithinTolerance) {
  WallConfig plane;
  plane.type = "plane";
  plane.plane.point_m = Eigen::Vector3d(1, 0, -1);
  ExpectMeshMatches(plane, {0.5, -1.0, -1.8}, {1.3, 1.0, -0.2});

  WallConfig cyl;
  cyl.type = "cylinder";
  cyl.cylinder.center_m = Eigen::Vector2d(1.0, 0.0);
  cyl.cylinder.radius_m = 0.3;
  cyl.cylinder.z_min_m = -2;
  cyl.cylinder.z_max_m = 0;
  ExpectMeshMatches(cyl, {0.4, -0.6, -2.5}, {1.6, 0.6, 0.5});  // Closed: caps too.

  WallConfig corner;
  corner.type = "corner";
  corner.corner.vertex_m = Eigen::Vector2d(1, 0);
  corner.corner.heading_1_rad = kPi / 2;
  corner.corner.heading_2_rad = 0.0;
  ExpectMeshMatches(corner, {0.5, -0.5, -1.5}, {1.5, 0.5, -0.5});

  WallConfig poly;
  poly.type = "polyline";
  poly.polyline.vertices_m.resize(4, 2);
  poly.polyline.vertices_m << 1.0, -2.0, 1.0, 0.0, 1.5, 1.0, 1.5, 2.0;
  poly.polyline.z_min_m = -2.0;
  poly.polyline.z_max_m = 0.0;
  ExpectMeshMatches(poly, {0.6, -1.0, -1.5}, {1.4, 1.2, -0.5});  // Side only: no caps.

  WallConfig corr;
  corr.type = "corrugated";
  corr.corrugated.point_m = Eigen::Vector3d(1, 0, 0);
  ExpectMeshMatches(corr, {0.8, -1.0, -1.5}, {1.1, 1.0, -0.5});

  WallConfig step;
  step.type = "step";
  step.step.point_m = Eigen::Vector3d(1, 0, 0);
  step.step.step_at_m = 0.2;
  ExpectMeshMatches(step, {0.7, -1.0, -1.5}, {1.2, 1.0, -0.5});
}

TEST(WallContact, PlaneSegmentContactIsTheAnalyticIntersection) {
  WallConfig c;
  c.type = "plane";
  c.plane.point_m = Eigen::Vector3d(1, 0, 0);
  c.plane.normal = Eigen::Vector3d(-1, 0.2, 0.1);
  auto wall = Make(c);
  const Eigen::Vector3d n = c.plane.normal.normalized();
  std::mt19937 rng(10);
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector3d a = RandomPoint(&rng, {-1, -1, -1}, {2, 1, 1});
    const Eigen::Vector3d b = RandomPoint(&rng, {-1, -1, -1}, {2, 1, 1});
    const double clearance = 0.004;
    const double da = n.dot(a - c.plane.point_m) - clearance;
    const double db = n.dot(b - c.plane.point_m) - clearance;
    double t = -1;
    const bool hit = wall->FirstContactAlongSegment(a, b, clearance, &t);
    EXPECT_EQ(hit, da <= 0 || db <= 0);
    if (!hit) continue;
    EXPECT_NEAR(t, da <= 0 ? 0.0 : da / (da - db), 1e-12);
  }
}

TEST(WallContact, CylinderSegmentContactIsTheAnalyticIntersection) {
  WallConfig c;
  c.type = "cylinder";
  c.cylinder.center_m = Eigen::Vector2d(1.0, 0.0);
  c.cylinder.radius_m = 0.25;
  c.cylinder.z_min_m = -2;
  c.cylinder.z_max_m = 0;
  auto wall = Make(c);
  const double clearance = 0.004, rc = 0.254;
  std::mt19937 rng(11);
  int hits = 0;
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector3d a = RandomPoint(&rng, {0, -1, -1.5}, {2, 1, -0.5});
    const Eigen::Vector3d b = RandomPoint(&rng, {0, -1, -1.5}, {2, 1, -0.5});
    // |f + t e|² = rc², smallest root in [0, 1].
    const Eigen::Vector2d f = a.head<2>() - c.cylinder.center_m, e = (b - a).head<2>();
    const double qa = e.squaredNorm(), qb = 2 * f.dot(e), qc = f.squaredNorm() - rc * rc;
    const double disc = qb * qb - 4 * qa * qc;
    double expected = -1;
    if (qc <= 0) {
      expected = 0;
    } else if (disc >= 0) {
      const double t0 = (-qb - std::sqrt(disc)) / (2 * qa);
      if (t0 >= 0 && t0 <= 1) expected = t0;
    }
    double t = -1;
    const bool hit = wall->FirstContactAlongSegment(a, b, clearance, &t);
    ASSERT_EQ(hit, expected >= 0) << a.transpose() << " -> " << b.transpose();
    if (hit) {
      EXPECT_NEAR(t, expected, 1e-9);
      ++hits;
    }
  }
  EXPECT_GT(hits, 50);
  // Coming down onto the top cap (the generic sphere tracing): first contact
  // where z = clearance.
  double t = -1;
  ASSERT_TRUE(
      wall->FirstContactAlongSegment({1.05, 0.0, 1.0}, {1.05, 0.0, -1.0}, clearance, &t));
  EXPECT_NEAR(t, (1.0 - clearance) / 2.0, 1e-9);
}

TEST(WallContact, GenericSphereTracingFindsTheFirstCrossingOnACorrugatedWall) {
  WallConfig c;
  c.type = "corrugated";
  c.corrugated.point_m = Eigen::Vector3d(1, 0, 0);
  c.corrugated.amplitude_m = 0.03;
  c.corrugated.wavelength_m = 0.2;
  auto wall = Make(c);
  std::mt19937 rng(12);
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector3d a = RandomPoint(&rng, {0.5, -1, -1}, {0.9, 1, -0.5});
    const Eigen::Vector3d b = RandomPoint(&rng, {0.9, -1, -1}, {1.1, 1, -0.5});
    const double clearance = 0.01;
    double t = -1;
    const bool hit = wall->FirstContactAlongSegment(a, b, clearance, &t);
    // Scan reference: the first of 4000 samples inside the clearance.
    double first = -1;
    for (int k = 0; k <= 4000; ++k) {
      const double s = k / 4000.0;
      if (wall->SignedDistance(a + s * (b - a)) <= clearance) {
        first = s;
        break;
      }
    }
    ASSERT_EQ(hit, first >= 0);
    if (!hit) continue;
    EXPECT_LE(t, first + 1e-12);
    EXPECT_GT(t, first - 1.0 / 4000 - 1e-9);
    EXPECT_NEAR(wall->SignedDistance(a + t * (b - a)), clearance, 1e-9);
  }
}

TEST(WallContact, NonFiniteInputGivesNoContactAndNaNDistance) {
  auto wall = Make(WallConfig());
  const double nan = std::nan("");
  double t = 0.5;
  EXPECT_FALSE(wall->FirstContactAlongSegment({nan, 0, 0}, {1, 0, 0}, 0.0, &t));
  EXPECT_EQ(t, 0.5);
  EXPECT_TRUE(std::isnan(wall->SignedDistance({0, nan, 0})));
}

}  // namespace
}  // namespace feeler::geometry
