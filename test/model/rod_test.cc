#include "feeler/model/rod.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "feeler/model/elastica.h"
#include "feeler/model/measurement_model.h"

namespace feeler::model {
namespace {

using config::ModelEffects;

TEST(RodStatics, StiffnessIsThreeEIOverL) {
  const config::SystemConfig cfg;
  const RodStatics rod(cfg.rod, cfg.tip, ModelEffects::Nominal());
  const double EI = 1.15e11 * 7.85e-13;
  EXPECT_NEAR(rod.stiffness(), 3 * EI / 0.491, 1e-12);
  EXPECT_NEAR(rod.stiffness(), 0.5516, 1e-4);  // SYSTEM.md: c ≈ 0.552
  EXPECT_DOUBLE_EQ(rod.MomentFromDeflection(0.1), 0.1 * rod.stiffness());
  EXPECT_DOUBLE_EQ(rod.DeflectionFromMoment(rod.MomentFromDeflection(0.07)), 0.07);
  ModelEffects scaled = ModelEffects::Nominal();
  scaled.stiffness_scale = {true, 1.2};
  EXPECT_NEAR(RodStatics(cfg.rod, cfg.tip, scaled).stiffness(), 1.2 * rod.stiffness(),
              1e-12);
}

TEST(RodStatics, DeflectionFromMomentInvertsTheElastica) {
  // With large deflection and the elastica, Γ → ψ is the inverse of the
  // elastica's ψ → Γ (to the table's rounding, 1e-12 rad), not Γ / c.
  const config::SystemConfig cfg;
  ModelEffects effects = ModelEffects::Nominal();
  effects.large_deflection.enabled = true;
  RodStatics::Options options;
  options.large_deflection_model = RodStatics::LargeDeflectionModel::kElastica;
  const RodStatics rod(cfg.rod, cfg.tip, effects, options);
  for (double psi : {-0.3, -0.05, 0.0, 0.1, 0.25})
    EXPECT_NEAR(rod.DeflectionFromMoment(rod.MomentFromDeflection(psi)), psi, 1e-12)
        << psi;
  EXPECT_LT(rod.DeflectionFromMoment(rod.MomentFromDeflection(0.25)),
            rod.MomentFromDeflection(0.25) / rod.stiffness() - 1e-3);
}

TEST(RodStatics, StaticDeflectionMatchesCantileverFormula) {
  // Tip force F: w = F L³/(3EI) and Γ = F L, so ψ ≈ w/L = Γ/c. The rod model
  // maps Γ → ψ → p_AT; at F = 0.01 N, ψ ≈ 0.009 rad the chord/arc difference
  // is L ψ³/3 ≈ 1e-7 m: 1e-6 m tolerance.
  const config::SystemConfig cfg;
  const RodStatics rod(cfg.rod, cfg.tip, ModelEffects::Nominal());
  const double F = 0.01, L = cfg.rod.length_m;
  const double w = F * L * L * L / (3 * cfg.rod.EI());
  const double psi = rod.DeflectionFromMoment(F * L);
  EXPECT_NEAR(rod.TipPositionInA(psi).y(), w, 1e-6);
}

TEST(RodStatics, ContactDistanceFromMomentSlope) {
  const config::SystemConfig cfg;
  const RodStatics rod(cfg.rod, cfg.tip, ModelEffects::Nominal());
  const double a = 0.3;
  const double slope = rod.ContactMoment(0.02, a) / 0.02;
  EXPECT_NEAR(slope, 3 * cfg.rod.EI() / a, 1e-12);
  EXPECT_NEAR(rod.ContactDistanceFromSlope(slope), a, 1e-12);
  EXPECT_NEAR(rod.ContactMoment(0.02, cfg.rod.length_m), rod.MomentFromDeflection(0.02),
              1e-12);
  EXPECT_TRUE(std::isnan(rod.ContactDistanceFromSlope(0.0)));
  EXPECT_TRUE(std::isnan(rod.ContactDistanceFromSlope(-1.0)));
  EXPECT_TRUE(std::isnan(rod.ContactMoment(0.1, 0.0)));
}

TEST(RodStatics, WallPointIsOneRadiusInsideAlongTheNormal) {
  const config::SystemConfig cfg;
  ModelEffects e = ModelEffects::Nominal();
  const Eigen::Vector3d p_WT(1, 2, 3), n_W(0, 2, 0);  // unnormalised on purpose
  EXPECT_TRUE(RodStatics(cfg.rod, cfg.tip, e).WallPoint(p_WT, n_W).isApprox(p_WT));
  e.tip_sphere_radius.enabled = true;
  const RodStatics rod(cfg.rod, cfg.tip, e);
  EXPECT_DOUBLE_EQ(rod.tip_radius(), 0.004);
  EXPECT_TRUE(rod.WallPoint(p_WT, n_W).isApprox(Eigen::Vector3d(1, 2 - 0.004, 3)));
  EXPECT_TRUE(rod.WallPoint(p_WT, Eigen::Vector3d::Zero()).isApprox(p_WT));
}

// Shortening along x_A, L − x_AT, of the elastica at the chord angle ψ.
double ElasticaShortening(double psi) {
  const config::RodConfig rod;
  const ElasticaSolution s = SolveElasticaForChordAngle(rod.EI(), rod.length_m, psi);
  EXPECT_TRUE(s.converged);
  return rod.length_m - s.p_AT.x();
}

TEST(RodStatics, LargeDeflectionShorteningMatchesElastica) {
  // SYSTEM.md: ≈ 0.6 w²/L, 2.9 mm at ψ = 0.1, 12 mm at 0.2. The quadratic form
  // neglects O(ψ⁴) terms: measured relative errors 0.08 % (0.05), 0.34 % (0.1),
  // 1.3 % (0.2); the tolerances (0.5 %, 1 %, 3 %) bound these and would catch
  // a wrong coefficient (0.5 instead of 0.6 is off by 17 %).
  const config::SystemConfig cfg;
  ModelEffects e = ModelEffects::Nominal();
  e.large_deflection.enabled = true;
  const RodStatics quad(cfg.rod, cfg.tip, e,
                        {RodStatics::LargeDeflectionModel::kQuadratic});
  const RodStatics elastica(cfg.rod, cfg.tip, e,
                            {RodStatics::LargeDeflectionModel::kElastica});
  const double psis[] = {0.05, 0.1, 0.2};
  const double tolerances[] = {0.005, 0.01, 0.03};
  for (int i = 0; i < 3; ++i) {
    const double psi = psis[i];
    const double exact = ElasticaShortening(psi);
    std::printf(
        "psi %.2f: shortening quadratic %.4f mm, elastica %.4f mm, "
        "nominal chord %.4f mm\n",
        psi, 1e3 * quad.Shortening(psi), 1e3 * exact,
        1e3 * cfg.rod.length_m * (1 - std::cos(psi)));
    EXPECT_NEAR(quad.Shortening(psi), exact, tolerances[i] * exact) << psi;
    // The table reproduces the direct solve (interpolation, 1e-7 L).
    EXPECT_NEAR(elastica.Shortening(psi), exact, 1e-7) << psi;
    EXPECT_NEAR(elastica.Shortening(-psi), exact, 1e-7) << psi;
  }
  EXPECT_NEAR(ElasticaShortening(0.1), 2.9e-3, 0.1e-3);
  EXPECT_NEAR(ElasticaShortening(0.2), 12e-3, 0.5e-3);
}

TEST(RodStatics, ApproximationRangesAgainstElastica) {
  // Scans ψ and reports where each form stays within 0.1 mm (tip position)
  // and 1 % (x-shortening, moment) of the elastica; asserts the ranges that
  // the headers state (rod.h, measurement_model.h), to the scan's 0.005 rad.
  const config::RodConfig rod;
  const double L = rod.length_m, c = 3 * rod.EI() / L;
  double chord_01mm = -1, quad_01mm = -1, quad_1pc = -1, moment_1pc = -1;
  for (double psi = 0.005; psi <= 0.6 + 1e-9; psi += 0.005) {
    const ElasticaSolution s = SolveElasticaForChordAngle(rod.EI(), L, psi);
    ASSERT_TRUE(s.converged);
    const Eigen::Vector2d chord(L * std::cos(psi), L * std::sin(psi));
    const Eigen::Vector3d q = TipPositionInA(psi, L, true);
    const double exact_short = L - s.p_AT.x();
    if (chord_01mm < 0 && (chord - s.p_AT).norm() > 1e-4) chord_01mm = psi - 0.005;
    if (quad_01mm < 0 && (q.head<2>() - s.p_AT).norm() > 1e-4) quad_01mm = psi - 0.005;
    if (quad_1pc < 0 && std::abs(L - q.x() - exact_short) > 0.01 * exact_short)
      quad_1pc = psi - 0.005;
    if (moment_1pc < 0 && std::abs(c * psi - s.base_moment) > 0.01 * s.base_moment)
      moment_1pc = psi - 0.005;
  }
  std::printf(
      "within 0.1 mm: nominal chord |psi| <= %.3f, quadratic <= %.3f rad; "
      "quadratic shortening within 1 %%: <= %.3f; c psi within 1 %%: <= %.3f\n",
      chord_01mm, quad_01mm, quad_1pc, moment_1pc);
  EXPECT_NEAR(chord_01mm, 0.045, 0.006);
  EXPECT_NEAR(quad_01mm, 0.175, 0.006);
  EXPECT_NEAR(quad_1pc, 0.17, 0.006);
  EXPECT_NEAR(moment_1pc, 0.245, 0.006);
}

TEST(RodStatics, MassPropertiesInWaterAndAir) {
  const config::SystemConfig cfg;
  const RodMassProperties air =
      ComputeRodMass(cfg.rod, cfg.tip, ModelEffects::Nominal(), 1.2);
  EXPECT_NEAR(air.lumped_mass_kg, 0.00117 + 33.0 / 140.0 * 0.0024, 1e-15);
  ModelEffects e;
  const RodMassProperties water = ComputeRodMass(cfg.rod, cfg.tip, e, 1000.0);
  const double rod_added = 1000.0 * M_PI * 0.00197 * 0.00197 / 4 * 0.491;
  const double sphere_added = 0.5 * 1000.0 * 4.0 / 3.0 * M_PI * std::pow(0.004, 3);
  EXPECT_NEAR(water.rod_added_mass_kg, rod_added, 1e-15);
  EXPECT_NEAR(water.sphere_added_mass_kg, sphere_added, 1e-15);
  EXPECT_NEAR(water.lumped_mass_kg,
              air.lumped_mass_kg + sphere_added + 33.0 / 140.0 * rod_added, 1e-15);
}

}  // namespace
}  // namespace feeler::model
