// The batch smoother with each keyframe's stacked measurements handed to the
// solver as their Gauss–Newton square root, against the stacks themselves.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "../common/scenario_run.h"
#include "feeler/common/so3.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/estimation/factor_check.h"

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

// A keyframe turning at 0.3 rad/s and accelerating, its IMU sampled at
// 100 Hz, and motion-capture samples at the given offsets after it, each off
// the truth by ≤ 1.5 σ a component (1 mm, 2 mrad; ‖r‖² ≤ 7.75 a sample,
// below the Huber scale² 16) so that every residual is non-zero.
struct Stack {
  std::vector<ImuPreintegration> to_sample;
  std::vector<MocapSample> mocap;
  KeyframeState keyframe;
};
Stack MakeStack(const std::vector<double>& offsets_s) {
  const Eigen::Vector3d w_B(0.1, -0.05, 0.3), a_W(0.05, 0.2, -0.02);
  const Eigen::Matrix3d R0 =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -1, 0.4).normalized())
          .toRotationMatrix();
  const Eigen::Vector3d p0(0.6, -0.4, -0.5), v0(0.08, 0.03, -0.01);
  auto R = [&](double t) -> Eigen::Matrix3d {
    return R0 * common::so3::ExpMatrix<double>(w_B * t);
  };
  auto p = [&](double t) -> Eigen::Vector3d { return p0 + v0 * t + 0.5 * a_W * t * t; };
  ImuBias bias;
  bias.gyro_rad_s = Eigen::Vector3d(0.003, -0.002, 0.004);
  bias.accel_m_s2 = Eigen::Vector3d(0.05, -0.03, 0.02);
  std::vector<ImuSample> imu;
  for (int k = 0; k <= 20; ++k) {
    const double t = 0.01 * k;
    ImuSample s;
    s.stamp_ns = k * 10'000'000LL;
    s.w_B_rad_s = w_B + bias.gyro_rad_s;
    s.f_B_m_s2 = R(t).transpose() * (a_W - GravityInW()) + bias.accel_m_s2;
    imu.push_back(s);
  }
  Stack out;
  out.keyframe.q_WB = Eigen::Quaterniond(R(0.0));
  out.keyframe.p_WB = p0;
  out.keyframe.v_WB = v0;
  out.keyframe.bias = bias;
  const Eigen::Vector3d p_BM(0.05, -0.02, 0.15);
  for (size_t s = 0; s < offsets_s.size(); ++s) {
    const double t = offsets_s[s], u = static_cast<double>(s);
    // The pose-only preintegration at zero bias, as the smoother makes it.
    out.to_sample.emplace_back(ImuNoise(), ImuBias());
    out.to_sample.back().Reset(ImuBias(), false);
    out.to_sample.back().IntegrateSamples(imu, 0, std::llround(t * 1e9));
    MocapSample m;
    m.q_WM =
        Eigen::Quaterniond(R(t) * common::so3::ExpMatrix<double>(Eigen::Vector3d(
                                      2e-3 * std::cos(u), -2e-3, 1e-3 * std::sin(u))));
    m.p_WM = p(t) + R(t) * p_BM +
             Eigen::Vector3d(1e-3 * std::sin(u), -1.5e-3, 1.5e-3 * std::cos(u));
    out.mocap.push_back(m);
  }
  return out;
}

CompressionCheck Check(const Stack& s, double huber_scale) {
  return CheckCompressedMocapStack(s.to_sample, s.mocap,
                                   Eigen::Vector3d(0.05, -0.02, 0.15), 1e-3, 2e-3,
                                   huber_scale, s.keyframe);
}

// The compressed factor's normal equations, gradient and cost are the
// stack's. Entries of J are ~1/σ = 1e3, of JᵀJ ~1e7 with a condition number
// ~1e8 (the accelerometer bias enters through ½Δt²): both factorisations
// are backward stable, RᵀR = JᵀJ to a few ε‖JᵀJ‖ and Rᵀy = Jᵀr to a few
// ε‖J‖‖r‖; 1e-11 of those leaves 10⁴ε of margin and fails for any error in
// the algebra (a dropped term moves them by ≳ 1e-3).
void ExpectSameNormalEquations(const CompressionCheck& c) {
  const double h = c.JtJ_stack.norm();
  const double g = std::sqrt(h) * std::sqrt(2.0 * c.cost_stack);
  ASSERT_GT(h, 0.0);
  EXPECT_LT((c.JtJ_compressed - c.JtJ_stack).norm(), 1e-11 * h);
  EXPECT_LT((c.Jtr_compressed - c.Jtr_stack).norm(), 1e-11 * g);
  EXPECT_LT((c.JtJ_qr - c.JtJ_stack).norm(), 1e-11 * h);
  EXPECT_LT((c.Jtr_qr - c.Jtr_stack).norm(), 1e-11 * g);
  EXPECT_NEAR(c.cost_compressed, c.cost_stack, 1e-12 * c.cost_stack);
  EXPECT_NEAR(c.cost_compressed_residual_only, c.cost_stack, 1e-12 * c.cost_stack);
}

TEST(CompressedKeyframeFactor, FullRankStackByCholeskyWithAHuberOutlier) {
  // Ten samples over a 0.1 s keyframe (100 Hz): 60 rows of full rank 15.
  Stack s = MakeStack({0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09});
  const CompressionCheck plain = Check(s, 4.0);
  // One sample 20 σ off in x: ‖r‖² ≈ 400 above the Huber scale² 16, so the
  // stack's rows carry the robust weight and its exact Jacobian.
  s.mocap[4].p_WM.x() += 20e-3;
  const CompressionCheck robust = Check(s, 4.0);
  EXPECT_EQ(robust.rows, 60);
  EXPECT_TRUE(plain.by_cholesky);
  EXPECT_TRUE(robust.by_cholesky);
  // The Huber branch weights the outlier: ½ρ(s) = ½(8√s − 16) ≈ 72 at
  // √s ≈ 20 ± 1.2, where the quadratic would give ½s ≈ 200.
  EXPECT_GT(robust.cost_stack - plain.cost_stack, 60.0);
  EXPECT_LT(robust.cost_stack - plain.cost_stack, 80.0);
  ExpectSameNormalEquations(plain);
  ExpectSameNormalEquations(robust);
}

TEST(CompressedKeyframeFactor, StackOfFewerThanFifteenRowsByQr) {
  // Two samples: 12 rows, JᵀJ of rank ≤ 12 (the square root keeps 12 rows
  // of R and the rest of r in the last entry).
  const CompressionCheck c = Check(MakeStack({0.02, 0.07}), 4.0);
  EXPECT_EQ(c.rows, 12);
  EXPECT_FALSE(c.by_cholesky);
  ExpectSameNormalEquations(c);
}

TEST(CompressedKeyframeFactor, RankDeficientStackByQr) {
  // Three samples at the keyframe's instant: 18 rows, but v and b do not
  // enter (Δt = 0) and q, p only do: rank 6 of 15.
  const CompressionCheck c = Check(MakeStack({0.0, 0.0, 0.0}), 4.0);
  EXPECT_EQ(c.rows, 18);
  EXPECT_FALSE(c.by_cholesky);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(c.JtJ_stack);
  EXPECT_LT(eig.eigenvalues()[8], 1e-12 * eig.eigenvalues()[14]);  // rank ≤ 6
  ExpectSameNormalEquations(c);
}

}  // namespace
}  // namespace feeler::estimation
