// The batch smoother with each keyframe's stacked measurements handed to the
// solver as their Gauss–Newton square root, against the stacks themselves.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>

#include "../common/scenario_run.h"
#include "feeler/estimation/batch_smoother.h"

namespace feeler::estimation {
namespace {

TEST(BatchSmoother, CompressedKeyframeMeasurementsGiveTheSameSolveAndCovariances) {
  const testing::ScenarioRun run = testing::RunScenario("pool_wall", {"duration_s=6"});
  ASSERT_TRUE(run.ok) << run.error;
  SmootherInput input;
  std::string error;
  ASSERT_TRUE(ReadSmootherInput(run.dir, &input, &error)) << error;
  BatchSmoother::Options o = BatchSmoother::Options::FromConfig(run.system);
  o.covariance_method = BatchSmoother::Options::CovarianceMethod::kBlockTridiagonal;
  o.compress_keyframe_measurements = false;
  BatchSmoother stacked(o);
  o.compress_keyframe_measurements = true;
  BatchSmoother compressed(o);
  BatchSmoother::Summary s_stacked, s_compressed;
  ASSERT_TRUE(stacked.Solve(input, &s_stacked)) << s_stacked.message;
  ASSERT_TRUE(compressed.Solve(input, &s_compressed)) << s_compressed.message;
  ASSERT_TRUE(s_stacked.covariance_ok && s_compressed.covariance_ok);
  // The same cost, gradient and Gauss–Newton matrix at every point: the same
  // iterations, and costs and states equal to the rounding of a QR against
  // the solver's own normal equations (the problem's condition number is
  // ~1e8): 1e-6 relative on the cost, 1e-7 m and 1e-6 relative on the
  // covariances, far below the mm and 10 % that matter and far above
  // rounding.
  EXPECT_EQ(s_stacked.iterations, s_compressed.iterations);
  EXPECT_NEAR(s_stacked.final_cost, s_compressed.final_cost, 1e-6 * s_stacked.final_cost);
  ASSERT_EQ(stacked.keyframes().size(), compressed.keyframes().size());
  ASSERT_GT(compressed.keyframes().size(), 50u);
  double worst_p = 0.0, worst_cov = 0.0;
  for (size_t k = 0; k < compressed.keyframes().size(); ++k) {
    const BatchSmoother::KeyframeEstimate& a = stacked.keyframes()[k];
    const BatchSmoother::KeyframeEstimate& b = compressed.keyframes()[k];
    worst_p = std::max(worst_p, (a.state.p_WB - b.state.p_WB).norm());
    ASSERT_GT(a.pose_covariance.norm(), 0.0);
    worst_cov = std::max(worst_cov, (a.pose_covariance - b.pose_covariance).norm() /
                                        a.pose_covariance.norm());
  }
  EXPECT_LT(worst_p, 1e-7);
  EXPECT_LT(worst_cov, 1e-6);
  RecordProperty("worst_position_difference_m", std::to_string(worst_p));
  RecordProperty("worst_covariance_relative_difference", std::to_string(worst_cov));
}

}  // namespace
}  // namespace feeler::estimation
