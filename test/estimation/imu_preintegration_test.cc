#include "feeler/estimation/imu_preintegration.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "feeler/common/so3.h"

namespace feeler::estimation {
namespace {

// An analytic trajectory: a constant body rate (R_WB(t) = R0 Exp(ω t)) and a
// sinusoidal translation, p_WB(t) = (A sin Ωt, A cos Ωt − A, C sin 2Ωt).
struct Trajectory {
  Eigen::Vector3d w_B = Eigen::Vector3d(0.05, -0.03, 0.4);  // rad/s; mostly a turn
  double A_m = 0.3, C_m = 0.1, Omega_rad_s = 1.2;
  Eigen::Matrix3d R0 =
      Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();

  Eigen::Matrix3d R(double t) const {
    return R0 * common::so3::ExpMatrix<double>(w_B * t);
  }
  Eigen::Vector3d p(double t) const {
    const double s = Omega_rad_s * t;
    return Eigen::Vector3d(A_m * std::sin(s), A_m * std::cos(s) - A_m,
                           C_m * std::sin(2 * s));
  }
  Eigen::Vector3d v(double t) const {
    const double W = Omega_rad_s, s = W * t;
    return Eigen::Vector3d(A_m * W * std::cos(s), -A_m * W * std::sin(s),
                           2 * C_m * W * std::cos(2 * s));
  }
  Eigen::Vector3d a(double t) const {
    const double W = Omega_rad_s, s = W * t;
    return Eigen::Vector3d(-A_m * W * W * std::sin(s), -A_m * W * W * std::cos(s),
                           -4 * C_m * W * W * std::sin(2 * s));
  }
  // Specific force in B: R_WBᵀ (a − g).
  Eigen::Vector3d f_B(double t) const { return R(t).transpose() * (a(t) - GravityInW()); }

  std::vector<ImuSample> Samples(double t_end_s, double rate_hz,
                                 const ImuBias& bias) const {
    std::vector<ImuSample> out;
    const int n = static_cast<int>(std::lround(t_end_s * rate_hz));
    for (int k = 0; k <= n; ++k) {
      const double t = k / rate_hz;
      ImuSample s;
      s.stamp_ns = static_cast<int64_t>(std::llround(t * 1e9));
      s.w_B_rad_s = w_B + bias.gyro_rad_s;
      s.f_B_m_s2 = f_B(t) + bias.accel_m_s2;
      out.push_back(s);
    }
    return out;
  }
};

ImuBias SomeBias() {
  ImuBias b;
  b.gyro_rad_s = Eigen::Vector3d(0.01, -0.02, 0.005);
  b.accel_m_s2 = Eigen::Vector3d(0.1, 0.05, -0.08);
  return b;
}

TEST(ImuPreintegration, ConfigNoiseStdPerSampleBecomesADensity) {
  config::ImuConfig c;
  c.rate_hz = 100.0;
  c.gyro_noise_std_rad_s = 0.002;
  c.accel_noise_std_m_s2 = 0.02;
  const ImuNoise n = ImuNoise::FromConfig(c);
  EXPECT_NEAR(n.gyro_density_rad_s_sqrt_s, 0.0002, 1e-15);
  EXPECT_NEAR(n.accel_density_m_s2_sqrt_s, 0.002, 1e-15);
  EXPECT_EQ(n.gyro_bias_walk_rad_s2_sqrt_s, c.gyro_bias_walk_rad_s2);
  ImuNoise bad = n;
  bad.accel_density_m_s2_sqrt_s = -1.0;
  std::string error;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_NE(error.find("accel_density_m_s2_sqrt_s"), std::string::npos);
}

TEST(ImuPreintegration, PredictsTheTrueRelativeMotionOfAnAnalyticTrajectory) {
  const Trajectory tr;
  const ImuBias bias = SomeBias();
  const std::vector<ImuSample> samples = tr.Samples(3.0, 100.0, bias);
  // Keyframe intervals of 0.1 s (the keyframe rate) and a long one of 2 s.
  for (const auto& [t0, t1] : {std::pair{0.5, 0.6}, std::pair{1.0, 3.0}}) {
    ImuPreintegration pre(ImuNoise(), bias);
    pre.IntegrateSamples(samples, std::llround(t0 * 1e9), std::llround(t1 * 1e9));
    EXPECT_NEAR(pre.dt_s(), t1 - t0, 1e-12);
    Eigen::Matrix3d R_j;
    Eigen::Vector3d p_j, v_j;
    pre.Predict(tr.R(t0), tr.p(t0), tr.v(t0), bias, &R_j, &p_j, &v_j);
    const double rot_err =
        common::so3::LogMatrix<double>(tr.R(t1).transpose() * R_j).norm();
    const double v_err = (v_j - tr.v(t1)).norm();
    const double p_err = (p_j - tr.p(t1)).norm();
    // The rate is constant, so the rotation is exact to rounding. Force and
    // attitude are taken at each step's middle (midpoint rule): the local
    // error is ~|d²a/dt²| δt³ / 24 ≈ (|f||ω|² + |p⁗|) 1e-6 / 24 ≈ 1e-7 m/s per
    // step, so ~2e-5 m/s and m over 2 s (200 steps). Tolerances 1e-9 rad,
    // 1e-4 m/s, 1e-4 m (the Euler step of the paper misses by 1e-2 here).
    EXPECT_LT(rot_err, 1e-9) << t0;
    EXPECT_LT(v_err, 1e-4) << t0;
    EXPECT_LT(p_err, 1e-4) << t0;
    // Without the gravity term the prediction is off by ½ g T² (a check that
    // the test sees gravity at all).
    EXPECT_GT((p_j - 0.5 * GravityInW() * pre.dt_s() * pre.dt_s() - tr.p(t1)).norm(),
              0.4 * kGravity_m_s2 * pre.dt_s() * pre.dt_s());
  }
}

TEST(ImuPreintegration, RestGivesIdentityAndCancelsGravity) {
  std::vector<ImuSample> samples(101);
  for (int k = 0; k <= 100; ++k) {
    samples[k].stamp_ns = k * 10'000'000LL;
    samples[k].f_B_m_s2 = Eigen::Vector3d(0, 0, kGravity_m_s2);
  }
  ImuPreintegration pre;
  pre.IntegrateSamples(samples, 0, 1'000'000'000);
  Eigen::Matrix3d R_j;
  Eigen::Vector3d p_j, v_j;
  pre.Predict(Eigen::Matrix3d::Identity(), Eigen::Vector3d(1, 2, 3),
              Eigen::Vector3d::Zero(), ImuBias(), &R_j, &p_j, &v_j);
  EXPECT_LT((R_j - Eigen::Matrix3d::Identity()).norm(), 1e-15);
  EXPECT_LT((p_j - Eigen::Vector3d(1, 2, 3)).norm(), 1e-12);
  EXPECT_LT(v_j.norm(), 1e-12);
  EXPECT_EQ(pre.num_steps(), 100);
}

TEST(ImuPreintegration, WithoutCovarianceGivesTheSameMeasurementsAndBiasJacobians) {
  const Trajectory tr;
  const std::vector<ImuSample> samples = tr.Samples(1.0, 100.0, ImuBias());
  ImuPreintegration with(ImuNoise(), SomeBias()), without(ImuNoise(), SomeBias());
  without.Reset(SomeBias(), false);
  with.IntegrateSamples(samples, 100'000'000, 600'000'000);
  without.IntegrateSamples(samples, 100'000'000, 600'000'000);
  EXPECT_FALSE(without.with_covariance());
  // The same arithmetic, bit for bit: the covariance feeds nothing else.
  EXPECT_EQ(with.delta_R(), without.delta_R());
  EXPECT_EQ(with.delta_v(), without.delta_v());
  EXPECT_EQ(with.delta_p(), without.delta_p());
  EXPECT_EQ(with.dR_dbg(), without.dR_dbg());
  EXPECT_EQ(with.dp_dba(), without.dp_dba());
  EXPECT_EQ(without.covariance(), ImuPreintegration::Matrix9d::Zero());
  EXPECT_GT(with.covariance().trace(), 0.0);
  // Reset(bias) turns it back on.
  without.Reset(SomeBias());
  without.IntegrateSamples(samples, 100'000'000, 600'000'000);
  EXPECT_EQ(with.covariance(), without.covariance());
}

TEST(ImuPreintegration, BiasJacobiansMatchNumericDifferencesOfRePreintegration) {
  const Trajectory tr;
  const ImuBias b0 = SomeBias();
  const std::vector<ImuSample> samples = tr.Samples(1.0, 100.0, ImuBias());
  const int64_t t0 = 100'000'000, t1 = 600'000'000;  // 0.5 s, 50 samples
  ImuPreintegration pre(ImuNoise(), b0);
  pre.IntegrateSamples(samples, t0, t1);

  // Central differences, h = 1e-5: truncation O(h²) ~ 1e-10, rounding
  // ~ 1e-16 / 1e-5 = 1e-11; the analytic Jacobians are themselves first
  // order in the linearisation, so a step of 1e-5 leaves them exact to
  // ~1e-8 relative. Tolerance 1e-6 of the largest entry.
  const double h = 1e-5;
  Eigen::Matrix<double, 9, 6> J_num;
  for (int c = 0; c < 6; ++c) {
    ImuBias bp = b0, bm = b0;
    if (c < 3) {
      bp.gyro_rad_s[c] += h;
      bm.gyro_rad_s[c] -= h;
    } else {
      bp.accel_m_s2[c - 3] += h;
      bm.accel_m_s2[c - 3] -= h;
    }
    ImuPreintegration pp(ImuNoise(), bp), pm(ImuNoise(), bm);
    pp.IntegrateSamples(samples, t0, t1);
    pm.IntegrateSamples(samples, t0, t1);
    J_num.block<3, 1>(0, c) =
        (common::so3::LogMatrix<double>(pre.delta_R().transpose() * pp.delta_R()) -
         common::so3::LogMatrix<double>(pre.delta_R().transpose() * pm.delta_R())) /
        (2 * h);
    J_num.block<3, 1>(3, c) = (pp.delta_v() - pm.delta_v()) / (2 * h);
    J_num.block<3, 1>(6, c) = (pp.delta_p() - pm.delta_p()) / (2 * h);
  }
  Eigen::Matrix<double, 9, 6> J = Eigen::Matrix<double, 9, 6>::Zero();
  J.block<3, 3>(0, 0) = pre.dR_dbg();
  J.block<3, 3>(3, 0) = pre.dv_dbg();
  J.block<3, 3>(3, 3) = pre.dv_dba();
  J.block<3, 3>(6, 0) = pre.dp_dbg();
  J.block<3, 3>(6, 3) = pre.dp_dba();
  const double scale = J.cwiseAbs().maxCoeff();
  EXPECT_GT(scale, 0.1);  // the Jacobians are not trivially small
  EXPECT_LT((J - J_num).cwiseAbs().maxCoeff(), 1e-6 * scale) << "\nJ\n"
                                                             << J << "\nJ_num\n"
                                                             << J_num;

  // The first-order correction for a bias change of the size a smoother
  // meets (1e-3 rad/s, 1e-2 m/s²) leaves a second-order residual: under 1 %
  // of the change it corrects.
  ImuBias b1 = b0;
  b1.gyro_rad_s += Eigen::Vector3d(1e-3, -1e-3, 1e-3);
  b1.accel_m_s2 += Eigen::Vector3d(-1e-2, 1e-2, 1e-2);
  ImuPreintegration re(ImuNoise(), b1);
  re.IntegrateSamples(samples, t0, t1);
  const double dp_change = (re.delta_p() - pre.delta_p()).norm();
  const double dv_change = (re.delta_v() - pre.delta_v()).norm();
  const double dR_change =
      common::so3::LogMatrix<double>(pre.delta_R().transpose() * re.delta_R()).norm();
  EXPECT_LT((pre.CorrectedDeltaP(b1) - re.delta_p()).norm(), 0.01 * dp_change);
  EXPECT_LT((pre.CorrectedDeltaV(b1) - re.delta_v()).norm(), 0.01 * dv_change);
  EXPECT_LT(
      common::so3::LogMatrix<double>(pre.CorrectedDeltaR(b1).transpose() * re.delta_R())
          .norm(),
      0.01 * dR_change);
}

TEST(ImuPreintegration, CovarianceMatchesMonteCarloOfNoisyIntegrations) {
  const Trajectory tr;
  // Ten times the config's noise, so that the errors dominate rounding, yet
  // small enough for the linearisation (rotation errors ~ 1e-3 rad).
  ImuNoise noise;
  noise.gyro_density_rad_s_sqrt_s = 2e-3;
  noise.accel_density_m_s2_sqrt_s = 2e-2;
  const double dt = 0.01;
  const int steps = 50;  // 0.5 s
  ImuPreintegration clean(noise);
  for (int k = 0; k < steps; ++k) clean.Integrate(tr.w_B, tr.f_B(k * dt), dt);

  std::mt19937_64 rng(42);
  std::normal_distribution<double> n01;
  const double sg = noise.gyro_density_rad_s_sqrt_s / std::sqrt(dt);
  const double sa = noise.accel_density_m_s2_sqrt_s / std::sqrt(dt);
  const int trials = 4000;
  Eigen::Matrix<double, 9, 9> S = Eigen::Matrix<double, 9, 9>::Zero();
  double nees_sum = 0.0;
  const Eigen::Matrix<double, 9, 9> info = clean.covariance().inverse();
  for (int n = 0; n < trials; ++n) {
    ImuPreintegration noisy(noise);
    for (int k = 0; k < steps; ++k) {
      const Eigen::Vector3d ng(n01(rng), n01(rng), n01(rng));
      const Eigen::Vector3d na(n01(rng), n01(rng), n01(rng));
      noisy.Integrate(tr.w_B + sg * ng, tr.f_B(k * dt) + sa * na, dt);
    }
    Eigen::Matrix<double, 9, 1> e;
    e << common::so3::LogMatrix<double>(clean.delta_R().transpose() * noisy.delta_R()),
        noisy.delta_v() - clean.delta_v(), noisy.delta_p() - clean.delta_p();
    S += e * e.transpose();
    nees_sum += e.dot(info * e);
  }
  S /= trials;
  const Eigen::Matrix<double, 9, 9>& P = clean.covariance();
  // Sampling error of a correlation over 4000 trials: ~1/√4000 = 0.016; of a
  // variance: √(2/4000) = 2.2 %. Tolerances: 0.08 on every entry scaled by
  // √(PᵢᵢPⱼⱼ) (5σ), and the mean NEES 9 ± 0.35 (its std is √(18/4000) = 0.067;
  // 5σ).
  for (int i = 0; i < 9; ++i) {
    for (int j = 0; j < 9; ++j) {
      EXPECT_LT(std::abs(S(i, j) - P(i, j)) / std::sqrt(P(i, i) * P(j, j)), 0.08)
          << i << "," << j << " mc " << S(i, j) << " predicted " << P(i, j);
    }
  }
  EXPECT_NEAR(nees_sum / trials, 9.0, 0.35);
  // Velocity and position are correlated with rotation through the force,
  // so the check covers off-diagonal blocks (a diagonal covariance would
  // fail it).
  double max_corr = 0.0;
  for (int i = 0; i < 3; ++i)
    for (int j = 3; j < 9; ++j)
      max_corr = std::max(max_corr, std::abs(P(i, j)) / std::sqrt(P(i, i) * P(j, j)));
  EXPECT_GT(max_corr, 0.15) << max_corr;  // 0.22 here; sampling error 0.016
}

}  // namespace
}  // namespace feeler::estimation
