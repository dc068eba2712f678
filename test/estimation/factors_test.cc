#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "feeler/common/so3.h"
#include "feeler/config/system_config.h"
#include "feeler/estimation/factor_check.h"
#include "feeler/model/rod.h"

namespace feeler::estimation {
namespace {

// A constant-rate turn with a climb and a sway, sampled at 100 Hz: enough to
// make every term of the factors non-zero.
struct Motion {
  Eigen::Vector3d w_B{0.1, -0.05, 0.3};
  Eigen::Matrix3d R0 = Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -1, 0.4).normalized())
                           .toRotationMatrix();
  Eigen::Matrix3d R(double t) const {
    return R0 * common::so3::ExpMatrix<double>(w_B * t);
  }
  Eigen::Vector3d p(double t) const {
    return Eigen::Vector3d(0.2 * std::sin(t), 0.1 * t * t, -0.5 - 0.05 * t);
  }
  Eigen::Vector3d v(double t) const {
    return Eigen::Vector3d(0.2 * std::cos(t), 0.2 * t, -0.05);
  }
  Eigen::Vector3d a(double t) const {
    return Eigen::Vector3d(-0.2 * std::sin(t), 0.2, 0.0);
  }
  KeyframeState State(double t, const ImuBias& bias) const {
    KeyframeState s;
    s.stamp_ns = std::llround(t * 1e9);
    s.q_WB = Eigen::Quaterniond(R(t));
    s.p_WB = p(t);
    s.v_WB = v(t);
    s.bias = bias;
    return s;
  }
  std::vector<ImuSample> Samples(double t_end, const ImuBias& bias) const {
    std::vector<ImuSample> out;
    for (int k = 0; k <= std::lround(t_end * 100); ++k) {
      const double t = k * 0.01;
      ImuSample s;
      s.stamp_ns = k * 10'000'000LL;
      s.w_B_rad_s = w_B + bias.gyro_rad_s;
      s.f_B_m_s2 = R(t).transpose() * (a(t) - GravityInW()) + bias.accel_m_s2;
      out.push_back(s);
    }
    return out;
  }
};

ImuBias Bias() {
  ImuBias b;
  b.gyro_rad_s = Eigen::Vector3d(0.003, -0.002, 0.004);
  b.accel_m_s2 = Eigen::Vector3d(0.05, -0.03, 0.02);
  return b;
}

// Fourth-order central differences with steps of 1e-4 (factor_check.cc) are
// accurate to ~1e-8 relative for these residuals; 1e-6 leaves margin for
// entries that are sums of larger terms.
constexpr double kPrecision = 1e-6;

TEST(ImuFactor, JacobiansMatchNumericDifferencesAndResidualIsSmallAtTheTruth) {
  const Motion m;
  const ImuBias bias = Bias();
  const std::vector<ImuSample> samples = m.Samples(1.0, bias);
  // Linearised at a bias 5e-3 rad/s, 0.05 m/s² off the truth, so that the
  // bias correction is exercised.
  ImuBias bar = bias;
  bar.gyro_rad_s += Eigen::Vector3d::Constant(5e-3);
  bar.accel_m_s2 -= Eigen::Vector3d::Constant(0.05);
  ImuPreintegration pre(ImuNoise(), bar);
  pre.IntegrateSamples(samples, 200'000'000, 300'000'000);
  const KeyframeState i = m.State(0.2, bias), j = m.State(0.3, bias);
  const JacobianCheck c = CheckImuFactor(pre, i, j, kPrecision);
  EXPECT_TRUE(c.ok) << c.error_log;
  EXPECT_LT(c.max_relative_error, kPrecision);
  ASSERT_EQ(c.residual.size(), 9);
  // Noise-free samples at the true states: what is left is the interpolation
  // error and the second-order bias correction, well under one standard
  // deviation of the preintegrated noise (whitened norm < 0.5).
  EXPECT_LT(c.residual.norm(), 0.5) << c.residual.transpose();
  // A velocity 1 mm/s off is several standard deviations (the check sees it).
  KeyframeState j_off = j;
  j_off.v_WB.x() += 1e-3;
  EXPECT_GT(CheckImuFactor(pre, i, j_off, kPrecision).residual.norm(), 3.0);
}

// The analytic Jacobians away from the truth, where J_r⁻¹(r_ΔR) and the bias
// correction's J_r are far from the identity: both keyframes turned by 0.3
// rad, the biases off by 0.02 rad/s and 0.2 m/s², the velocities and the
// positions off by 0.1 m/s and 0.05 m.
TEST(ImuFactor, JacobiansMatchNumericDifferencesAwayFromTheTruth) {
  const Motion m;
  const ImuBias bias = Bias();
  const std::vector<ImuSample> samples = m.Samples(1.0, bias);
  ImuPreintegration pre(ImuNoise(), bias);
  pre.IntegrateSamples(samples, 200'000'000, 300'000'000);
  KeyframeState i = m.State(0.2, bias), j = m.State(0.3, bias);
  i.q_WB = common::so3::Exp<double>(Eigen::Vector3d(0.3, -0.1, 0.2)) * i.q_WB;
  j.q_WB = common::so3::Exp<double>(Eigen::Vector3d(-0.2, 0.25, 0.1)) * j.q_WB;
  i.bias.gyro_rad_s += Eigen::Vector3d(0.02, -0.01, 0.015);
  i.bias.accel_m_s2 += Eigen::Vector3d(-0.2, 0.1, 0.15);
  i.v_WB += Eigen::Vector3d(0.1, -0.05, 0.02);
  j.v_WB -= Eigen::Vector3d(0.03, 0.1, -0.04);
  i.p_WB += Eigen::Vector3d(0.05, 0.02, -0.03);
  j.p_WB -= Eigen::Vector3d(-0.01, 0.05, 0.02);
  const JacobianCheck c = CheckImuFactor(pre, i, j, kPrecision);
  EXPECT_TRUE(c.ok) << c.error_log;
  EXPECT_LT(c.max_relative_error, kPrecision);
  // Far from the truth indeed: the rotation residual alone is 0.3 rad over a
  // σ of ~2e-5 rad.
  EXPECT_GT(c.residual.norm(), 1e3);
}

TEST(BiasWalkFactor, JacobiansMatchNumericDifferencesAndWhitenByTheWalk) {
  const Motion m;
  const KeyframeState i = m.State(0.2, Bias());
  KeyframeState j = m.State(0.3, Bias());
  ImuNoise noise;
  j.bias.gyro_rad_s.x() += noise.gyro_bias_walk_rad_s2_sqrt_s * std::sqrt(0.1);  // 1σ
  const JacobianCheck c = CheckBiasWalkFactor(0.1, noise, i, j, kPrecision);
  EXPECT_TRUE(c.ok) << c.error_log;
  ASSERT_EQ(c.residual.size(), 6);
  EXPECT_NEAR(c.residual[0], 1.0, 1e-9);
  EXPECT_NEAR(c.residual.tail<5>().norm(), 0.0, 1e-12);
}

TEST(MocapFactor, JacobiansMatchNumericDifferencesThroughPropagationAndLeverArm) {
  const Motion m;
  const ImuBias bias = Bias();
  const std::vector<ImuSample> samples = m.Samples(1.0, bias);
  const Eigen::Vector3d p_BM(0.05, -0.02, 0.15);
  const double t_i = 0.4, t = 0.43;  // the sample 30 ms after the keyframe
  ImuPreintegration to_sample(ImuNoise(), bias);
  to_sample.IntegrateSamples(samples, std::llround(t_i * 1e9), std::llround(t * 1e9));
  MocapSample s;
  s.q_WM = Eigen::Quaterniond(m.R(t));
  s.p_WM = m.p(t) + m.R(t) * p_BM;
  const KeyframeState i = m.State(t_i, bias);
  const JacobianCheck c = CheckMocapFactor(to_sample, s, p_BM, 1e-3, 2e-3, i, kPrecision);
  EXPECT_TRUE(c.ok) << c.error_log;
  ASSERT_EQ(c.residual.size(), 6);
  // Exact sample of the true pose: residual ≈ 0 (interpolation error of the
  // 30 ms propagation ≪ 1e-6 m, so whitened < 1e-2).
  EXPECT_LT(c.residual.norm(), 1e-2) << c.residual.transpose();
  // The lever arm is applied in B: the wrong sign costs 2 |p_BM| / σ.
  const JacobianCheck wrong =
      CheckMocapFactor(to_sample, s, -p_BM, 1e-3, 2e-3, i, kPrecision);
  EXPECT_NEAR(wrong.residual.tail<3>().norm(), 2 * p_BM.norm() / 1e-3, 1.0);
  // At the keyframe itself (no propagation) v and b have zero Jacobians and
  // the check still holds.
  ImuPreintegration empty(ImuNoise(), bias);
  MocapSample at_i;
  at_i.q_WM = i.q_WB;
  at_i.p_WM = i.p_WB + m.R(t_i) * p_BM;
  const JacobianCheck c0 = CheckMocapFactor(empty, at_i, p_BM, 1e-3, 2e-3, i, kPrecision);
  EXPECT_TRUE(c0.ok) << c0.error_log;
  EXPECT_LT(c0.residual.norm(), 1e-9);
}

TEST(DepthFactor, JacobiansMatchNumericDifferencesAndDepthIsMinusZ) {
  const Motion m;
  const ImuBias bias = Bias();
  const std::vector<ImuSample> samples = m.Samples(1.0, bias);
  ImuPreintegration to_sample(ImuNoise(), bias);
  to_sample.IntegrateSamples(samples, 500'000'000, 540'000'000);
  DepthSample d;
  d.depth_m = -m.p(0.54).z();
  ASSERT_GT(d.depth_m, 0.5);
  const KeyframeState i = m.State(0.5, bias);
  const JacobianCheck c = CheckDepthFactor(to_sample, d, 0.004, i, kPrecision);
  EXPECT_TRUE(c.ok) << c.error_log;
  ASSERT_EQ(c.residual.size(), 1);
  EXPECT_LT(std::abs(c.residual[0]), 1e-3);
  d.depth_m += 0.004;  // 1σ deeper than the body: residual −1
  EXPECT_NEAR(CheckDepthFactor(to_sample, d, 0.004, i, kPrecision).residual[0], -1.0,
              1e-3);
}

TEST(KeyframeMeasurementsFactor, StackedMocapSamplesEqualOneBlockPerSampleAndTheirLoss) {
  const Motion m;
  const ImuBias bias = Bias();
  const std::vector<ImuSample> samples = m.Samples(1.0, bias);
  const Eigen::Vector3d p_BM(0.05, -0.02, 0.15);
  const double t_i = 0.4;
  const KeyframeState i = m.State(t_i, bias);
  std::vector<ImuPreintegration> to_sample;
  std::vector<MocapSample> mocap;
  for (double dt : {0.0, 0.01, 0.02, 0.03}) {
    const double t = t_i + dt;
    to_sample.emplace_back(ImuNoise(), bias);
    to_sample.back().IntegrateSamples(samples, std::llround(t_i * 1e9),
                                      std::llround(t * 1e9));
    MocapSample s;
    // Off the truth by ~1–3 σ, so that every residual is non-zero.
    s.q_WM = Eigen::Quaterniond(
        m.R(t) * common::so3::ExpMatrix<double>(Eigen::Vector3d(2e-3, -3e-3, 1e-3 * dt)));
    s.p_WM = m.p(t) + m.R(t) * p_BM + Eigen::Vector3d(1e-3, -2e-3, 3e-3 * dt);
    mocap.push_back(s);
  }
  // One sample 20 σ off along x: above the Huber scale 4 (‖r‖² ≈ 400 > 16).
  mocap[2].p_WM.x() += 20e-3;
  const double kScale = 4.0;
  const JacobianCheck plain =
      CheckStackedMocapFactor(to_sample, mocap, p_BM, 1e-3, 2e-3, 0.0, i, kPrecision);
  EXPECT_TRUE(plain.ok) << plain.error_log;
  const JacobianCheck robust =
      CheckStackedMocapFactor(to_sample, mocap, p_BM, 1e-3, 2e-3, kScale, i, kPrecision);
  EXPECT_TRUE(robust.ok) << robust.error_log;
  ASSERT_EQ(plain.residual.size(), 24);
  ASSERT_EQ(robust.residual.size(), 24);
  for (int s = 0; s < 4; ++s) {
    const JacobianCheck one =
        CheckMocapFactor(to_sample[static_cast<size_t>(s)], mocap[static_cast<size_t>(s)],
                         p_BM, 1e-3, 2e-3, i, kPrecision);
    // Stacking evaluates the same code on the same inputs: equal to rounding.
    EXPECT_LT((plain.residual.segment<6>(6 * s) - one.residual).norm(), 1e-9) << s;
    // Each sample's squared residual is its Huber ρ(‖r‖²), as with one
    // robust block per sample: ρ(x) = x below 16, 2·4·√x − 16 above.
    const double x = one.residual.squaredNorm();
    const double rho =
        x <= kScale * kScale ? x : 2.0 * kScale * std::sqrt(x) - kScale * kScale;
    EXPECT_NEAR(robust.residual.segment<6>(6 * s).squaredNorm(), rho, 1e-9 * rho) << s;
    if (s == 2) EXPECT_GT(x, 100.0);  // the outlier is above the scale
    if (s != 2) EXPECT_LT(x, kScale * kScale) << s;
  }
}

// With the patch's offset at W's origin and at a patch centre o: d at o is
// the plane's offset at W's origin less nᵀ o, so the residual and every
// Jacobian but the normal's equal ContactFactor's (at d + nᵀ o); the
// normal's, (p_WT − o)ᵀ / σ, against numeric differences.
// The contact factors' probe: the rod with large deflection and the tip
// sphere, an anchor, the IMU from 0.4 s to the contact's instant at 0.43 s,
// and the keyframe at the truth and away from it (bias and velocity off).
struct ContactProbe {
  ContactProbe() : rod(c.rod, c.tip, c.model), to_sample(ImuNoise(), bias) {
    to_sample.IntegrateSamples(m.Samples(1.0, bias), 400'000'000, 430'000'000);
    off.v_WB += Eigen::Vector3d(0.02, -0.01, 0.03);
    off.bias.gyro_rad_s += Eigen::Vector3d(2e-3, 1e-3, -3e-3);
    off.bias.accel_m_s2 += Eigen::Vector3d(0.05, -0.02, 0.01);
  }
  static config::SystemConfig Config() {
    config::SystemConfig c;
    c.model.large_deflection.enabled = true;
    c.model.tip_sphere_radius.enabled = true;
    return c;
  }
  const config::SystemConfig c = Config();
  const Motion m;
  const ImuBias bias = Bias();
  const model::RodStatics rod;
  const Eigen::Vector3d p_BA{0.25, 0.0, -0.1};
  ImuPreintegration to_sample;
  KeyframeState off = m.State(0.4, bias);
};

TEST(PlaneContactFactor, EqualsTheContactFactorThroughTheModelWithNumericJacobians) {
  const ContactProbe probe;
  const model::RodStatics& rod = probe.rod;
  const Eigen::Vector3d& p_BA = probe.p_BA;
  const Motion& m = probe.m;
  const ImuBias& bias = probe.bias;
  const ImuPreintegration& to_sample = probe.to_sample;
  const KeyframeState& off = probe.off;
  // At the truth and away from it, at a small and a large deflection.
  const Eigen::Vector3d n(0.3, -0.9, 0.2);
  for (const Eigen::Vector3d& centre :
       {Eigen::Vector3d::Zero().eval(), Eigen::Vector3d(0.9, -0.3, -0.6)}) {
    SCOPED_TRACE(centre.transpose());
    const double d = -0.4;                                   // at the centre
    const double d_origin = d + n.normalized().dot(centre);  // at W's origin
    for (const KeyframeState& i : {m.State(0.4, bias), off}) {
      for (double psi : {0.02, 0.3}) {
        SCOPED_TRACE(psi);
        const JacobianCheck plane =
            CheckPlaneContactFactor(to_sample, &rod.model(), p_BA, -0.7, psi,
                                    rod.tip_radius(), 1e-3, i, n, d, kPrecision, centre);
        const JacobianCheck model =
            CheckContactFactor(to_sample, &rod.model(), p_BA, -0.7, psi, rod.tip_radius(),
                               1e-3, i, n, d_origin, kPrecision);
        // Analytic against central differences (all blocks, the normal's
        // included): to the check's 1e-6 relative.
        EXPECT_TRUE(plane.ok) << plane.error_log;
        EXPECT_LT(plane.max_relative_error, kPrecision);
        ASSERT_EQ(plane.residual.size(), 1);
        ASSERT_EQ(model.residual.size(), 1);
        // The same point and plane in another order of operations: equal to
        // rounding of a residual ~1e3 (whitened by 1 mm).
        EXPECT_NEAR(plane.residual[0], model.residual[0],
                    1e-9 * std::abs(model.residual[0]));
        EXPECT_GT(std::abs(plane.residual[0]), 1.0);  // a non-trivial probe
        // Its analytic Jacobians equal those of automatic differentiation
        // through the model, in the same tangent spaces (Ceres' quaternion and
        // sphere manifolds): to rounding of entries up to ~1e3. The normal's
        // (block 4) only at o = 0: elsewhere it is (p_WT − o)ᵀ / σ, not p_WTᵀ / σ.
        ASSERT_EQ(plane.jacobians.size(), 6u);
        ASSERT_EQ(model.jacobians.size(), 6u);
        for (size_t b = 0; b < 6; ++b) {
          if (b == 4 && !centre.isZero()) {
            // ∂r/∂n differs by −oᵀ / σ on the sphere's tangent: non-zero.
            EXPECT_GT((plane.jacobians[b] - model.jacobians[b]).cwiseAbs().maxCoeff(),
                      1.0);
            continue;
          }
          const double scale = std::max(1.0, model.jacobians[b].cwiseAbs().maxCoeff());
          EXPECT_LT((plane.jacobians[b] - model.jacobians[b]).cwiseAbs().maxCoeff(),
                    1e-9 * scale)
              << "block " << b << "\n"
              << plane.jacobians[b] << "\n"
              << model.jacobians[b];
        }
      }
    }
  }
}

TEST(FixedPlaneContactFactor, JacobiansMatchNumericDifferences) {
  const ContactProbe probe;
  const model::RodStatics& rod = probe.rod;
  const Eigen::Vector3d& p_BA = probe.p_BA;
  const Motion& m = probe.m;
  const ImuBias& bias = probe.bias;
  const ImuPreintegration& to_sample = probe.to_sample;
  const KeyframeState& off = probe.off;
  const Eigen::Vector3d n = Eigen::Vector3d(0.3, -0.9, 0.2).normalized();
  for (const KeyframeState& i : {m.State(0.4, bias), off}) {
    for (double psi : {0.02, 0.3}) {
      // Angle variances large enough that σ's dependence on the attitude is
      // a large part of the Jacobian (≈ 1 mm of σ from each).
      const JacobianCheck f = CheckFixedPlaneContactFactor(
          to_sample, &rod.model(), p_BA, -0.7, psi, rod.tip_radius(), n, -0.4, 4e-6, 4e-6,
          1e-7, i, kPrecision);
      EXPECT_TRUE(f.ok) << f.error_log;
      EXPECT_LT(f.max_relative_error, kPrecision);
      ASSERT_EQ(f.residual.size(), 1);
      EXPECT_GT(std::abs(f.residual[0]), 1.0);  // a non-trivial probe
    }
  }
}

// The cause of the mocap-free window's yaw drift (pool_wall_long: −7° in
// 180 s, −54° in 600 s with the contacts at their own σ): a wall followed at
// a constant distance is touched at one chord angle, so that the contacts
// measure the wall-normal position and the yaw almost only in one
// combination; along the other one, w (the yaw turned with the position
// moved to keep the noise-free contact on the wall), the contacts carry
// information only through the noise of θ and ψ. The score there, Σ r ∂r/∂w
// at the true state, must have zero mean, or the least squares walks along w.
// With σ frozen at the noise-free attitude it has not: E[e ∂e/∂w] =
// Σ_angles s s′ var ≠ 0 (s = n·R ∂p_BT/∂angle, s′ its change along w); with σ
// at the state the term −e²σ′/σ³ cancels it. The wall x = 1 m as in
// pool_wall_long (heading +y, the rod on the right at θ = −0.85 rad), the
// angles' noise of the simulator (ψ 1.8 mrad: the FT's 1e-3 N·m over c =
// 0.552 N·m/rad; θ 0.5 mrad) and a white rest of 0.3 mm, as the factor's σ
// assumes, 20000 contacts (seed 7). Bounds: 3 SE (a zero-mean score exceeds
// it with probability 0.3 %) and, for the frozen σ, 10 SE.
TEST(FixedPlaneContactFactor, ScoreAlongTheWeaklyObservedYawHasZeroMeanUnderAngleNoise) {
  config::SystemConfig c;
  const model::RodStatics rod(c.rod, c.tip, c.model);
  const Eigen::Vector3d p_BA(0.3, 0.0, 0.0);
  const double theta = -0.85, psi = 0.03;
  const double theta_var = 0.5e-3 * 0.5e-3, psi_var = 1.8e-3 * 1.8e-3, rest_var = 9e-8;
  KeyframeState i;
  i.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  i.p_WB = Eigen::Vector3d(0.58, 0.0, -0.5);
  i.v_WB.setZero();
  const ImuPreintegration to_sample{ImuNoise(), ImuBias()};  // the keyframe's instant
  const Eigen::Vector3d n(-1.0, 0.0, 0.0);
  const Eigen::Vector3d p_WT = rod.model().TipPositionInW<double>(
      i.q_WB.toRotationMatrix(), i.p_WB, p_BA, theta, psi);
  const double d = n.dot(p_WT) - rod.tip_radius();  // the tip on the wall
  // The noise-free contact: its Jacobians give w (tangent δ of Ceres'
  // quaternion, a turn of 2δ in W; the position along n).
  const JacobianCheck truth = CheckFixedPlaneContactFactor(
      to_sample, &rod.model(), p_BA, theta, psi, rod.tip_radius(), n, d, theta_var,
      psi_var, rest_var, i, kPrecision);
  ASSERT_TRUE(truth.ok) << truth.error_log;
  ASSERT_NEAR(truth.residual[0], 0.0, 1e-6);
  const double J_yaw = truth.jacobians[0](0, 2), J_n = truth.jacobians[1].row(0).dot(n);
  const double sigma0 = 1.0 / J_n;  // ∂e/∂(n·p) = 1
  const double along_n = -J_yaw / J_n;
  auto score_mean_over_se = [&](bool frozen) {
    std::mt19937 rng(7);
    std::normal_distribution<double> e_theta(0.0, std::sqrt(theta_var)),
        e_psi(0.0, std::sqrt(psi_var)), e_rest(0.0, std::sqrt(rest_var));
    constexpr int kContacts = 20000;
    double sum = 0.0, sum2 = 0.0;
    for (int k = 0; k < kContacts; ++k) {
      const double th = theta + e_theta(rng), ps = psi + e_psi(rng);
      const JacobianCheck f = CheckFixedPlaneContactFactor(
          to_sample, &rod.model(), p_BA, th, ps, rod.tip_radius(), n, d + e_rest(rng),
          frozen ? 0.0 : theta_var, frozen ? 0.0 : psi_var,
          frozen ? sigma0 * sigma0 : rest_var, i, 1.0);
      const double g =
          f.residual[0] * (f.jacobians[0](0, 2) + along_n * f.jacobians[1].row(0).dot(n));
      sum += g;
      sum2 += g * g;
    }
    const double mean = sum / kContacts;
    const double se = std::sqrt((sum2 / kContacts - mean * mean) / kContacts);
    return mean / se;
  };
  const double at_state = score_mean_over_se(false), frozen = score_mean_over_se(true);
  std::printf("score along w, mean / SE: σ at the state %.2f, σ frozen %.2f\n", at_state,
              frozen);
  EXPECT_LT(std::abs(at_state), 3.0);
  EXPECT_GT(std::abs(frozen), 10.0);
}

}  // namespace
}  // namespace feeler::estimation
