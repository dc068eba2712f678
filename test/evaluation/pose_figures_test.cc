// ReconstructionEvaluator's mocap-free figures (the frames' pose errors
// against truth/pose.csv) are computed only after EnableWallFigures: the other
// modes do not report them, and the rest of the evaluation does not depend
// on them.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "../common/reconstruct_run.h"
#include "../common/scenario_run.h"
#include "common/temp_dir.h"
#include "feeler/pipeline/reconstruct.h"

namespace feeler::evaluation {
namespace {

// The mocap poses of `log`, evaluated with or without the figures.
pipeline::ReconstructSummary Evaluate(const std::string& log, const std::string& out,
                                      bool wall_figures) {
  pipeline::ReconstructOptions o;
  o.log_dir = log;
  o.output_dir = out;
  o.write_report = false;
  io::LogInfo info;
  std::string error;
  EXPECT_TRUE(io::ReadLogInfo(log, &info, &error)) << error;
  EXPECT_TRUE(pipeline::ResolveConfig(info, "", {}, &o.config, &error)) << error;
  auto evaluator = ReconstructionEvaluator::ForLog(log, o.config.tip.radius_m, &error);
  EXPECT_NE(evaluator, nullptr) << error;
  if (evaluator == nullptr) return {};
  if (wall_figures) EXPECT_TRUE(evaluator->EnableWallFigures(&error)) << error;
  o.evaluator = evaluator.get();
  pipeline::ReconstructSummary s;
  EXPECT_TRUE(pipeline::Reconstruct(o, &s)) << s.error;
  return s;
}

TEST(ReconstructionEvaluator, PoseErrorsOnlyWithTheWallFigures) {
  const testing::ScenarioRun& run = testing::Simulated("pool_wall", {"duration_s=8"});
  ASSERT_TRUE(run.ok) << run.error;
  testing::TempDir out("pose_figures");
  const pipeline::ReconstructSummary without = Evaluate(run.dir, out / "a", false);
  const pipeline::ReconstructSummary with = Evaluate(run.dir, out / "b", true);
  ASSERT_TRUE(without.evaluated);
  ASSERT_TRUE(with.evaluated);
  // Without the call: no pose error at all.
  EXPECT_TRUE(std::isnan(without.accuracy.final_pose.t_s));
  EXPECT_TRUE(std::isnan(without.accuracy.final_pose.error_W.x()));
  EXPECT_TRUE(without.accuracy.pose_series.empty());
  // With it: the last posed frame (8 s log, mocap at 100 Hz from the start:
  // past 7 s), its position error finite and sub-centimetre (the mocap's
  // poses, a 0.2 mm trajectory RMS on pool_wall), the wall parts of a plane
  // at x = 1 (normal −x, horizontal), one series sample (every 60 s).
  const PoseErrorSample& f = with.accuracy.final_pose;
  EXPECT_GT(f.t_s, 7.0);
  ASSERT_TRUE(f.error_W.allFinite());
  EXPECT_LT(f.error_W.norm(), 0.01);
  EXPECT_NEAR(f.wall_normal_W.x(), -1.0, 1e-9);
  EXPECT_NEAR(std::abs(f.wall_normal_error_m), std::abs(f.error_W.x()), 1e-12);
  EXPECT_EQ(with.accuracy.pose_series.size(), 1u);
  // Everything else is the same, bit for bit.
  EXPECT_EQ(with.accuracy.trajectory_error_rms_m,
            without.accuracy.trajectory_error_rms_m);
  EXPECT_EQ(with.accuracy.pose_nees_mean, without.accuracy.pose_nees_mean);
  EXPECT_EQ(with.accuracy.nees_frames, without.accuracy.nees_frames);
  EXPECT_EQ(with.accuracy.map.rms_m, without.accuracy.map.rms_m);
  EXPECT_EQ(with.accuracy.map.completeness, without.accuracy.map.completeness);
  EXPECT_EQ(with.accuracy.map.free_inside_wall, without.accuracy.map.free_inside_wall);
}

}  // namespace
}  // namespace feeler::evaluation
