// The block-tridiagonal marginal covariances of the batch smoother against
// ceres::Covariance, and PoseEstimateAt against PoseAt.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "../common/scenario_run.h"
#include "feeler/estimation/batch_smoother.h"

namespace feeler::estimation {
namespace {

using Method = BatchSmoother::Options::CovarianceMethod;

TEST(BatchSmoother, BlockTridiagonalCovarianceEqualsCeresCovariance) {
  const testing::ScenarioRun run = testing::RunScenario("pool_wall", {"duration_s=6"});
  ASSERT_TRUE(run.ok) << run.error;
  SmootherInput input;
  std::string error;
  ASSERT_TRUE(ReadSmootherInput(run.dir, &input, &error)) << error;

  BatchSmoother::Options o = BatchSmoother::Options::FromConfig(run.system);
  o.covariance_method = Method::kCeresSparseQr;
  BatchSmoother reference(o);
  o.covariance_method = Method::kBlockTridiagonal;
  BatchSmoother fast(o);
  BatchSmoother::Summary s_ref, s_fast;
  ASSERT_TRUE(reference.Solve(input, &s_ref)) << s_ref.message;
  ASSERT_TRUE(fast.Solve(input, &s_fast)) << s_fast.message;
  ASSERT_TRUE(s_ref.covariance_ok && s_fast.covariance_ok) << s_fast.message;
  ASSERT_EQ(reference.keyframes().size(), fast.keyframes().size());
  ASSERT_GT(fast.keyframes().size(), 50u);  // keyframes every 0.1 s
  // Both are the exact marginals of the same JᵀJ (same solve, same
  // Jacobian); they differ by the rounding of QR against Cholesky on a
  // problem whose condition number is ~1e8 (mocap at 1 mm against bias walks):
  // 1e-6 of the block's norm is far below any use and far above rounding.
  double worst = 0.0;
  for (size_t k = 0; k < fast.keyframes().size(); ++k) {
    const Eigen::Matrix<double, 6, 6>& a = reference.keyframes()[k].pose_covariance;
    const Eigen::Matrix<double, 6, 6>& b = fast.keyframes()[k].pose_covariance;
    ASSERT_GT(a.norm(), 0.0);
    worst = std::max(worst, (a - b).norm() / a.norm());
  }
  EXPECT_LT(worst, 1e-6);
  RecordProperty("worst_relative_difference", std::to_string(worst));
}

TEST(BatchSmoother, PoseEstimateAtMatchesPoseAtAndRotatesTheCovarianceIntoB) {
  const testing::ScenarioRun run = testing::RunScenario("pool_wall", {"duration_s=4"});
  ASSERT_TRUE(run.ok) << run.error;
  SmootherInput input;
  std::string error;
  ASSERT_TRUE(ReadSmootherInput(run.dir, &input, &error)) << error;
  BatchSmoother::Options o = BatchSmoother::Options::FromConfig(run.system);
  o.covariance_method = Method::kBlockTridiagonal;
  BatchSmoother smoother(o);
  BatchSmoother::Summary summary;
  ASSERT_TRUE(smoother.Solve(input, &summary)) << summary.message;
  const auto& kf = smoother.keyframes();
  ASSERT_GT(kf.size(), 10u);
  // At a keyframe: its state, its covariance with φ (W) turned into δ (B).
  const BatchSmoother::KeyframeEstimate& k = kf[5];
  contact::PoseEstimate pose;
  ASSERT_TRUE(smoother.PoseEstimateAt(k.state.stamp_ns, &pose));
  const Eigen::Matrix3d R = k.state.q_WB.toRotationMatrix();
  // Exact copies and one rotation: rounding only.
  EXPECT_LT((pose.p_WB - k.state.p_WB).norm(), 1e-12);
  EXPECT_LT((pose.v_WB - k.state.v_WB).norm(), 1e-12);
  EXPECT_LT((pose.cov_p - k.pose_covariance.bottomRightCorner<3, 3>()).norm(),
            1e-9 * pose.cov_p.norm());
  EXPECT_LT(
      (pose.cov_rot - R.transpose() * k.pose_covariance.topLeftCorner<3, 3>() * R).norm(),
      1e-9 * pose.cov_rot.norm());
  // Between keyframes: the same pose as PoseAt, a covariance between the
  // neighbours' (interpolated), and the rate from the gyro.
  const int64_t t = (kf[5].state.stamp_ns + kf[6].state.stamp_ns) / 2;
  Eigen::Isometry3d X_WB;
  ASSERT_TRUE(smoother.PoseAt(t, &X_WB));
  ASSERT_TRUE(smoother.PoseEstimateAt(t, &pose));
  EXPECT_LT((pose.p_WB - X_WB.translation()).norm(), 1e-12);
  EXPECT_LT((pose.q_WB.toRotationMatrix() - X_WB.linear()).norm(), 1e-9);
  const double tr = pose.cov_p.trace();
  const double tr5 = kf[5].pose_covariance.bottomRightCorner<3, 3>().trace();
  const double tr6 = kf[6].pose_covariance.bottomRightCorner<3, 3>().trace();
  EXPECT_GE(tr, std::min(tr5, tr6) * (1 - 1e-12));
  EXPECT_LE(tr, std::max(tr5, tr6) * (1 + 1e-12));
  EXPECT_TRUE(pose.w_WB.allFinite());
  // Outside the solved span: no pose.
  EXPECT_FALSE(smoother.PoseEstimateAt(kf.front().state.stamp_ns - 1, &pose));
}

}  // namespace
}  // namespace feeler::estimation
