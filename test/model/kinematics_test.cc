#include "feeler/model/kinematics.h"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <cmath>

namespace feeler::model {
namespace {

constexpr int kParams = 12;  // q_WB (4), p_WB (3), p_BA (3), θ, ψ
using Jet = ceres::Jet<double, kParams>;

// p_WT as a function of the stacked parameters (L fixed).
template <typename T>
Eigen::Matrix<T, 3, 1> Tip(const Eigen::Matrix<T, kParams, 1>& x, bool large) {
  T p_WT[3];
  const T length(0.491);
  TipPositionInW(x.data(), x.data() + 4, x.data() + 7, x(10), x(11), length, large, p_WT);
  return Eigen::Matrix<T, 3, 1>(p_WT[0], p_WT[1], p_WT[2]);
}

Eigen::Matrix<double, kParams, 1> Point() {
  Eigen::Matrix<double, kParams, 1> x;
  const Eigen::Quaterniond q = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(0.03, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(-0.02, Eigen::Vector3d::UnitX());
  x << q.x(), q.y(), q.z(), q.w(), 1.0, -2.0, -0.5, 0.3, 0.01, 0.02, 0.4, 0.12;
  return x;
}

TEST(Kinematics, ComposesPoseJointMotorAndDeflection) {
  // Identity attitude: p_WT = p_WB + p_BA + Rz(θ) p_AT; the planar form of
  // SYSTEM.md §7 gives the same x, y.
  for (bool large : {false, true}) {
    const Eigen::Quaterniond q(Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()));
    const Eigen::Vector3d p_WB(1, 2, -1), p_BA(0.3, 0, 0);
    const Eigen::Vector3d p_WT = TipPositionInW(q, p_WB, p_BA, 0.2, 0.1, 0.491, large);
    const Eigen::Vector3d expected =
        p_WB + q * (p_BA + RotZ(0.2) * TipPositionInA(0.1, 0.491, large));
    EXPECT_TRUE(p_WT.isApprox(expected, 1e-14));
    const Eigen::Vector2d planar =
        PlanarTipPosition(1.0, 2.0, 0.5, 0.3, 0.2, 0.1, 0.491, large);
    EXPECT_NEAR(planar.x(), p_WT.x(), 1e-14);
    EXPECT_NEAR(planar.y(), p_WT.y(), 1e-14);
  }
  // Nominal: x_t = x_c + h cos φ + L cos(φ + θ + ψ).
  const Eigen::Vector2d p = PlanarTipPosition(0.0, 0.0, 0.5, 0.3, 0.2, 0.1, 0.491, false);
  EXPECT_NEAR(p.x(), 0.3 * std::cos(0.5) + 0.491 * std::cos(0.8), 1e-15);
  EXPECT_NEAR(p.y(), 0.3 * std::sin(0.5) + 0.491 * std::sin(0.8), 1e-15);
}

TEST(Kinematics, LargeDeflectionKeepsTheChordAngle) {
  // (L − 0.6 w²/L, w) points along ψ exactly, its x-shortening is 0.6 w²/L
  // and w → L tan ψ for small ψ.
  const double L = 0.491;
  for (double psi : {-0.3, -0.05, 0.0, 1e-6, 0.1, 0.2, 0.5}) {
    const Eigen::Vector3d p = TipPositionInA(psi, L, true);
    EXPECT_NEAR(std::atan2(p.y(), p.x()), psi, 1e-14) << psi;
    EXPECT_NEAR(L - p.x(), 0.6 * p.y() * p.y() / L, 1e-15) << psi;
  }
  EXPECT_NEAR(TipPositionInA(0.1, L, true).y(), 0.0490, 1e-4);  // ≈ L ψ
  EXPECT_NEAR(L - TipPositionInA(0.1, L, true).x(), 2.93e-3, 0.01e-3);
}

TEST(Kinematics, WallPointIsOneRadiusBehindTheTip) {
  const Eigen::Vector3d p_WT(1, 1, 0), n_W(0, 1, 0);
  EXPECT_TRUE(WallContactPoint(p_WT, n_W, 0.004).isApprox(Eigen::Vector3d(1, 0.996, 0)));
}

TEST(Kinematics, JetJacobianMatchesCentralDifferences) {
  // Central differences with h = 1e-6: truncation O(h² · |p'''|) ~ 1e-12,
  // round-off ~1e-16/h = 1e-10: tolerance 1e-8 on each Jacobian entry
  // (entries are O(0.1–1)).
  for (bool large : {false, true}) {
    const Eigen::Matrix<double, kParams, 1> x0 = Point();
    Eigen::Matrix<Jet, kParams, 1> xj;
    for (int i = 0; i < kParams; ++i) xj(i) = Jet(x0(i), i);
    const Eigen::Matrix<Jet, 3, 1> pj = Tip(xj, large);
    const Eigen::Vector3d p0 = Tip(x0, large);
    const double h = 1e-6;
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(pj(r).a, p0(r), 1e-15);
    for (int i = 0; i < kParams; ++i) {
      Eigen::Matrix<double, kParams, 1> xp = x0, xm = x0;
      xp(i) += h;
      xm(i) -= h;
      const Eigen::Vector3d numeric = (Tip(xp, large) - Tip(xm, large)) / (2 * h);
      for (int r = 0; r < 3; ++r) {
        EXPECT_NEAR(pj(r).v(i), numeric(r), 1e-8)
            << "large " << large << " row " << r << " param " << i;
      }
    }
    // The quaternion enters normalised: the Jacobian along q itself is zero.
    Eigen::Vector3d along_q = Eigen::Vector3d::Zero();
    for (int i = 0; i < 4; ++i)
      for (int r = 0; r < 3; ++r) along_q(r) += pj(r).v(i) * x0(i);
    EXPECT_LT(along_q.norm(), 1e-12);
  }
}

TEST(Kinematics, DeflectionJacobianMatchesClosedForm) {
  // Nominal chord: ∂p_AT/∂ψ = L (−sin ψ, cos ψ, 0); large-deflection form:
  // finite differences of the double instantiation agree with the Jet one.
  const double L = 0.491, psi = 0.15;
  const Eigen::Matrix<ceres::Jet<double, 1>, 3, 1> p =
      TipPositionInA(ceres::Jet<double, 1>(psi, 0), ceres::Jet<double, 1>(L), false);
  EXPECT_NEAR(p(0).v(0), -L * std::sin(psi), 1e-15);
  EXPECT_NEAR(p(1).v(0), L * std::cos(psi), 1e-15);
  const Eigen::Matrix<ceres::Jet<double, 1>, 3, 1> q =
      TipPositionInA(ceres::Jet<double, 1>(psi, 0), ceres::Jet<double, 1>(L), true);
  const double h = 1e-6;
  const Eigen::Vector3d d =
      (TipPositionInA(psi + h, L, true) - TipPositionInA(psi - h, L, true)) / (2 * h);
  EXPECT_NEAR(q(0).v(0), d(0), 1e-9);
  EXPECT_NEAR(q(1).v(0), d(1), 1e-9);
  // Smooth through ψ = 0 (no 0/0 in the Jet's derivative).
  const Eigen::Matrix<ceres::Jet<double, 1>, 3, 1> z =
      TipPositionInA(ceres::Jet<double, 1>(0.0, 0), ceres::Jet<double, 1>(L), true);
  EXPECT_NEAR(z(1).v(0), L, 1e-15);
  EXPECT_NEAR(z(0).v(0), 0.0, 1e-15);
}

}  // namespace
}  // namespace feeler::model
