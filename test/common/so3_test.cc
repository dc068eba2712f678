#include "feeler/common/so3.h"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace feeler::common::so3 {
namespace {

Eigen::Vector3d RandomUnit(std::mt19937& rng) {
  std::normal_distribution<double> n01;
  return Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized();
}

// Angle between two rotations (rad).
double AngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return Eigen::AngleAxisd(a.conjugate() * b).angle();
}

TEST(So3, SkewIsTheCrossProduct) {
  const Eigen::Vector3d a(0.3, -1.2, 2.5), b(-0.7, 0.4, 1.1);
  // Exact: each entry is one product, the same as in a.cross(b).
  EXPECT_TRUE((Skew(a) * b).isApprox(a.cross(b), 1e-15));
  EXPECT_TRUE((Skew(a) + Skew(a).transpose()).isZero(0.0));
}

TEST(So3, ExpMatchesAngleAxis) {
  std::mt19937 rng(3);
  for (double angle : {1e-6, 0.1, 1.0, 2.0, 3.0}) {
    const Eigen::Vector3d axis = RandomUnit(rng);
    const Eigen::Quaterniond expected(Eigen::AngleAxisd(angle, axis));
    // The same formula as Eigen's above 1e-12 rad: equal to rounding.
    EXPECT_LT(AngleBetween(Exp<double>(angle * axis), expected), 1e-15) << angle;
    EXPECT_TRUE(
        ExpMatrix<double>(angle * axis).isApprox(expected.toRotationMatrix(), 1e-14));
  }
}

// Exp then Log gives the vector back: near 0 (the first-order branches of
// both) and near π (the atan2 form keeps the angle's precision there).
TEST(So3, ExpLogRoundTripNearZeroAndNearPi) {
  std::mt19937 rng(5);
  for (double angle : {0.0, 1e-300, 1e-16, 1e-13, 1e-12, 1e-9, 1e-4, 0.5, 1.5, 3.0,
                       M_PI - 1e-4, M_PI - 1e-8, M_PI - 1e-12}) {
    for (int trial = 0; trial < 20; ++trial) {
      const Eigen::Vector3d phi = angle * RandomUnit(rng);
      const Eigen::Vector3d back = Log(Exp(phi));
      // Relative 1e-15 (about five ulps): the rounding of sin, cos, atan2
      // and the norms; exactly 0 at 0. A wrong branch errs by 1e-8 or more.
      EXPECT_LE((back - phi).norm(), 1e-15 * angle) << angle;
    }
  }
}

TEST(So3, LogAtPiGivesAnglePiAboutTheAxisUpToSign) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Vector3d axis = RandomUnit(rng);
    const Eigen::Quaterniond q(Eigen::AngleAxisd(M_PI, axis));
    const Eigen::Vector3d phi = Log(q);
    EXPECT_NEAR(phi.norm(), M_PI, 1e-15);
    EXPECT_NEAR(std::abs(phi.normalized().dot(axis)), 1.0, 1e-15);
    EXPECT_LT(AngleBetween(Exp(phi), q), 1e-15);  // same rotation either way
  }
}

TEST(So3, LogOfTheNegatedQuaternionIsTheSame) {
  const Eigen::Quaterniond q(
      Eigen::AngleAxisd(0.8, Eigen::Vector3d(1, 2, 3).normalized()));
  const Eigen::Quaterniond minus_q(-q.w(), -q.x(), -q.y(), -q.z());
  EXPECT_TRUE(Log(minus_q).isApprox(Log(q), 1e-15));
  EXPECT_TRUE(LogMatrix<double>(q.toRotationMatrix()).isApprox(Log(q), 1e-14));
}

// Jets: the derivative of Exp at φ = 0 is ½ I on the vector part and 0 on w
// (the first-order branch), and Log ∘ Exp has the identity Jacobian away
// from 0.
TEST(So3, JetDerivativesAtZeroAndElsewhere) {
  using Jet = ceres::Jet<double, 3>;
  for (const Eigen::Vector3d& at :
       {Eigen::Vector3d::Zero().eval(), Eigen::Vector3d(0.4, -0.2, 0.9)}) {
    Vector3<Jet> phi;
    for (int i = 0; i < 3; ++i) phi(i) = Jet(at(i), i);
    const Eigen::Quaternion<Jet> q = Exp(phi);
    if (at.isZero()) {
      for (int i = 0; i < 3; ++i) {
        EXPECT_EQ(q.w().v(i), 0.0);
        for (int k = 0; k < 3; ++k) EXPECT_EQ(q.vec()(k).v(i), i == k ? 0.5 : 0.0);
      }
    }
    const Vector3<Jet> back = Log(q);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(back(k).a, at(k), 1e-15);
      // d(Log∘Exp)/dφ = I, to rounding of the chain (tolerance 1e-14).
      for (int i = 0; i < 3; ++i) EXPECT_NEAR(back(k).v(i), i == k ? 1.0 : 0.0, 1e-14);
    }
  }
}

}  // namespace
}  // namespace feeler::common::so3
