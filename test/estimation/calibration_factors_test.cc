// The motion-capture factor with the lever arm as a parameter block
// (MocapFactor::WithLeverArmBlock, src/estimation/factors.h), the one factor
// that serves both the plain smoother and the lever-arm calibration; the
// calibrated contact factor's analytic Jacobians; the lever arm's compressed
// keyframe block (src/estimation/calibration_factors.h).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/estimation/factor_check.h"
#include "feeler/model/rod.h"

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

// A keyframe turning and accelerating, constant IMU samples from it.
struct Scene {
  KeyframeState i;
  std::vector<ImuSample> samples;
  Scene() {
    i.stamp_ns = 400'000'000;
    i.q_WB = Eigen::Quaterniond(
        Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -0.3, 1.0).normalized()));
    i.p_WB = Eigen::Vector3d(0.6, -0.4, -0.5);
    i.v_WB = Eigen::Vector3d(0.08, 0.03, -0.01);
    i.bias.gyro_rad_s = Eigen::Vector3d(0.002, -0.001, 0.003);
    i.bias.accel_m_s2 = Eigen::Vector3d(0.02, 0.01, -0.03);
    for (int k = 0; k <= 20; ++k) {
      ImuSample s;
      s.stamp_ns = i.stamp_ns + k * 5'000'000;
      s.w_B_rad_s = Eigen::Vector3d(0.05, -0.1, 0.4);
      s.f_B_m_s2 = Eigen::Vector3d(0.3, -0.2, 9.81);
      samples.push_back(s);
    }
  }
  // Preintegrated from the keyframe to dt_ns after it, linearised at a bias
  // off the keyframe's (the first-order corrections are exercised).
  ImuPreintegration To(int64_t dt_ns) const {
    ImuBias b = i.bias;
    b.gyro_rad_s += Eigen::Vector3d(1e-3, -2e-3, 5e-4);
    ImuPreintegration pre(ImuNoise(), b);
    pre.IntegrateSamples(samples, i.stamp_ns, i.stamp_ns + dt_ns);
    return pre;
  }
};

// The analytic calibrated contact factor against automatic differentiation
// of the same residual and against central differences, at the prior (s 1,
// τ 0, δθ 0) and away from it, at a small and a large deflection (the
// elastica's inverse and its local slope), with the Mz zero between knots,
// with the patch's offset at W's origin and at the patch's centre.
TEST(CalibratedContactFactor, AnalyticJacobiansEqualAutomaticDifferentiation) {
  config::SystemConfig c;
  const model::RodStatics rod(c.rod, c.tip, c.model);
  ASSERT_EQ(rod.model().parameters().chord, model::MeasurementModel::Chord::kElastica);
  const Scene scene;
  const ImuPreintegration to_sample = scene.To(30'000'000);
  const Eigen::Vector3d p_BA(0.25, 0.0, -0.1), gyro(0.05, -0.1, 0.4);
  const Eigen::Vector3d n(0.3, -0.9, 0.2);
  for (const Eigen::Vector3d& centre :
       {Eigen::Vector3d::Zero().eval(), Eigen::Vector3d(0.9, -0.3, -0.6)})
    for (const Eigen::Vector3d& cal :
         {Eigen::Vector3d(0.0, 1.0, 0.0), Eigen::Vector3d(0.004, 1.08, 0.012)}) {
      for (double psi : {0.02, 0.3}) {
        SCOPED_TRACE(psi);
        SCOPED_TRACE(centre.transpose());
        const double stiffness = rod.stiffness();
        const JacobianCheck analytic = CheckCalibratedContactFactor(
            to_sample, &rod.model(), p_BA, gyro, -0.7, psi, stiffness, 0.3,
            rod.tip_radius(), 1e-3, scene.i, n, -0.4, cal, 2e-3, -1e-3, false, kPrecision,
            centre);
        const JacobianCheck automatic = CheckCalibratedContactFactor(
            to_sample, &rod.model(), p_BA, gyro, -0.7, psi, stiffness, 0.3,
            rod.tip_radius(), 1e-3, scene.i, n, -0.4, cal, 2e-3, -1e-3, true, kPrecision,
            centre);
        EXPECT_TRUE(analytic.ok) << analytic.error_log;
        EXPECT_TRUE(automatic.ok) << automatic.error_log;
        ASSERT_EQ(analytic.residual.size(), 1);
        ASSERT_EQ(automatic.residual.size(), 1);
        EXPECT_GT(std::abs(analytic.residual[0]), 1.0);  // a non-trivial probe
        // The same residual in another order of operations: to rounding of a
        // residual ~1e2–1e3 (whitened by 1 mm).
        EXPECT_NEAR(analytic.residual[0], automatic.residual[0],
                    1e-9 * std::abs(automatic.residual[0]));
        // Equal Jacobians in the tangent spaces, to rounding of entries up to
        // ~1e5 (∂r/∂b: 1/(c σ)).
        ASSERT_EQ(analytic.jacobians.size(), 9u);
        ASSERT_EQ(automatic.jacobians.size(), 9u);
        for (size_t b = 0; b < 9; ++b) {
          const double scale =
              std::max(1.0, automatic.jacobians[b].cwiseAbs().maxCoeff());
          EXPECT_LT(
              (analytic.jacobians[b] - automatic.jacobians[b]).cwiseAbs().maxCoeff(),
              1e-9 * scale)
              << "block " << b << "\n"
              << analytic.jacobians[b] << "\n"
              << automatic.jacobians[b];
        }
      }
    }
}

// A keyframe's lever-arm motion-capture and depth samples as one compressed
// block: the Gauss–Newton matrix, the gradient and the cost of the samples
// as their own blocks, the lever arm's columns included. Without a Huber
// loss all three to rounding (relative 1e-9 of the largest entry, ~1e7 in
// H); with a Huber scale that samples exceed (their position residuals here
// are tens of σ), the cost and the gradient of the robust cost (ρ'(s) Jᵀr).
TEST(LeverArmKeyframeFactor, EqualsTheSamplesAsTheirOwnFactors) {
  const Scene scene;
  const Eigen::Vector3d p_BM(0.05, 0.02, 0.03);
  std::vector<ImuPreintegration> mocap_to, depth_to;
  std::vector<MocapSample> mocap;
  std::vector<DepthSample> depth;
  for (int s = 0; s < 10; ++s) {
    mocap_to.push_back(scene.To(s * 10'000'000));
    MocapSample m;
    m.q_WM = scene.i.q_WB *
             Eigen::Quaterniond(Eigen::AngleAxisd(0.002 * s, Eigen::Vector3d::UnitZ()));
    m.p_WM = scene.i.p_WB + Eigen::Vector3d(0.001 * s, -0.0005 * s, 0.02);
    mocap.push_back(m);
  }
  for (int s = 0; s < 2; ++s) {
    depth_to.push_back(scene.To(s * 50'000'000 + 5'000'000));
    DepthSample d;
    d.depth_m = 0.5 + 0.001 * s;
    depth.push_back(d);
  }
  double plain_cost = 0.0;
  for (double huber : {0.0, 5.0}) {
    SCOPED_TRACE(huber);
    NormalEquations stack, parts;
    ASSERT_TRUE(LeverArmKeyframeStackNormalEquations(mocap_to, mocap, depth_to, depth,
                                                     p_BM, 1e-3, 2e-3, 2e-3, huber,
                                                     scene.i, &stack, &parts));
    ASSERT_EQ(stack.H.rows(), 18);
    EXPECT_GT((parts.H.bottomRightCorner<3, 3>().norm()), 1e5);  // the lever arm's
    EXPECT_NEAR(stack.cost, parts.cost, 1e-9 * parts.cost);
    EXPECT_LT((stack.g - parts.g).cwiseAbs().maxCoeff(),
              1e-9 * parts.g.cwiseAbs().maxCoeff());
    if (huber == 0.0) {
      plain_cost = parts.cost;
      EXPECT_LT((stack.H - parts.H).cwiseAbs().maxCoeff(),
                1e-9 * parts.H.cwiseAbs().maxCoeff());
    } else {
      EXPECT_LT(parts.cost, 0.9 * plain_cost);  // the loss is active
    }
  }
}

// The normal equations of a keyframe with 10 motion-capture samples 10 ms
// apart (attitude turning by `turn_per_sample` rad about z, offsets
// alternating in sign: not a polynomial of the sample's instant) and 2
// depth samples, stacked and as separate factors; the motion capture's
// parts with the Huber scale `huber` (0: none).
void TenSampleKeyframe(const Scene& scene, double turn_per_sample, NormalEquations* stack,
                       NormalEquations* parts, double huber = 0.0) {
  const Eigen::Vector3d p_BM(0.05, 0.02, 0.03);
  std::vector<ImuPreintegration> mocap_to, depth_to;
  std::vector<MocapSample> mocap;
  std::vector<DepthSample> depth;
  for (int s = 0; s < 10; ++s) {
    mocap_to.push_back(scene.To(s * 10'000'000));
    MocapSample m;
    m.q_WM = scene.i.q_WB * Eigen::Quaterniond(Eigen::AngleAxisd(
                                turn_per_sample * s, Eigen::Vector3d::UnitZ()));
    const double sign = s % 2 == 0 ? 1.0 : -1.0;
    m.p_WM = scene.i.p_WB + Eigen::Vector3d(0.003 * sign, -0.002 * sign, 0.02);
    mocap.push_back(m);
  }
  for (int s = 0; s < 2; ++s) {
    depth_to.push_back(scene.To(s * 50'000'000 + 5'000'000));
    DepthSample d;
    d.depth_m = 0.5 + 0.001 * s;
    depth.push_back(d);
  }
  ASSERT_TRUE(LeverArmKeyframeStackNormalEquations(mocap_to, mocap, depth_to, depth, p_BM,
                                                   1e-3, 2e-3, 2e-3, huber, scene.i,
                                                   stack, parts));
}

// The stacked block gives the samples' H, g and cost to rounding (relative
// 1e-9 of the largest entry, as above).
void ExpectTheSamplesNormalEquations(const NormalEquations& stack,
                                     const NormalEquations& parts) {
  EXPECT_NEAR(stack.cost, parts.cost, 1e-9 * parts.cost);
  EXPECT_LT((stack.g - parts.g).cwiseAbs().maxCoeff(),
            1e-9 * parts.g.cwiseAbs().maxCoeff());
  EXPECT_LT((stack.H - parts.H).cwiseAbs().maxCoeff(),
            1e-9 * parts.H.cwiseAbs().maxCoeff());
}

// A keyframe turning at 2 rad/s: within its 90 ms of samples the lever arm's
// columns are the position, velocity and accelerometer-bias columns to
// second order in ωΔt, the rest ∝ (ωΔt)³ (0.18 rad here), so its last pivot
// is of order (ωΔt)⁶ ≈ 3e-5 of its diagonal, far above the 64 ε floor
// (≈ 1.4e-14): the square root comes from the normal equations (Cholesky,
// not the QR), and it gives the samples' H, g and cost to rounding, the
// residuals here tens of σ and not in the columns' span.
TEST(LeverArmKeyframeFactor, ATurningKeyframeTakesTheCholesky) {
  Scene scene;
  for (ImuSample& s : scene.samples) s.w_B_rad_s = Eigen::Vector3d(0.3, -0.5, 2.0);
  NormalEquations stack, parts;
  TenSampleKeyframe(scene, 0.02, &stack, &parts);
  if (HasFatalFailure()) return;
  EXPECT_TRUE(stack.by_cholesky);
  ExpectTheSamplesNormalEquations(stack, parts);
}

// The block's square root takes the motion-capture attitude rows (non-zero
// only in q's and the gyro bias's columns) apart, as a 6 × 6 share of H: on
// the turning keyframe above it gives the whole stack's RᵀR, Rᵀy and cost
// to rounding. Both are Cholesky square roots of the same H summed in
// another order: relative 1e-12 of the largest entry (the sums' rounding is
// ≈ 1e-15; the pivots here are far above the 64 ε floor). Without a Huber
// loss the 10 samples' 30 attitude rows are apart; with the Huber scale 5σ
// the rank-one Huber term fills the attitude rows of the 9 samples beyond it,
// and only the one sample within it keeps its 3 apart.
TEST(LeverArmKeyframeFactor, TheAttitudeRowsApartGiveTheWholeStacksSquareRoot) {
  Scene scene;
  for (ImuSample& s : scene.samples) s.w_B_rad_s = Eigen::Vector3d(0.3, -0.5, 2.0);
  for (double huber : {0.0, 5.0}) {
    SCOPED_TRACE(huber);
    NormalEquations stack, parts;
    TenSampleKeyframe(scene, 0.02, &stack, &parts, huber);
    if (HasFatalFailure()) return;
    EXPECT_TRUE(stack.by_cholesky);
    EXPECT_EQ(stack.attitude_rows, huber == 0.0 ? 30 : 3);
    EXPECT_LT(stack.split_H_difference, 1e-12);
    EXPECT_LT(stack.split_g_difference, 1e-12);
    // The factor's own H, g and cost, with the Huber weights, against the
    // weighted stack built apart (rounding of 10 samples' sums: 1e-12).
    EXPECT_LT(stack.weighted_H_difference, 1e-12);
    EXPECT_LT(stack.weighted_g_difference, 1e-12);
    EXPECT_LT(stack.weighted_cost_difference, 1e-12);
    // And the block's Evaluate (this path) the samples' own H, g and cost.
    EXPECT_NEAR(stack.cost, parts.cost, 1e-9 * parts.cost);
    EXPECT_LT((stack.g - parts.g).cwiseAbs().maxCoeff(),
              1e-9 * parts.g.cwiseAbs().maxCoeff());
    if (huber == 0.0) {
      EXPECT_LT((stack.H - parts.H).cwiseAbs().maxCoeff(),
                1e-9 * parts.H.cwiseAbs().maxCoeff());
    }
  }
}

// A keyframe that does not turn (the gyro reads its bias): the lever arm's
// columns are R_WB's constant times the position's, so the normal matrix's
// last pivots are rounding (far below the 64 ε floor) although there are
// enough rows (10 motion-capture samples and 2 depth samples, 32 rows); the
// square root is the QR's, and the block still gives the samples' H, g and
// cost to rounding.
TEST(LeverArmKeyframeFactor, AKeyframeThatDoesNotTurnTakesTheQr) {
  Scene scene;
  for (ImuSample& s : scene.samples) s.w_B_rad_s = scene.i.bias.gyro_rad_s;
  NormalEquations stack, parts;
  TenSampleKeyframe(scene, 0.0, &stack, &parts);
  if (HasFatalFailure()) return;
  EXPECT_FALSE(stack.by_cholesky);
  ExpectTheSamplesNormalEquations(stack, parts);
}

// A keyframe with fewer rows than the 18 columns (two motion-capture samples
// and a depth sample, 13 rows): the normal equations are singular, the
// square root is the QR's, and the block still gives the samples' H, g and
// cost to rounding (relative 1e-9 of the largest entry, as above).
TEST(LeverArmKeyframeFactor, FewerRowsThanColumnsTakeTheQr) {
  const Scene scene;
  const Eigen::Vector3d p_BM(0.05, 0.02, 0.03);
  std::vector<ImuPreintegration> mocap_to, depth_to;
  std::vector<MocapSample> mocap;
  std::vector<DepthSample> depth;
  for (int s = 0; s < 2; ++s) {
    mocap_to.push_back(scene.To(s * 40'000'000));
    MocapSample m;
    m.q_WM = scene.i.q_WB;
    m.p_WM = scene.i.p_WB + Eigen::Vector3d(0.001 * s, 0.0, 0.02);
    mocap.push_back(m);
  }
  depth_to.push_back(scene.To(20'000'000));
  DepthSample d;
  d.depth_m = 0.5;
  depth.push_back(d);
  NormalEquations stack, parts;
  ASSERT_TRUE(LeverArmKeyframeStackNormalEquations(mocap_to, mocap, depth_to, depth, p_BM,
                                                   1e-3, 2e-3, 2e-3, 0.0, scene.i, &stack,
                                                   &parts));
  EXPECT_FALSE(stack.by_cholesky);
  ExpectTheSamplesNormalEquations(stack, parts);
}
}  // namespace
}  // namespace feeler::estimation
