// Mocap-free reconstruction (`reconstruct --poses free`, estimation::
// FreeSmoother): the batch over IMU, depth and contacts with the motion
// capture of the first 5 s only, on the first 60 s of pool_wall_long
// (the scenario's own seed), against its ground truth.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "../common/reconstruct_run.h"
#include "../common/scenario_run.h"
#include "common/temp_dir.h"
#include "feeler/pipeline/reconstruct.h"

namespace feeler::pipeline {
namespace {

testing::ReconstructRun RunFree(const std::string& scenario, double patch_radius_m) {
  const testing::ScenarioRun& run = testing::Simulated(scenario, {"duration_s=60"});
  EXPECT_TRUE(run.ok) << run.error;
  testing::TempDir out("free_smoother");
  ReconstructOptions o;
  o.poses = PoseMode::kFree;
  o.mocap_start_s = 5.0;
  o.patch_radius_m = patch_radius_m;
  testing::ReconstructRun r = testing::ReconstructEvaluated(run.dir, out.str(), {}, o);
  EXPECT_TRUE(r.ok) << r.error;
  const evaluation::ReconstructionAccuracy& a = r.summary.accuracy;
  const evaluation::PoseErrorSample& f = a.final_pose;
  std::printf(
      "%s free (contacts %s), %.0f s: wall-normal %.2f ± %.2f mm, along-wall %.1f ± "
      "%.1f mm, z %.2f mm, yaw %.3f ± %.3f deg; map RMS %.2f mm, %zu planes\n",
      scenario.c_str(), patch_radius_m > 0 ? "on" : "off", f.t_s,
      f.wall_normal_error_m * 1e3, f.wall_normal_std_m * 1e3, f.along_wall_error_m * 1e3,
      f.along_wall_std_m * 1e3, f.error_W.z() * 1e3, f.yaw_error_rad * 180 / M_PI,
      f.yaw_std_rad * 180 / M_PI, a.map.rms_m * 1e3, r.summary.estimator.patches.size());
  return r;
}

// IMU and depth alone from the true start: the yaw drifts within 3σ of the
// smoother's own covariance (measured −0.77° ± 0.40° at 60 s), and depth
// holds z. (The horizontal position is not asserted: with the Gauss–Markov
// velocity prior it ends 8.3 m off against σ 2.35 m, without it 9.7 m
// against 34 m.)
TEST(FreeSmoother, ImuAloneDriftsInYawWithinItsOwnCovariance) {
  const testing::ReconstructRun r = RunFree("pool_wall_long", 0.0);
  ASSERT_TRUE(r.ok);
  ASSERT_EQ(r.summary.estimator.used, PoseMode::kFree) << r.summary.estimator.warning;
  // 55 s at 100 Hz after the start pose.
  EXPECT_GT(r.summary.estimator.mocap_dropped, 5000);
  const evaluation::PoseErrorSample& f = r.summary.accuracy.final_pose;
  EXPECT_GT(f.t_s, 55.0);
  EXPECT_LT(std::abs(f.yaw_error_rad), 3.0 * f.yaw_std_rad);
  // One depth sample's σ is 3.9 mm; the estimate averages them.
  EXPECT_LT(std::abs(f.error_W.z()), 5e-3);
}

// With the contacts: one plane for the wall, and the covariance shows that
// nothing holds the position along the wall (its σ exceeds the wall-normal
// one many times and grows from the start).
TEST(FreeSmoother, PoolWallKeepsOnePlaneAndLetsTheAlongWallCovarianceGrow) {
  const testing::ReconstructRun r = RunFree("pool_wall_long", 0.1);
  ASSERT_TRUE(r.ok);
  ASSERT_EQ(r.summary.estimator.used, PoseMode::kFree) << r.summary.estimator.warning;
  EXPECT_EQ(r.summary.estimator.patches.size(), 1u);
  const evaluation::ReconstructionAccuracy& a = r.summary.accuracy;
  const evaluation::PoseErrorSample& f = a.final_pose;
  EXPECT_GT(f.along_wall_std_m, 10.0 * f.wall_normal_std_m);
  ASSERT_GE(a.pose_series.size(), 1u);
  EXPECT_GT(f.along_wall_std_m, 10.0 * a.pose_series[0].along_wall_std_m);
  EXPECT_LT(std::abs(f.error_W.z()), 5e-3);
}

}  // namespace
}  // namespace feeler::pipeline
