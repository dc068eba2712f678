// EvaluateMap with the octree finished in another thread (octree_ready), as
// pipeline::Reconstruct runs it.
#include <gtest/gtest.h>

#include <future>
#include <thread>

#include "common/temp_dir.h"
#include "feeler/evaluation/map_metrics.h"
#include "feeler/geometry/ply_io.h"

namespace feeler::evaluation {
namespace {

// Touches on a 4 × 4 cm patch of the wall x = 1 every 2.5 mm, and rod samples
// sweeping along y 2 mm short of it (free space before the wall): the same
// map each call.
mapping::WallMap PatchMap() {
  mapping::WallMap map;
  const Eigen::Matrix3d cov = Eigen::Vector3d(0.25e-6, 0.25e-6, 0.25e-6).asDiagonal();
  for (int i = 0; i < 16; ++i)
    for (int j = 0; j < 16; ++j) {
      contact::ContactPoint c;
      c.p_WC = Eigen::Vector3d(1.0, 0.0025 * i + 0.001, -0.5 + 0.0025 * j);
      c.cov_W = cov;
      c.p_WT = c.p_WC + Eigen::Vector3d(-0.004, 0, 0);  // Water on −x.
      EXPECT_TRUE(map.AddContact(c));
    }
  for (double y = -0.02; y <= 0.06; y += 0.001) {
    contact::RodSample s;
    s.p_WA = Eigen::Vector3d(0.5, y, -0.48);
    s.p_W_mid = Eigen::Vector3d(0.75, y, -0.48);
    s.p_WT = Eigen::Vector3d(1.0 - 0.004 - 0.002, y, -0.48);
    s.tip_radius_m = 0.004;
    EXPECT_TRUE(map.AddRodSample(s));
  }
  std::string error;
  EXPECT_TRUE(map.BuildSurface(&error)) << error;
  return map;
}

TEST(EvaluateMap, OctreeFinishedInAnotherThreadGivesTheSameMetrics) {
  geometry::TriangleMesh wall;  // x = 1, normal −x toward the water.
  wall.vertices = {{1, -0.2, -0.7}, {1, 0.3, -0.7}, {1, 0.3, -0.3}, {1, -0.2, -0.3}};
  wall.triangles = {{0, 2, 1}, {0, 3, 2}};
  feeler::testing::TempDir dir("octree_ready");
  std::string error;
  ASSERT_TRUE(geometry::WritePly(dir / "wall.ply", wall, &error)) << error;

  mapping::WallMap finished = PatchMap();
  finished.Finalize();
  MapMetrics expected;
  ASSERT_TRUE(
      EvaluateMap(finished, dir / "wall.ply", {}, MetricsOptions(), &expected, &error))
      << error;
  // The comparisons below cover the octree and the wall samples.
  ASSERT_GT(expected.free_leaves, 0);
  ASSERT_GT(expected.swept_area_m2, 0.0);

  mapping::WallMap map = PatchMap();
  std::promise<void> done;
  std::shared_future<void> ready = done.get_future().share();
  std::thread finalize([&map, &done] {
    map.Finalize();
    done.set_value();
  });
  int waits = 0;
  MapMetrics m;
  const bool ok = EvaluateMap(map, dir / "wall.ply", {}, MetricsOptions(), &m, &error,
                              [&ready, &waits] {
                                ++waits;
                                ready.wait();
                              });
  finalize.join();
  ASSERT_TRUE(ok) << error;
  EXPECT_EQ(waits, 1);
  // Exact: the same map, samples and leaves, whatever the threads' timing.
  EXPECT_EQ(m.fused_points, expected.fused_points);
  EXPECT_EQ(m.rms_m, expected.rms_m);
  EXPECT_EQ(m.swept_area_m2, expected.swept_area_m2);
  EXPECT_EQ(m.swept_completeness, expected.swept_completeness);
  EXPECT_EQ(m.touched_area_m2, expected.touched_area_m2);
  EXPECT_EQ(m.completeness, expected.completeness);
  EXPECT_EQ(m.occupied_leaves, expected.occupied_leaves);
  EXPECT_EQ(m.occupied_on_wall, expected.occupied_on_wall);
  EXPECT_EQ(m.occupied_off_wall, expected.occupied_off_wall);
  EXPECT_EQ(m.free_leaves, expected.free_leaves);
  EXPECT_EQ(m.free_inside_wall, expected.free_inside_wall);
  EXPECT_EQ(m.free_touching_wall, expected.free_touching_wall);
}

}  // namespace
}  // namespace feeler::evaluation
