#include "feeler/model/rov.h"

#include <gtest/gtest.h>

#include <cmath>

namespace feeler::model {
namespace {

TEST(RovModel, TerminalSurgeSpeedMatchesForceBalance) {
  // Constant surge force F: at steady state −X_u u + ½ρ C_D A_x u² = F, so
  // u = (−|X_u| + √(X_u² + 4 k F)) / (2k), k = ½ρ C_D A_x = 12 N·s²/m². The
  // slowest time constant is (m − X_u̇)/(|X_u| + 2 k u) ≈ 0.7 s: after 30 s
  // the transient is e^{−40}; 1e-9 m/s covers round-off.
  const config::RovConfig cfg;
  const config::JointConfig joint;
  RovModel rov(cfg, joint);
  const double F = 10.0;
  const double k = 0.5 * 1000 * 0.5 * 0.048, xu = 4.03;
  const double u_exact = (-xu + std::sqrt(xu * xu + 4 * k * F)) / (2 * k);
  RovInput in;
  in.tau << F, 0, 0;
  for (int i = 0; i < 30000; ++i) rov.Step(1e-3, in);
  EXPECT_NEAR(rov.state().nu(0), u_exact, 1e-9);
  EXPECT_NEAR(rov.TerminalSurgeSpeed(F), u_exact, 1e-12);
  EXPECT_NEAR(rov.state().nu(1), 0.0, 1e-9);
  EXPECT_NEAR(rov.state().eta(2), 0.0, 1e-9);
  EXPECT_NEAR(u_exact, 0.7603, 1e-4);
}

TEST(RovModel, InitialAccelerationIsForceOverTotalMass) {
  // (M_RB + M_A) ν̇ = τ at rest: m − X_u̇ = 15.5 kg, m − Y_v̇ = 22.7 kg,
  // I_zz − N_ṙ = 0.28 kg·m².
  const RovModel rov{config::RovConfig(), config::JointConfig()};
  RovInput in;
  in.tau << 3.1, 2.27, 0.028;
  EXPECT_TRUE(rov.Acceleration(Eigen::Vector3d::Zero(), in)
                  .isApprox(Eigen::Vector3d(0.2, 0.1, 0.1), 1e-12));
  // Yaw quadratic term: ½ρ C_D A_n |r| r (A_n = 0.07) plus linear 0.07 r.
  EXPECT_NEAR(rov.Damping(Eigen::Vector3d(0, 0, -2))(2), -0.14 - 17.5 * 4, 1e-12);
}

TEST(RovModel, AntennaForceActsThroughTheLever) {
  // A lateral force f_y at A = (h, 0, 0) gives the yaw moment h f_y about
  // the centre of mass; the moment at A adds directly.
  const RovModel rov{config::RovConfig(), config::JointConfig()};
  RovInput in;
  in.f_B_antenna << 0.5, -0.2, 0.0;
  in.m_z_antenna = 0.01;
  const Eigen::Vector3d w = rov.AntennaWrench(in);
  EXPECT_TRUE(w.isApprox(Eigen::Vector3d(0.5, -0.2, 0.01 + 0.3 * -0.2), 1e-12));
  const Eigen::Vector3d a = rov.Acceleration(Eigen::Vector3d::Zero(), in);
  EXPECT_NEAR(a(2), (0.01 - 0.06) / 0.28, 1e-12);
}

TEST(RovModel, AllocationReproducesFeasibleWrenchesAndSaturates) {
  const config::RovConfig cfg;
  const RovModel rov(cfg, config::JointConfig());
  // A wrench in the range of B (made from thrusts) is reproduced exactly.
  RovModel::Vector6d t0;
  t0 << 3, -2, 5, 1, -4, 2;
  const RovModel::Vector6d w0 = rov.WrenchFromThrust(t0);
  EXPECT_TRUE(rov.WrenchFromThrust(rov.AllocateThrust(w0)).isApprox(w0, 1e-9));
  // Outside the range, the least-squares wrench: its residual is orthogonal
  // to the range of B. (With SYSTEM.md's matrix the N row is −0.2507 × the X
  // row, so a pure surge force comes with a yaw moment.)
  RovModel::Vector6d w;
  w << 10, 0, 0, 0, 0, 0;
  const RovModel::Vector6d r = rov.WrenchFromThrust(rov.AllocateThrust(w)) - w;
  EXPECT_LT((cfg.thruster_allocation.transpose() * r).norm(), 1e-9);
  // Beyond the thrusters: all scaled by one factor, the peak at max_thrust_n.
  w << 500, 0, 0, 0, 0, 0;
  const RovModel::Vector6d big = rov.AllocateThrust(w);
  EXPECT_NEAR(big.cwiseAbs().maxCoeff(), cfg.max_thrust_n, 1e-9);
  const RovModel::Vector6d achieved = rov.WrenchFromThrust(big);
  EXPECT_NEAR(achieved(1), 0.0, 1e-9);
  EXPECT_NEAR(achieved(0), 4 * 0.7071 * cfg.max_thrust_n, 1e-6);
}

TEST(RovModel, HeaveLoopIsCriticallyDampedWithContinuousVelocity) {
  // z̈ = ω²(z_ref − z) − 2ω ż, ω = 2/τ_d = 2 /s: a step of −2 m gives
  // z(t) = −2 (1 − (1 + ωt) e^{−ωt}), ż(t) = −2 ω² t e^{−ωt}.
  RovModel rov{config::RovConfig(), config::JointConfig()};
  RovInput in;
  in.z_reference = -2.0;
  const double w = 2.0;
  rov.Step(1e-3, in);
  // The velocity starts from 0 (no jump), the acceleration from −ω² · 2.
  EXPECT_NEAR(rov.state().z_dot, -2.0 * w * w * 1e-3 * std::exp(-w * 1e-3), 1e-12);
  for (int i = 1; i < 1000; ++i) rov.Step(1e-3, in);
  EXPECT_NEAR(rov.state().z, -2.0 * (1 - (1 + w) * std::exp(-w)), 1e-12);
  EXPECT_NEAR(rov.state().z_dot, -2.0 * w * w * std::exp(-w), 1e-12);
  // z̈ matches the derivative of ż: −2 ω² (1 − ωt) e^{−ωt} at t = 1 s.
  EXPECT_NEAR(rov.z_ddot(), -2.0 * w * w * (1 - w) * std::exp(-w), 1e-12);
  // 63 % of the step in about 1.07 τ_d, as the first-order loop it replaces.
  RovModel r2{config::RovConfig(), config::JointConfig()};
  double t = 0;
  while (r2.state().z > -2.0 * (1 - std::exp(-1.0))) {
    r2.Step(1e-3, in);
    t += 1e-3;
  }
  EXPECT_NEAR(t, 1.07, 0.01);
}

TEST(RovModel, PoseFollowsHeadingAndDisturbances) {
  // Heading 90°: surge moves the ROV along +y_W (η̇ = R(φ) ν).
  RovModel rov{config::RovConfig(), config::JointConfig()};
  RovState s;
  s.eta << 1, 2, M_PI / 2;
  s.nu << 0.5, 0, 0;
  s.z = -1;
  s.roll = 0.01;
  s.pitch = -0.02;
  rov.Reset(s);
  rov.Step(1e-3, RovInput());
  EXPECT_NEAR(rov.state().eta(0), 1.0, 1e-9);
  EXPECT_NEAR(rov.state().eta(1), 2.0 + 0.5e-3, 1e-6);
  const Eigen::Isometry3d X = rov.X_WB();
  // Heave from rest towards z_ref = 0: e(t) = e0 (1 + ωt) e^{−ωt}, ω = 2 /s.
  EXPECT_NEAR(X.translation().z(), -1.0 * (1 + 2e-3) * std::exp(-2e-3), 1e-12);
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(-0.02, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  EXPECT_TRUE(X.linear().isApprox(R, 1e-6));
}

}  // namespace
}  // namespace feeler::model
