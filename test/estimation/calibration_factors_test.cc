// The motion-capture factor with the lever arm as a parameter block
// (MocapFactor::WithLeverArmBlock, src/estimation/factors.h), the one factor
// that serves both the plain smoother and the lever-arm calibration.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <vector>

#include "feeler/estimation/factor_check.h"

namespace feeler::estimation {
namespace {

// Analytic against central differences, per entry relative to max(|J|, 1)
// (the residuals are whitened: entries of order 1/σ = 1e3); 1e-6 as the
// other factors' checks (factors_test.cc).
constexpr double kPrecision = 1e-6;

TEST(MocapFactor, LeverArmBlockMatchesTheFixedLeverArmAndItsJacobians) {
  // A keyframe turning and accelerating, 30 ms of constant IMU samples to the
  // motion-capture sample.
  KeyframeState i;
  i.stamp_ns = 400'000'000;
  i.q_WB = Eigen::Quaterniond(
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -0.3, 1.0).normalized()));
  i.p_WB = Eigen::Vector3d(0.6, -0.4, -0.5);
  i.v_WB = Eigen::Vector3d(0.08, 0.03, -0.01);
  i.bias.gyro_rad_s = Eigen::Vector3d(0.002, -0.001, 0.003);
  i.bias.accel_m_s2 = Eigen::Vector3d(0.02, 0.01, -0.03);
  std::vector<ImuSample> samples;
  for (int k = 0; k <= 10; ++k) {
    ImuSample s;
    s.stamp_ns = i.stamp_ns + k * 5'000'000;
    s.w_B_rad_s = Eigen::Vector3d(0.05, -0.1, 0.4);
    s.f_B_m_s2 = Eigen::Vector3d(0.3, -0.2, 9.81);
    samples.push_back(s);
  }
  ImuPreintegration to_sample(ImuNoise(), i.bias);
  to_sample.IntegrateSamples(samples, i.stamp_ns, i.stamp_ns + 30'000'000);
  const Eigen::Vector3d p_BM(0.05, 0.02, 0.03);
  MocapSample m;
  m.q_WM = Eigen::Quaterniond(Eigen::AngleAxisd(0.71, Eigen::Vector3d::UnitZ()));
  m.p_WM = Eigen::Vector3d(0.61, -0.39, -0.47);
  const JacobianCheck block =
      CheckMocapFactorLeverArmBlock(to_sample, m, p_BM, 1e-3, 2e-3, i, kPrecision);
  EXPECT_TRUE(block.ok) << block.error_log;
  EXPECT_LT(block.max_relative_error, kPrecision);
  // The same residual as the factor with p_BM fixed (one code path: to
  // rounding).
  const JacobianCheck fixed =
      CheckMocapFactor(to_sample, m, p_BM, 1e-3, 2e-3, i, kPrecision);
  ASSERT_EQ(block.residual.size(), 6);
  ASSERT_EQ(fixed.residual.size(), 6);
  EXPECT_LT((block.residual - fixed.residual).norm(), 1e-12);
  // The residual depends on the block: another lever arm moves r_p by R Δ/σ.
  const JacobianCheck other = CheckMocapFactorLeverArmBlock(
      to_sample, m, p_BM + Eigen::Vector3d(0.001, 0, 0), 1e-3, 2e-3, i, kPrecision);
  EXPECT_NEAR((other.residual - block.residual).tail<3>().norm(), 1.0, 1e-9);
}

}  // namespace
}  // namespace feeler::estimation
