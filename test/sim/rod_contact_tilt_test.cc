// The tip contact out of the sweep plane (include/feeler/sim/rod_contact.h)
// against the small-deflection solution, and the localiser's recovery of a
// wall's tilt from Mz and My.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/contact/contact_estimator.h"
#include "feeler/geometry/wall.h"
#include "feeler/model/rod.h"
#include "feeler/sim/rod_contact.h"

namespace feeler::sim {
namespace {

// The plane n·p = d (n unit, out of the wall): signed distance n·p − d.
class TiltedPlane final : public geometry::Wall {
 public:
  TiltedPlane(const Eigen::Vector3d& n, double d) : n_(n.normalized()), d_(d) {}
  geometry::TriangleMesh ToMesh() const override { return {}; }

 protected:
  double DoSignedDistance(const Eigen::Vector3d& p, Eigen::Vector3d* closest,
                          Eigen::Vector3d* normal) const override {
    const double s = n_.dot(p) - d_;
    *closest = p - s * n_;
    *normal = n_;
    return s;
  }

 private:
  Eigen::Vector3d n_;
  double d_;
};

// The nominal chord (no large-deflection shortening), so that the
// small-deflection solution applies.
config::SystemConfig NominalConfig() {
  config::SystemConfig c;
  c.model.large_deflection.enabled = false;
  return c;
}

// A wall whose normal is turned by α from −y_A in the sweep plane and tilted
// up by τ, placed so that the straight rod's tip sphere would sink δ into it.
struct TiltedWall {
  TiltedWall(double alpha, double tau, double delta)
      : config(NominalConfig()),
        statics(config.rod, config.tip, config.model),
        n(-std::sin(alpha) * std::cos(tau), -std::cos(alpha) * std::cos(tau),
          std::sin(tau)),
        wall(n, n.dot(Eigen::Vector3d(statics.length(), 0, 0)) - statics.tip_radius() +
                    delta),
        model(&wall, &statics, config.rod, config.model) {}
  config::SystemConfig config;
  model::RodStatics statics;
  Eigen::Vector3d n;
  TiltedPlane wall;
  RodContactModel model;
};

TEST(RodContactOutOfPlane, TipOnATiltedPlaneMatchesTheSmallDeflectionSolution) {
  // α = 0.3 rad, τ = 0.3 rad, 2 mm of interference. Small deflection: the
  // tip (L, Lψ, Lχ) with χ = q ψ, q = n_z / n_y, on the plane:
  // n·(p − p_straight) = δ, so ψ = δ / (L (n_y + n_z q)). The neglected terms are the
  // chord's shortening L β²/2 (β ≈ 5 mrad: 6 µm, times n_x = 0.28 against δ = 2 mm, 0.1
  // %) and tan β − β (1e-5 relative): 0.5 % holds them and fails for a planar solve (χ =
  // 0, 100 % off).
  const double delta = 2e-3;
  TiltedWall s(0.3, 0.3, delta);
  const RodContact c = s.model.Resolve(RodBase(), 0.0, RodContact());
  ASSERT_EQ(c.kind, ContactKind::kTip);
  const double L = s.statics.length(), q = s.n.z() / s.n.y();
  const double psi = delta / (L * (s.n.y() + s.n.z() * q));
  EXPECT_NEAR(c.psi, psi, 5e-3 * std::abs(psi));
  EXPECT_NEAR(c.chi, q * psi, 5e-3 * std::abs(q * psi));
  EXPECT_GT(c.chi, 0.0);  // The upward-facing wall lifts the tip.
  // The tip sphere on the plane (the solver's tolerance 1e-10 m).
  EXPECT_NEAR(s.wall.SignedDistance(c.p_WT), s.statics.tip_radius(), 1e-9);
  // The wrench: the force along the normal (to rounding), Mz = cψ, My = −cχ
  // within the same 0.5 %, no torsion (Mx below 1e-6 of Mz: the ratio of
  // the solver's χ tolerance 1e-10 to χ ≈ 1e-3, with margin).
  const Eigen::Vector3d F(c.force_A.x(), c.force_A.y(), c.force_z);
  EXPECT_LT(F.normalized().cross(s.n).norm(), 1e-9);
  EXPECT_GT(F.dot(s.n), 0.0);  // The wall pushes.
  const double k = s.statics.stiffness();
  EXPECT_NEAR(c.gamma, k * psi, 5e-3 * std::abs(k * psi));
  EXPECT_NEAR(c.moment_y, -k * q * psi, 5e-3 * std::abs(k * q * psi));
  EXPECT_LT(std::abs(c.moment_x), 1e-6 * std::abs(c.gamma));
  EXPECT_NEAR(c.moment_y / c.gamma, -q, 1e-6 * std::abs(q));
}

TEST(RodContactOutOfPlane, AVerticalWallKeepsThePlanarContactExactly) {
  TiltedWall s(0.3, 0.0, 2e-3);
  const RodContact c = s.model.Resolve(RodBase(), 0.0, RodContact());
  ASSERT_EQ(c.kind, ContactKind::kTip);
  EXPECT_EQ(c.chi, 0.0);
  EXPECT_EQ(c.force_z, 0.0);
  EXPECT_EQ(c.moment_x, 0.0);
  EXPECT_EQ(c.moment_y, 0.0);
  EXPECT_EQ(c.p_WT.z(), 0.0);
  EXPECT_EQ(c.gamma, s.statics.MomentFromDeflection(c.psi));
}

TEST(ContactLocaliserOutOfPlane, TheTiltOfAPlaneIsRecoveredFromMzAndMy) {
  // A tap on a plane tilted by τ = 0.35 rad (20°): the base sweeps into it,
  // 30 frames of |ψ| up to ≈ 0.065 rad, moment noise σ = 1 mN·m on Mz and My.
  // Each frame localised with q from the moments of the frames within 5 of
  // it (as LogLocaliser does: q = n_z / n_y is in A, and the sweep turns
  // n_y, by 2.4 % over this tap): the touched points' vertical error and the
  // normal's tilt are recovered; the planar localiser is millimetres off in
  // z (the tip rides up to Lχ ≈ 12 mm up).
  TiltedWall s(0.3, 0.35, 0.0);
  config::SystemConfig c = s.config;
  contact::ContactLocaliser loc(c);
  const double sigma = c.sensors.ft.noise_std[4];
  ASSERT_GT(sigma, 0.0);
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, sigma);
  struct Frame {
    double theta, gamma, my, q_A;  // q_A: n_z / n_y in A at the frame
    Eigen::Vector3d p_WC;
  };
  std::vector<Frame> frames;
  const Eigen::Vector3d p_BA = loc.p_BA();
  for (int i = 1; i <= 30; ++i) {
    const double theta = 0.0025 * i;  // Into the wall (towards +y).
    RodBase b;
    b.p_WA = p_BA;
    b.angle_W = theta;
    const RodContact rc = s.model.Resolve(b, 0.0, RodContact());
    ASSERT_EQ(rc.kind, ContactKind::kTip);
    const double n_y_A = -std::sin(theta) * s.n.x() + std::cos(theta) * s.n.y();
    frames.push_back({theta, rc.gamma + noise(rng), rc.moment_y + noise(rng),
                      s.n.z() / n_y_A, rc.p_WC});
  }
  contact::PoseEstimate pose;
  pose.cov_p = Eigen::Matrix3d::Identity() * 1e-12;
  pose.cov_rot = Eigen::Matrix3d::Identity() * 1e-12;
  double z2 = 0, z2_planar = 0, nees = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    const Frame& f = frames[i];
    double s_gg = 0, s_gm = 0;
    int m = 0;
    for (size_t j = i >= 5 ? i - 5 : 0; j < std::min(frames.size(), i + 6); ++j, ++m) {
      s_gg += frames[j].gamma * frames[j].gamma;
      s_gm += -frames[j].gamma * frames[j].my;
    }
    const contact::OutOfPlane tilt = loc.TiltFromMoments(s_gg, s_gm, m);
    ASSERT_TRUE(tilt.valid);
    // q's σ: σ / √ΣΓ² over the window, 0.003–0.05; 4σ, plus the drift of
    // q_A across the window (≤ 0.002).
    EXPECT_NEAR(tilt.q, f.q_A, 4.0 * std::sqrt(tilt.q_var) + 0.002) << i;
    const double psi = f.gamma / loc.stiffness();
    // The wall's in-plane normal in A (the force's direction).
    const Eigen::Vector2d n_A_in =
        Eigen::Rotation2Dd(-f.theta) * Eigen::Vector2d(s.n.x(), s.n.y());
    const contact::ContactPoint p = loc.Localise(f.theta, psi, n_A_in.normalized(), 1e-4,
                                                 pose, loc.length(), 0.0, tilt);
    const contact::ContactPoint planar =
        loc.Localise(f.theta, psi, n_A_in.normalized(), 1e-4, pose, loc.length());
    const Eigen::Vector3d e = p.p_WC - f.p_WC;
    z2 += e.z() * e.z();
    z2_planar += (planar.p_WC - f.p_WC).z() * (planar.p_WC - f.p_WC).z();
    nees += e.dot(p.cov_W.ldlt().solve(e));
    // The normal's tilt, where q is sharp (|ψ| > 0.02: q's σ < 0.01, the
    // tilt's < 0.01 rad): within 0.03 rad.
    if (std::abs(psi) > 0.02) EXPECT_NEAR(std::asin(p.normal_W.z()), 0.35, 0.03) << i;
  }
  const double n = frames.size();
  // z: the tip's Lψ δq ≈ L σ / (c √11) ≈ 0.27 mm at most, and L σ/c of
  // ψ's noise times |q| = 0.38 (0.34 mm): RMS ≈ 0.4 mm, 0.6 mm holds it;
  // planar: Lχ up to 12 mm, RMS ≈ 7 mm.
  EXPECT_LT(std::sqrt(z2 / n), 0.6e-3);
  EXPECT_GT(std::sqrt(z2_planar / n), 3e-3);
  // Consistent covariance: the mean NEES of 30 frames (3 dof) within [1, 6]
  // (neighbouring frames share q's error, so the mean scatters more than
  // 3 ± 0.6).
  EXPECT_GT(nees / n, 1.0);
  EXPECT_LT(nees / n, 6.0);
}

}  // namespace
}  // namespace feeler::sim
