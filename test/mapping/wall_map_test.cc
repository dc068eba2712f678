// The wall map on synthetic contacts and on a simulated pool wall.
#include "feeler/mapping/wall_map.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>

#include "common/temp_dir.h"
#include "feeler/evaluation/map_metrics.h"
#include "feeler/geometry/ply_io.h"
#include "sim_contacts.h"

namespace feeler::mapping {
namespace {

using evaluation::EvaluateMap;
using evaluation::MapMetrics;
using evaluation::MetricsOptions;

contact::ContactPoint MakeContact(const Eigen::Vector3d& p, const Eigen::Matrix3d& cov) {
  contact::ContactPoint c;
  c.p_WC = p;
  c.cov_W = cov;
  c.p_WT = p + Eigen::Vector3d(-0.004, 0, 0);  // Water on −x.
  return c;
}

TEST(MapOptions, RejectsOutOfRangeFields) {
  std::string error;
  EXPECT_TRUE(MapOptions().IsValid(&error)) << error;
  MapOptions o;
  o.fusion_voxel_m = 0.0;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("fusion_voxel_m"), std::string::npos) << error;
  o = MapOptions();
  o.octree_resolution_m = NAN;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("octree_resolution_m"), std::string::npos) << error;
  o = MapOptions();
  o.free_stop_m = -1.0;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("free_stop_m"), std::string::npos) << error;
}

TEST(WallMapDeathTest, InvalidOptionsAbort) {
  MapOptions o;
  o.surface_max_edge_m = -1.0;
  EXPECT_DEATH(WallMap m(o), "surface_max_edge_m");
}

TEST(WallMap, RepeatedTouchesFuseToOnePointWithCovarianceOverN) {
  WallMap map;
  const Eigen::Matrix3d cov = testing::SyntheticContactCovariance();
  const Eigen::Vector3d p(1.0012, 0.2021, -0.5013);  // Inside one 5 mm voxel.
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(map.AddContact(MakeContact(p, cov)));
  const auto points = map.FusedPoints();
  ASSERT_EQ(points.size(), 1u);
  EXPECT_EQ(points[0].count, 10);
  // Information form: Σ_fused = (10 Σ⁻¹)⁻¹ = Σ / 10, to rounding.
  EXPECT_LT((points[0].cov_W - cov / 10.0).norm(), 1e-12 * cov.norm());
  EXPECT_LT((points[0].p_W - p).norm(), 1e-12);
}

TEST(WallMap, FusionWeighsByInformation) {
  WallMap map;
  // Two touches in one voxel: a precise one and one 3× less certain along x.
  const Eigen::Matrix3d cov1 = Eigen::Vector3d(1e-6, 1e-6, 1e-6).asDiagonal();
  const Eigen::Matrix3d cov2 = Eigen::Vector3d(9e-6, 1e-6, 4e-6).asDiagonal();
  const Eigen::Vector3d p1(1.001, 0.001, 0.001), p2(1.004, 0.003, 0.004);
  ASSERT_TRUE(map.AddContact(MakeContact(p1, cov1)));
  ASSERT_TRUE(map.AddContact(MakeContact(p2, cov2)));
  const auto points = map.FusedPoints();
  ASSERT_EQ(points.size(), 1u);
  const Eigen::Matrix3d info = cov1.inverse() + cov2.inverse();
  const Eigen::Vector3d expected =
      info.inverse() * (cov1.inverse() * p1 + cov2.inverse() * p2);
  EXPECT_LT((points[0].p_W - expected).norm(), 1e-12);
  EXPECT_LT((points[0].cov_W - info.inverse()).norm(), 1e-15);
  // x: weights 1 and 1/9 -> 0.9 p1 + 0.1 p2.
  EXPECT_NEAR(points[0].p_W.x(), 0.9 * 1.001 + 0.1 * 1.004, 1e-12);
}

TEST(WallMap, RefusesBadContactsAndSamples) {
  WallMap map;
  const Eigen::Matrix3d cov = Eigen::Matrix3d::Identity() * 1e-6;
  EXPECT_FALSE(map.AddContact(MakeContact(Eigen::Vector3d(NAN, 0, 0), cov)));
  EXPECT_FALSE(
      map.AddContact(MakeContact(Eigen::Vector3d::Zero(), Eigen::Matrix3d::Zero())));
  Eigen::Matrix3d indefinite = cov;
  indefinite(2, 2) = -1e-6;
  EXPECT_FALSE(map.AddContact(MakeContact(Eigen::Vector3d::Zero(), indefinite)));
  Eigen::Matrix3d asymmetric = cov;
  asymmetric(0, 1) = 5e-7;
  EXPECT_FALSE(map.AddContact(MakeContact(Eigen::Vector3d::Zero(), asymmetric)));
  EXPECT_FALSE(
      map.AddContact(MakeContact(Eigen::Vector3d::Zero(), cov * 1e4)));  // σ 0.1 m.
  contact::RodSample s;
  s.p_WA = Eigen::Vector3d(0, 0, 0);
  s.p_W_mid = Eigen::Vector3d(0.25, 0, 0);
  s.p_WT = Eigen::Vector3d(0.5, 0, 0);
  s.pose_valid = false;
  EXPECT_FALSE(map.AddRodSample(s));
  s.pose_valid = true;
  s.p_W_mid.y() = INFINITY;
  EXPECT_FALSE(map.AddRodSample(s));
  const MapSummary summary = map.Summary();
  EXPECT_EQ(summary.contacts_rejected, 5);
  EXPECT_EQ(summary.contacts_added, 0);
  EXPECT_EQ(summary.rod_samples_skipped, 2);
  EXPECT_EQ(summary.free_leaves + summary.occupied_leaves, 0);
}

TEST(WallMap, RodSampleCarvesFreeSpaceShortOfTheTip) {
  MapOptions o;
  o.free_stop_m = 0.03;
  WallMap map(o);
  contact::RodSample s;
  s.p_WA = Eigen::Vector3d(0.0, 0.0, 0.0);
  s.p_W_mid = Eigen::Vector3d(0.2, 0.0, 0.0);
  s.p_WT = Eigen::Vector3d(0.5, 0.0, 0.0);
  s.tip_radius_m = 0.004;
  ASSERT_TRUE(map.AddRodSample(s));
  EXPECT_EQ(map.Occupancy(Eigen::Vector3d(0.105, 0.001, 0.001)), 0);
  EXPECT_EQ(map.Occupancy(Eigen::Vector3d(0.455, 0.001, 0.001)), 0);
  // Within free_stop_m of the tip centre nothing is known.
  EXPECT_EQ(map.Occupancy(Eigen::Vector3d(0.485, 0.001, 0.001)), -1);
  EXPECT_EQ(map.Occupancy(Eigen::Vector3d(0.505, 0.001, 0.001)), -1);
  // A contact is occupied and later rays do not clear it.
  ASSERT_TRUE(map.AddContact(MakeContact(Eigen::Vector3d(0.305, 0.001, 0.001),
                                         Eigen::Matrix3d::Identity() * 1e-6)));
  for (int i = 0; i < 20; ++i) map.AddRodSample(s);
  EXPECT_EQ(map.Occupancy(Eigen::Vector3d(0.305, 0.001, 0.001)), 1);
}

TEST(WallMap, EmptyMapBuildsWritesAndEvaluates) {
  WallMap map;
  std::string error;
  ASSERT_TRUE(map.BuildSurface(&error)) << error;
  EXPECT_TRUE(map.surface().triangles.empty());
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("feeler_map_empty_" + std::to_string(::getpid())))
                              .string();
  ASSERT_TRUE(map.Write(dir, &error)) << error;
  EXPECT_TRUE(std::filesystem::exists(dir + "/map.pcd"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/surface.ply"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/map.bt"));
  std::filesystem::remove_all(dir);
}

TEST(EvaluateMap, UnreadablePlyIsAClearError) {
  WallMap map;
  MapMetrics m;
  std::string error;
  EXPECT_FALSE(EvaluateMap(map, "/nonexistent/wall.ply", MetricsOptions(), &m, &error));
  EXPECT_NE(error.find("/nonexistent/wall.ply"), std::string::npos) << error;
}

// Noisy touches (σ 0.5 mm along the normal) on two 4 × 4 cm patches of the
// wall x = 1, 6 cm apart, every 2.5 mm.
WallMap TwoPatchMap() {
  WallMap map;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, 0.5e-3);
  const Eigen::Matrix3d cov = Eigen::Vector3d(0.25e-6, 0.25e-6, 0.25e-6).asDiagonal();
  for (const double y0 : {0.0, 0.1})
    for (int i = 0; i < 16; ++i)
      for (int j = 0; j < 16; ++j) {
        const Eigen::Vector3d p(1.0 + noise(rng), y0 + 0.0025 * i + 0.001,
                                -0.5 + 0.0025 * j);
        EXPECT_TRUE(map.AddContact(MakeContact(p, cov)));
      }
  return map;
}

// The patches' contact points without their noise: the touched wall of the
// evaluation tests below.
std::vector<Eigen::Vector3d> TwoPatchPoints() {
  std::vector<Eigen::Vector3d> points;
  for (const double y0 : {0.0, 0.1})
    for (int i = 0; i < 16; ++i)
      for (int j = 0; j < 16; ++j)
        points.emplace_back(1.0, y0 + 0.0025 * i + 0.001, -0.5 + 0.0025 * j);
  return points;
}

// The tip sweeps along y (−0.02…0.16 m, 1 mm steps) at z = −0.48 + tip_dz(y),
// 2 mm short of the wall x = 1, across the two patches and the 6 cm gap
// between them; then the surface is built.
template <typename TipDz>
void SweepShortOfTheWall(WallMap* map, TipDz tip_dz) {
  for (double y = -0.02; y <= 0.16; y += 0.001) {
    contact::RodSample s;
    s.p_WA = Eigen::Vector3d(0.5, y, -0.48);
    s.p_W_mid = Eigen::Vector3d(0.75, y, -0.48);
    s.p_WT = Eigen::Vector3d(1.0 - 0.004 - 0.002, y, -0.48 + tip_dz(y));
    s.tip_radius_m = 0.004;
    ASSERT_TRUE(map->AddRodSample(s));
  }
  std::string error;
  ASSERT_TRUE(map->BuildSurface(&error)) << error;
}

// The wall x = 1 (normal −x toward the water), 0.5 × 0.4 m, written to
// DIR/wall.ply.
geometry::TriangleMesh WriteFlatWall(const feeler::testing::TempDir& dir) {
  geometry::TriangleMesh wall;
  wall.vertices = {{1, -0.2, -0.7}, {1, 0.3, -0.7}, {1, 0.3, -0.3}, {1, -0.2, -0.3}};
  wall.triangles = {{0, 2, 1}, {0, 3, 2}};
  std::string error;
  EXPECT_TRUE(geometry::WritePly(dir / "wall.ply", wall, &error)) << error;
  return wall;
}

// The tip sweeps along y at z = −0.48, 2 mm short of the wall x = 1 (a near
// miss over the whole sweep), across the two patches and the 6 cm gap between
// them. The swept region holds the gap, which nothing touched; completeness
// counts only the touched wall.
TEST(EvaluateMap, CompletenessCountsTheTouchedWallNotNearMisses) {
  WallMap map = TwoPatchMap();
  SweepShortOfTheWall(&map, [](double) { return 0.0; });
  if (::testing::Test::HasFatalFailure()) return;
  feeler::testing::TempDir dir("touched");
  WriteFlatWall(dir);
  std::string error;

  const std::vector<Eigen::Vector3d> on_patches = TwoPatchPoints();
  std::vector<Eigen::Vector3d> with_gap = on_patches;
  for (double y = 0.06; y <= 0.08; y += 0.002) with_gap.emplace_back(1.0, y, -0.48);

  MapMetrics m;
  ASSERT_TRUE(
      EvaluateMap(map, dir / "wall.ply", on_patches, MetricsOptions(), &m, &error))
      << error;
  // The wall within 9 mm (tip radius + reach) of tip centres 6 mm away: a band
  // 2 × 6.7 mm high over y −26.7…166.7 mm (19.3 cm). The cloud covers it within
  // 1 cm of the patches, y −9…48.5 and 91…148.5 mm (11.5 cm): 0.60 of the
  // band, a little more with the surface's rim; ±0.04 is the sampling (one
  // sample per 4 mm², ≈ 650 samples) and the surface's extent.
  EXPECT_NEAR(m.swept_completeness, 0.61, 0.04);
  EXPECT_GT(m.touched_area_m2, 2 * 0.04 * 0.04);  // The two patches and their 5 mm rims.
  EXPECT_NEAR(m.completeness, 1.0, 1e-9);         // Every touched point is a contact.

  // A touched strip in the gap (y 0.06–0.08, ±5 mm: ≈ 3 cm², all beyond the
  // patches' 1 cm coverage) that the map lacks, against ≈ 53 cm² of touched
  // wall (the patches with their 5 mm rims): completeness ≈ 0.94.
  ASSERT_TRUE(EvaluateMap(map, dir / "wall.ply", with_gap, MetricsOptions(), &m, &error))
      << error;
  EXPECT_LT(m.completeness, 0.99);
  EXPECT_GT(m.completeness, 0.90);
}

// The swept and touched areas and the cloud's completeness are counts of wall
// samples: recounted here by brute force (every tip, touched and fused point
// against every sample, the same draws of std::mt19937_64 in the same order),
// they are the evaluation's counts exactly. The evaluation's point grids (a
// hash of cells, 27 cells per query, a near-mask first) must find every point
// within reach that the brute force finds, and no other. The draws are made
// here as map_metrics.cc makes them, so this test checks the grids, not the
// sampler: a wrong sample distribution would be shared and pass. The sampler's
// numbers are checked against the standard engine by
// RandomStream.SameNumbersAsTheStandardEngine.
TEST(EvaluateMap, AreasAreTheBruteForceCountsOfTheSamples) {
  WallMap map = TwoPatchMap();
  SweepShortOfTheWall(&map, [](double y) { return 0.01 * std::sin(40 * y); });
  if (::testing::Test::HasFatalFailure()) return;
  feeler::testing::TempDir dir("brute_force");
  const geometry::TriangleMesh wall = WriteFlatWall(dir);
  std::string error;
  const std::vector<Eigen::Vector3d> touched = TwoPatchPoints();
  const MetricsOptions o;
  MapMetrics m;
  ASSERT_TRUE(EvaluateMap(map, dir / "wall.ply", touched, o, &m, &error)) << error;

  const std::vector<Eigen::Vector3d> tips = map.TipPath();
  ASSERT_FALSE(tips.empty());
  std::vector<Eigen::Vector3d> cloud;
  for (const auto& p : map.FusedPoints()) cloud.push_back(p.p_W);
  const double reach = map.tip_radius_m() + o.swept_reach_m;
  const auto any_within = [](const std::vector<Eigen::Vector3d>& points,
                             const Eigen::Vector3d& q, double r) {
    for (const Eigen::Vector3d& p : points)
      if ((p - q).squaredNorm() <= r * r) return true;
    return false;
  };
  Eigen::Vector3d lo = tips[0], hi = tips[0];
  for (const auto& t : tips) {
    lo = lo.cwiseMin(t);
    hi = hi.cwiseMax(t);
  }
  lo.array() -= reach;
  hi.array() += reach;
  const double cell_area = o.sample_spacing_m * o.sample_spacing_m;
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  int64_t swept = 0, in_touched = 0, by_cloud = 0;
  for (const Eigen::Vector3i& t : wall.triangles) {
    const Eigen::Vector3d& a = wall.vertices[t[0]];
    const Eigen::Vector3d& b = wall.vertices[t[1]];
    const Eigen::Vector3d& c = wall.vertices[t[2]];
    const Eigen::Vector3d tlo = a.cwiseMin(b).cwiseMin(c),
                          thi = a.cwiseMax(b).cwiseMax(c);
    if ((tlo.array() > hi.array()).any() || (thi.array() < lo.array()).any()) continue;
    const double expected = 0.5 * (b - a).cross(c - a).norm() / cell_area;
    int n = static_cast<int>(std::floor(expected));
    if (u01(rng) < expected - n) ++n;
    for (int i = 0; i < n; ++i) {
      double s = u01(rng), r = u01(rng);
      if (s + r > 1.0) {
        s = 1.0 - s;
        r = 1.0 - r;
      }
      const Eigen::Vector3d q = a + s * (b - a) + r * (c - a);
      swept += any_within(tips, q, reach);
      if (any_within(touched, q, o.swept_reach_m)) {
        ++in_touched;
        by_cloud += any_within(cloud, q, o.coverage_tolerance_m);
      }
    }
  }
  // The band within 9 mm of tip centres 6 mm off the wall, 2 × 6.7 mm high
  // over 19 cm (≈ 25 cm², ≈ 640 samples of 4 mm²), and the two patches with
  // their 5 mm rims (≈ 53 cm², ≈ 1300): enough samples on both sides of each
  // reach for the counts to tell.
  ASSERT_GT(swept, 300);
  ASSERT_GT(in_touched, 600);
  EXPECT_EQ(m.swept_area_m2, swept * cell_area);
  EXPECT_EQ(m.touched_area_m2, in_touched * cell_area);
  EXPECT_EQ(m.cloud_completeness, static_cast<double>(by_cloud) / in_touched);
}

TEST(WallMap, SurfaceCoversPatchesAndLeavesTheGapOpen) {
  WallMap map = TwoPatchMap();
  std::string error;
  ASSERT_TRUE(map.BuildSurface(&error)) << error;
  const auto& surface = map.surface();
  double area = 0.0;
  Eigen::Vector3d normal_sum = Eigen::Vector3d::Zero();
  for (const auto& t : surface.triangles) {
    const Eigen::Vector3d n = (surface.vertices[t[1]] - surface.vertices[t[0]])
                                  .cross(surface.vertices[t[2]] - surface.vertices[t[0]]);
    area += 0.5 * n.norm();
    normal_sum += n;
    // No triangle spans the 6 cm gap between y = 0.04 and y = 0.1.
    double y_lo = 1e9, y_hi = -1e9;
    for (int k = 0; k < 3; ++k) {
      y_lo = std::min(y_lo, surface.vertices[t[k]].y());
      y_hi = std::max(y_hi, surface.vertices[t[k]].y());
    }
    EXPECT_FALSE(y_lo < 0.045 && y_hi > 0.095);
  }
  // Each patch spans 3.75 cm × 3.75 cm between its outer points: 2 × 14.1 cm².
  // Greedy triangulation leaves some boundary triangles out; at least 80 % must
  // be there, and never more than the patches.
  EXPECT_GT(area, 0.8 * 2 * 0.0375 * 0.0375);
  EXPECT_LT(area, 1.05 * 2 * 0.0375 * 0.0375);
  // Wound CCW seen from the water: the area-weighted normal is −x.
  EXPECT_LT(normal_sum.normalized().x(), -0.99);
  // Every normal of the cloud points into the water (−x) within 10°: with
  // 0.5 mm noise over a 2 cm neighbourhood the plane fit tilts by ~2°.
  for (const auto& p : map.FusedPoints())
    EXPECT_LT(p.normal_W.x(), -std::cos(10 * M_PI / 180));
}

// One simulated pool-wall run shared by the tests below (20 s, two seeds
// fixed: the scenario's and the measurement noise's).
class MapPoolWall : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    inputs_ =
        new testing::SimContacts(testing::MakeSimContacts("pool_wall", {"seed=11"}, 7));
    if (!inputs_->error.empty()) return;
    map_ = new WallMap();
    for (const auto& s : inputs_->samples) map_->AddRodSample(s);
    for (const auto& c : inputs_->contacts) map_->AddContact(c);
    std::string error;
    built_ = map_->BuildSurface(&error);
    evaluated_ =
        EvaluateMap(*map_, inputs_->wall_ply(), MetricsOptions(), &metrics_, &error);
    error_ = error;
    std::printf("%s\n%s\n", map_->Summary().BriefReport().c_str(),
                metrics_.BriefReport().c_str());
  }
  static void TearDownTestSuite() {
    if (inputs_ != nullptr) std::filesystem::remove_all(inputs_->dir);
    delete map_;
    delete inputs_;
    map_ = nullptr;
    inputs_ = nullptr;
  }
  void SetUp() override {
    ASSERT_TRUE(inputs_->error.empty()) << inputs_->error;
    ASSERT_TRUE(built_ && evaluated_) << error_;
    // A 20 s run taps the wall many times; fewer would make the figures moot.
    ASSERT_GT(inputs_->contacts.size(), 200u);
  }

  static testing::SimContacts* inputs_;
  static WallMap* map_;
  static MapMetrics metrics_;
  static bool built_, evaluated_;
  static std::string error_;
};
testing::SimContacts* MapPoolWall::inputs_ = nullptr;
WallMap* MapPoolWall::map_ = nullptr;
MapMetrics MapPoolWall::metrics_;
bool MapPoolWall::built_ = false;
bool MapPoolWall::evaluated_ = false;
std::string MapPoolWall::error_;

TEST_F(MapPoolWall, FusedCloudLiesOnTheTrueWall) {
  // Done-when of the issue: RMS ≤ 1.5 mm. The noise has σ ≤ 1 mm along any
  // axis, so a single contact is off the wall by ≤ 1 mm RMS and fusion can
  // only lower it; the bound fails if fusion or the point bookkeeping biases
  // points (a 1.5 mm shift) or mixes up voxels.
  EXPECT_LE(metrics_.rms_m, 1.5e-3);
  // p95 of |N(0, σn)| is 1.96 σn ≤ 2 mm for a single contact.
  EXPECT_LE(metrics_.p95_m, 2.0e-3);
  EXPECT_LT(std::abs(metrics_.mean_signed_m), 0.3e-3);  // Unbiased noise.
}

TEST_F(MapPoolWall, FusionReducesDuplicatesAndShrinksCovariance) {
  const auto points = map_->FusedPoints();
  const MapSummary s = map_->Summary();
  EXPECT_EQ(s.contacts_added, static_cast<int64_t>(inputs_->contacts.size()));
  EXPECT_LT(points.size(), inputs_->contacts.size());
  int64_t total = 0;
  for (const auto& p : points) {
    total += p.count;
    // Every contact has the same Σ, so a point of n contacts has Σ/n exactly
    // (to rounding of the inversions).
    EXPECT_LT((p.cov_W * p.count - inputs_->cov_W).norm(), 1e-9 * inputs_->cov_W.norm());
  }
  EXPECT_EQ(total, s.contacts_added);
  // The RMS distance of the raw contacts along the wall normal (x) is
  // σ_x ≈ 0.8 mm; the fused points, averaging, are closer.
  double raw2 = 0.0;
  for (const auto& c : inputs_->contacts) raw2 += std::pow(c.p_WC.x() - 1.0, 2);
  const double raw_rms = std::sqrt(raw2 / inputs_->contacts.size());
  EXPECT_LT(metrics_.rms_m, raw_rms);
}

TEST_F(MapPoolWall, NoFreeVoxelInsideTheWall) {
  EXPECT_GT(metrics_.free_leaves, 1000);
  EXPECT_EQ(metrics_.free_inside_wall, 0);
  // Stronger: no free leaf even reaches the wall (free_stop_m clears it).
  EXPECT_EQ(metrics_.free_touching_wall, 0);
  // Occupied leaves come from contacts within ~3σ = 3 mm of the wall, so all
  // but a few straddle it.
  EXPECT_GT(metrics_.occupied_leaves, 50);
  EXPECT_GE(metrics_.occupied_on_wall, 0.98 * metrics_.occupied_leaves);
}

TEST_F(MapPoolWall, CarvingUpToTheTipWouldReachTheWall) {
  // The same run without the stop before the tip: the last carved voxels
  // straddle the wall, which the metric must see (the check above can fail).
  MapOptions o;
  o.free_stop_m = 0.0;
  WallMap map(o);
  for (const auto& s : inputs_->samples) map.AddRodSample(s);
  for (const auto& c : inputs_->contacts) map.AddContact(c);
  MapMetrics m;
  std::string error;
  ASSERT_TRUE(EvaluateMap(map, inputs_->wall_ply(), MetricsOptions(), &m, &error))
      << error;
  EXPECT_GT(m.free_touching_wall, 0);
}

TEST_F(MapPoolWall, NormalsPointIntoTheWater) {
  // The wall normal is −x; every fused point's normal must be on the water
  // side, and on average close to it.
  for (const auto& p : map_->FusedPoints()) EXPECT_LT(p.normal_W.x(), 0.0);
  // The tip direction of one noisy contact is off by ~σ/r ≈ 10°; a plane fit
  // through a stroke's noise (a line) would put the p95 near 70°.
  EXPECT_LT(metrics_.normal_mean_deg, 15.0);
  EXPECT_LT(metrics_.normal_p95_deg, 30.0);
}

TEST_F(MapPoolWall, SurfaceStaysOnTheTouchedPatches) {
  const auto& surface = map_->surface();
  ASSERT_GT(surface.triangles.size(), 20u);
  // No edge longer than the bound.
  const double bound = map_->Summary().surface_max_edge_m;
  EXPECT_GT(bound, 0.0);
  EXPECT_LE(bound, map_->options().surface_max_edge_m);
  for (const auto& t : surface.triangles)
    for (int k = 0; k < 3; ++k)
      EXPECT_LE((surface.vertices[t[k]] - surface.vertices[t[(k + 1) % 3]]).norm(),
                bound + 1e-9);
  // Each tap is a ~2 cm stroke and taps are ~17 cm apart: a surface bridging
  // the untouched wall between them would exceed the swept area many times.
  EXPECT_LT(metrics_.surface_area_m2, metrics_.swept_area_m2);
}

TEST_F(MapPoolWall, CompletenessIsMeasuredOverTheSweptRegion) {
  EXPECT_GT(metrics_.swept_area_m2, 0.0);
  EXPECT_GE(metrics_.completeness, metrics_.cloud_completeness);
  EXPECT_GE(metrics_.completeness, metrics_.surface_completeness);
  EXPECT_LE(metrics_.completeness, 1.0);
}

// The acceptance figure over five seeds (scenario and noise): RMS
// ≤ 1.5 mm and no free voxel inside the wall.
TEST(MapPoolWallSeeds, FiveSeedsMeetTheAccuracyAndFreeSpaceBounds) {
  for (int seed = 1; seed <= 5; ++seed) {
    const auto in = testing::MakeSimContacts(
        "pool_wall", {"seed=" + std::to_string(seed)}, 100 + seed);
    ASSERT_TRUE(in.error.empty()) << in.error;
    WallMap map;
    for (const auto& s : in.samples) map.AddRodSample(s);
    for (const auto& c : in.contacts) map.AddContact(c);
    std::string error;
    ASSERT_TRUE(map.BuildSurface(&error)) << error;
    MapMetrics m;
    ASSERT_TRUE(EvaluateMap(map, in.wall_ply(), MetricsOptions(), &m, &error)) << error;
    std::filesystem::remove_all(in.dir);
    std::printf("seed %d: %s\n", seed, m.BriefReport().c_str());
    EXPECT_GT(m.fused_points, 100) << "seed " << seed;
    EXPECT_LE(m.rms_m, 1.5e-3) << "seed " << seed;
    EXPECT_EQ(m.free_inside_wall, 0) << "seed " << seed;
    EXPECT_GT(m.free_leaves, 1000) << "seed " << seed;
  }
}

}  // namespace
}  // namespace feeler::mapping
