// Wall patches: the plane fit, the association gates, merging, and the
// contact factor's Jacobians.
#include "feeler/estimation/wall_patches.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "feeler/common/so3.h"
#include "feeler/config/system_config.h"
#include "feeler/estimation/factor_check.h"
#include "feeler/model/rod.h"

namespace feeler::estimation {
namespace {

// A vertical wall plane n·x = d with n out of the wall.
const Eigen::Vector3d kNormal = Eigen::Vector3d(0.6, 0.8, 0.0);
constexpr double kOffset = 1.25;

Eigen::Vector3d OnWall(double u, double z) {
  const Eigen::Vector3d t(-0.8, 0.6, 0.0);  // horizontal tangent
  return kOffset * kNormal + u * t + z * Eigen::Vector3d::UnitZ();
}

Eigen::Matrix3d Isotropic(double std_m) {
  return std_m * std_m * Eigen::Matrix3d::Identity();
}

TEST(WallPatchMap, RecoversASimulatedPlaneNormalAndOffset) {
  WallPatchMap::Options o;
  o.patch_radius_m = 1.0;
  o.model_std_m = 0.0;
  WallPatchMap map(o);
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 1e-3), tilt(0.0, 0.1);
  // Six tap sweeps (lines along the wall) at heights 5 cm apart, 50 contacts
  // each, 1 mm noise along the normal; the contact normals 0.1 rad off.
  for (int line = 0; line < 6; ++line) {
    for (int k = 0; k < 50; ++k) {
      const Eigen::Vector3d p =
          OnWall(-0.1 + 0.004 * k, -0.6 + 0.05 * line) + noise(rng) * kNormal;
      const Eigen::Vector3d n =
          common::so3::ExpMatrix<double>(Eigen::Vector3d(tilt(rng), tilt(rng), 0.0)) *
          kNormal;
      map.Add(p, Isotropic(1e-3), n);
    }
  }
  ASSERT_EQ(map.patches().size(), 1u);
  const WallPatch& P = map.patches()[0];
  EXPECT_EQ(P.contacts, 300);
  // 300 contacts of 1 mm: the offset's σ is 1e-3/√300 = 5.8e-5 m; the tilt's
  // about 1e-3 / (√300 · 0.086 m spread) ≈ 7e-4 rad along the wall and
  // 1e-3 / (√300 · 0.085 m) vertically. Bounds at 5 σ: 3e-4 m and 3.5e-3 rad
  // (fail for a fit that left the normal at the contacts' 0.1 rad prior).
  // The offset is checked where it is determined, at the centroid (d at the
  // origin also carries the tilt times the centroid's 0.5 m lever).
  const Eigen::Vector3d c = P.centroid_W;
  const Eigen::Vector3d on_wall = c - (kNormal.dot(c) - kOffset) * kNormal;
  EXPECT_LT(std::abs(P.Distance(on_wall)), 3e-4);
  EXPECT_LT(std::acos(std::min(1.0, P.n_W.dot(kNormal))), 3.5e-3);
  // The stated covariance agrees with those σ (within a factor 2).
  EXPECT_NEAR(std::sqrt(P.covariance(2, 2)), 1e-3 / std::sqrt(300.0), 0.6e-4);
  EXPECT_LT(std::sqrt(P.covariance(0, 0)), 1.5e-3);
  EXPECT_LT(std::sqrt(P.covariance(1, 1)), 1.5e-3);
  // The extent: the contacts span ±0.1 m along and ±0.125 m up, 0.16 m from
  // the centroid at the corners. The radius is an upper bound (it adds the
  // centroid's drift as contacts join): measured 0.27 m; bound 0.3 m.
  EXPECT_GE(P.radius_m, 0.155);
  EXPECT_LT(P.radius_m, 0.3);
}

TEST(WallPatchMap, ASingleSweepKeepsTheNormalFromTheContactNormals) {
  // One horizontal line of contacts leaves the tilt about that line to the
  // prior: the normal stays within the prior's σ of the mean contact normal.
  WallPatchMap map(WallPatchMap::Options{});
  for (int k = 0; k < 40; ++k)
    map.Add(OnWall(-0.05 + 0.0025 * k, 0.0), Isotropic(1e-3), kNormal);
  ASSERT_EQ(map.patches().size(), 1u);
  EXPECT_LT(std::acos(std::min(1.0, map.patches()[0].n_W.dot(kNormal))), 1e-3);
  // Its stated tilt σ about the line is the prior's, 0.1 rad (within 10 %).
  const Eigen::Matrix2d tilt_cov = map.patches()[0].covariance.topLeftCorner<2, 2>();
  const Eigen::Vector2d tilt_var =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(tilt_cov).eigenvalues();
  EXPECT_NEAR(std::sqrt(tilt_var.maxCoeff()), 0.1, 0.01);
}

TEST(WallPatchMap, APointLikePatchDoesNotSetItsNormalHoweverManyContacts) {
  // Defaults: model σ 0.3 mm, normal prior 0.1 rad. Contacts of σ 0.6 mm:
  // σ² = 0.36e-6 + 0.09e-6 = 0.45e-6 m² along n.
  const WallPatchMap::Options o;
  const double sigma2 = 0.6e-3 * 0.6e-3 + o.model_std_m * o.model_std_m;
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.6e-3);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  // 5000 contacts on one spot, uniform over a disk of radius 2 mm (the ROV
  // holding station): second moment R²/4 = 1e-6 m² per in-plane axis.
  WallPatchMap spot(o);
  for (int k = 0; k < 5000;) {
    const double u = 2e-3 * unit(rng), z = 2e-3 * unit(rng);
    if (u * u + z * z > 4e-6) continue;
    // The noise within 2 σ: beyond the 3 σ gate a contact would start a
    // patch of its own (the fit's offset σ shrinks as 1 / √N).
    const double e = std::clamp(noise(rng), -1.2e-3, 1.2e-3);
    spot.Add(OnWall(u, z) + e * kNormal, Isotropic(0.6e-3), kNormal);
    ++k;
  }
  ASSERT_EQ(spot.patches().size(), 1u);
  const WallPatch& P = spot.patches()[0];
  // The fit's tilt σ: 1 / sqrt(5000 · 1e-6 / 0.45e-6 + 100) = 0.0095 rad
  // on either axis, well below the 0.03 rad at which a fit counts as
  // spanning its patch: by its covariance this patch sets its normal.
  const Eigen::Vector2d fit_var =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(P.covariance.topLeftCorner<2, 2>())
          .eigenvalues();
  EXPECT_LT(std::sqrt(fit_var.maxCoeff()), 0.015);
  // The floor: 1 / sqrt(λ_max · / σ² + 100), λ_max the larger in-plane second
  // moment (1e-6 for the disk; 5000 samples: within 4 %, and the largest of
  // two is biased up by ~2 %): 0.0989 rad, within 0.001 for λ_max within
  // ±10 %. Above 0.1 / √1.25 = 0.0894: point-like, its normal held.
  EXPECT_NEAR(P.spread_m2.trace(), 2e-6, 0.2e-6);
  EXPECT_NEAR(P.contact_var_m2, sigma2, 1e-3 * sigma2);
  EXPECT_NEAR(TiltFloorStd(P, o.normal_prior_std_rad),
              1.0 / std::sqrt(1e-6 / sigma2 + 100.0), 1e-3);
  EXPECT_TRUE(IsPointLike(P, o.normal_prior_std_rad));
  // The tilt covariance at the floor (what a held point-like patch reports):
  // per axis of the spread one contact's worth with the prior, so its
  // smaller σ is the floor and its larger 1 / sqrt(λ_min / σ² + 100) (to
  // rounding: the same closed forms), ~10× the fit's 0.0095 rad on either
  // axis (bound 5×).
  const Eigen::Matrix2d floor_cov = TiltFloorCovariance(P, o.normal_prior_std_rad);
  const Eigen::Vector2d floor_var =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(floor_cov).eigenvalues();
  const double spread_min = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(P.spread_m2)
                                .eigenvalues()
                                .minCoeff();
  EXPECT_NEAR(std::sqrt(floor_var.minCoeff()), TiltFloorStd(P, o.normal_prior_std_rad),
              1e-12);
  EXPECT_NEAR(std::sqrt(floor_var.maxCoeff()),
              1.0 / std::sqrt(spread_min / P.contact_var_m2 + 100.0), 1e-12);
  EXPECT_GT(std::sqrt(floor_var.minCoeff()), 5.0 * std::sqrt(fit_var.maxCoeff()));
  EXPECT_LE(std::sqrt(floor_var.maxCoeff()), o.normal_prior_std_rad);

  // One tap's sweep: 20 contacts evenly along 20 mm of the wall (second
  // moment L² (n + 1) / (12 (n − 1)) = 3.7e-5 m² along it): the contacts add
  // 3.7e-5 / 0.45e-6 = 82, 0.82 of the prior's 100, about that axis: floor
  // 0.074 rad, not point-like (its normal stays free to follow them).
  WallPatchMap sweep(o);
  for (int k = 0; k < 20; ++k)
    sweep.Add(OnWall(-0.01 + 0.02 * k / 19.0, 0.0) + noise(rng) * kNormal,
              Isotropic(0.6e-3), kNormal);
  ASSERT_EQ(sweep.patches().size(), 1u);
  const double lambda = 0.02 * 0.02 * 21.0 / (12.0 * 19.0);
  EXPECT_NEAR(TiltFloorStd(sweep.patches()[0], o.normal_prior_std_rad),
              1.0 / std::sqrt(lambda / sigma2 + 100.0), 1e-3);
  EXPECT_FALSE(IsPointLike(sweep.patches()[0], o.normal_prior_std_rad));
  // The same sweep shrunk to 4 mm (λ = 1.5e-6, 0.03 of the prior): point-like.
  WallPatchMap short_sweep(o);
  for (int k = 0; k < 20; ++k)
    short_sweep.Add(OnWall(-0.002 + 0.004 * k / 19.0, 0.0), Isotropic(0.6e-3), kNormal);
  ASSERT_EQ(short_sweep.patches().size(), 1u);
  EXPECT_TRUE(IsPointLike(short_sweep.patches()[0], o.normal_prior_std_rad));
}

TEST(WallPatchMap, AssociationGatesOnDistanceExtentAndNormal) {
  WallPatchMap::Options o;
  o.patch_radius_m = 0.1;
  o.model_std_m = 0.0;
  WallPatchMap map(o);
  for (int k = 0; k < 30; ++k)
    map.Add(OnWall(-0.03 + 0.002 * k, 0.0), Isotropic(1e-3), kNormal);
  ASSERT_EQ(map.patches().size(), 1u);
  // σ ≈ 1 mm (contact) ⊕ the patch's: a contact 1 mm off joins (1 σ) ...
  EXPECT_EQ(map.Add(OnWall(0.01, 0.0) + 1e-3 * kNormal, Isotropic(1e-3), kNormal), 0);
  // ... one 10 mm off (10 σ, beyond the 3 σ gate) starts a patch.
  EXPECT_EQ(map.Add(OnWall(0.0, 0.0) + 10e-3 * kNormal, Isotropic(1e-3), kNormal), 1);
  // On the plane but 0.15 m from the centroid: beyond the 0.1 m patch size.
  EXPECT_EQ(map.Add(OnWall(0.15, 0.0), Isotropic(1e-3), kNormal), 2);
  // On the plane, near, but with a normal 90° off (the other wall of a
  // corner): a new patch.
  EXPECT_EQ(map.Add(OnWall(0.0, 0.0), Isotropic(1e-3), Eigen::Vector3d::UnitZ()), 3);
  // Without a normal the distance gate alone decides: 2 cm above the line it
  // joins patch 0 (on its plane), not patch 3 (2 cm off that plane, ~12 σ).
  EXPECT_EQ(map.Add(OnWall(-0.01, 0.02), Isotropic(1e-3), Eigen::Vector3d::Zero()), 0);
  EXPECT_EQ(map.assignment().size(), 35u);
}

TEST(WallPatchMap, ConsistentPatchesMergeAndACornerDoesNot) {
  WallPatchMap::Options o;
  o.patch_radius_m = 0.1;
  WallPatchMap map(o);
  // Two patches on the same plane 0.12 m apart (each beyond the other's size
  // when it was created), and one on a perpendicular wall.
  for (int k = 0; k < 20; ++k) map.Add(OnWall(0.001 * k, 0.0), Isotropic(1e-3), kNormal);
  for (int k = 0; k < 20; ++k)
    map.Add(OnWall(0.12 + 0.001 * k, 0.0), Isotropic(1e-3), kNormal);
  const Eigen::Vector3d n2(-0.8, 0.6, 0.0);  // the corner's other wall
  for (int k = 0; k < 20; ++k)
    map.Add(OnWall(0.2, 0.0) + 0.001 * k * kNormal, Isotropic(1e-3), n2);
  ASSERT_EQ(map.patches().size(), 3u);
  EXPECT_EQ(map.MergeConsistent(), 1);
  ASSERT_EQ(map.patches().size(), 2u);
  EXPECT_EQ(map.patches()[0].contacts, 40);
  EXPECT_NEAR(map.patches()[0].d_m, kOffset, 5e-4);
  // The assignment follows the merge: the first 40 on patch 0, the rest on 1.
  for (int i = 0; i < 40; ++i) EXPECT_EQ(map.assignment()[i], 0);
  for (int i = 40; i < 60; ++i) EXPECT_EQ(map.assignment()[i], 1);
  // A second pass finds nothing more.
  EXPECT_EQ(map.MergeConsistent(), 0);
}

TEST(ContactFactor, JacobiansMatchNumericDifferencesThroughTheMeasurementModel) {
  // The rod of the default config with the elastica chord and the tip sphere.
  config::SystemConfig c;
  c.model.large_deflection.enabled = true;
  c.model.tip_sphere_radius.enabled = true;
  const model::RodStatics rod(c.rod, c.tip, c.model);
  const Eigen::Vector3d p_BA(0.25, 0.0, -0.1);
  // A keyframe turning and moving, the frame 20 ms after it.
  std::vector<ImuSample> imu;
  for (int k = 0; k <= 10; ++k) {
    ImuSample s;
    s.stamp_ns = k * 10'000'000LL;
    s.w_B_rad_s = Eigen::Vector3d(0.05, -0.02, 0.3);
    s.f_B_m_s2 = Eigen::Vector3d(0.1, 0.05, 9.81);
    imu.push_back(s);
  }
  ImuBias bias;
  ImuPreintegration to_sample(ImuNoise(), bias);
  to_sample.IntegrateSamples(imu, 0, 20'000'000);
  KeyframeState i;
  i.q_WB = Eigen::Quaterniond(
      Eigen::AngleAxisd(0.8, Eigen::Vector3d(0.1, 0.2, 1).normalized()));
  i.p_WB = Eigen::Vector3d(0.4, -1.1, -0.7);
  i.v_WB = Eigen::Vector3d(0.05, 0.02, -0.01);
  i.bias.gyro_rad_s = Eigen::Vector3d(1e-3, -2e-3, 5e-4);
  i.bias.accel_m_s2 = Eigen::Vector3d(0.02, -0.01, 0.03);
  // Central differences with a relative step of 1e-6 on a residual whitened
  // by σ = 1 mm: accurate to ~1e-8 relative; the bound leaves margin.
  for (double psi : {0.02, 0.3}) {
    const JacobianCheck r =
        CheckContactFactor(to_sample, &rod.model(), p_BA, -0.7, psi, rod.tip_radius(),
                           1e-3, i, Eigen::Vector3d(0.3, -0.9, 0.2), -0.4, 1e-6);
    EXPECT_TRUE(r.ok) << r.error_log;
    EXPECT_LT(r.max_relative_error, 1e-6);
    ASSERT_EQ(r.residual.size(), 1);
    EXPECT_TRUE(std::isfinite(r.residual[0]));
  }
}

TEST(ContactFactor, ResidualIsZeroForTheTipSphereTouchingThePlane) {
  config::SystemConfig c;
  c.model.tip_sphere_radius.enabled = true;
  const model::RodStatics rod(c.rod, c.tip, c.model);
  ASSERT_GT(rod.tip_radius(), 0.0);
  const Eigen::Vector3d p_BA(0.25, 0.0, -0.1);
  ImuPreintegration none{ImuNoise(), ImuBias()};  // Δt = 0
  KeyframeState i;
  i.p_WB = Eigen::Vector3d(0.1, 0.2, -0.5);
  const double theta = 0.3, psi = 0.05;
  const Eigen::Vector3d p_WT = rod.model().TipPositionInW<double>(
      Eigen::Matrix3d::Identity(), i.p_WB, p_BA, theta, psi);
  const Eigen::Vector3d n = Eigen::Vector3d(1, 0.2, 0).normalized();
  // The plane r behind the tip centre along n: residual 0; 1 mm further
  // away: 1 σ (σ = 1 mm).
  const double d = n.dot(p_WT) - rod.tip_radius();
  EXPECT_NEAR(CheckContactFactor(none, &rod.model(), p_BA, theta, psi, rod.tip_radius(),
                                 1e-3, i, n, d, 1e-6)
                  .residual[0],
              0.0, 1e-9);
  EXPECT_NEAR(CheckContactFactor(none, &rod.model(), p_BA, theta, psi, rod.tip_radius(),
                                 1e-3, i, n, d - 1e-3, 1e-6)
                  .residual[0],
              1.0, 1e-6);
}

}  // namespace
}  // namespace feeler::estimation
