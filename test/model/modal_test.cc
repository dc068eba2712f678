#include "feeler/model/modal.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "feeler/model/quadrature.h"
#include "feeler/model/rod_dynamics.h"

namespace feeler::model {
namespace {

using config::ModelEffects;

// The unscaled left side of SYSTEM.md §6's frequency equation.
double RawFrequencyEquation(double x, double mu) {
  return 1 + std::cos(x) * std::cosh(x) +
         mu * x * (std::cos(x) * std::sinh(x) - std::sin(x) * std::cosh(x));
}

TEST(ModalFrequencyEquation, CantileverRootsWithoutTipMass) {
  // μ = 0: the textbook clamped-free roots 1.875104, 4.694091, 7.854757,
  // 10.995541 (6 digits quoted: tolerance 1e-6).
  const std::vector<double> r = FrequencyEquationRoots(0.0, 4);
  ASSERT_EQ(r.size(), 4u);
  EXPECT_NEAR(r[0], 1.875104, 1e-6);
  EXPECT_NEAR(r[1], 4.694091, 1e-6);
  EXPECT_NEAR(r[2], 7.854757, 1e-6);
  EXPECT_NEAR(r[3], 10.995541, 1e-6);
}

TEST(ModalFrequencyEquation, RootsSatisfyTheEquation) {
  // Bisection to machine precision: the raw equation, whose slope grows like
  // cosh βL, vanishes to ~1e-15 · cosh βL · (1 + μ βL) at the roots.
  for (double mu : {0.0, 0.1, 0.49, 1.0, 5.0}) {
    const std::vector<double> r = FrequencyEquationRoots(mu, 8);
    for (size_t i = 0; i < r.size(); ++i) {
      const double scale = std::cosh(r[i]) * (1 + mu * r[i]) * r[i];
      EXPECT_LT(std::abs(RawFrequencyEquation(r[i], mu)), 1e-13 * scale)
          << mu << " " << i;
      if (i > 0) {
        EXPECT_GT(r[i], r[i - 1] + 1.0);  // no root skipped or repeated
      }
    }
  }
  // A heavy tip mass lowers the first root (μ = 1: 1.2479, Blevins table 8-8).
  EXPECT_NEAR(FrequencyEquationRoots(1.0, 1)[0], 1.2479, 1e-4);
}

TEST(ModalRod, ModesSatisfyTheTipBoundaryConditionsAndAreOrthonormal) {
  const config::SystemConfig cfg;
  const ModalRodDynamics rod(cfg.rod, cfg.tip, ModelEffects(), 1000.0, 8);
  const double L = cfg.rod.length_m;
  const RodMassProperties& m = rod.masses();
  for (int i = 0; i < 8; ++i) {
    const double b = rod.beta_L(i) / L;
    const double s = std::pow(b, 3) * std::abs(rod.ModeShape(i, L)) + 1.0;
    // No moment at the tip; tip-mass shear balance EI φ'''(L) = −ω² M φ(L).
    EXPECT_NEAR(rod.ModeCurvature(i, L) / (b * b), 0.0, 1e-8) << i;
    EXPECT_NEAR(cfg.rod.EI() * rod.ModeShear(i, L),
                -rod.omega(i) * rod.omega(i) * m.tip_mass_kg * rod.ModeShape(i, L),
                1e-8 * cfg.rod.EI() * s)
        << i;
    EXPECT_NEAR(rod.ModeShape(i, 0.0), 0.0, 1e-12);
    EXPECT_NEAR(rod.ModeSlope(i, 0.0), 0.0, 1e-9 * b);
  }
  // Orthonormality with 48-point quadrature (mode products are smooth,
  // ≤ 16 half waves: quadrature error ≪ 1e-10).
  double x[48], w[48];
  GaussLegendre(48, x, w);
  for (int i = 0; i < 8; ++i) {
    for (int j = 0; j < 8; ++j) {
      double mij = m.tip_mass_kg * rod.ModeShape(i, L) * rod.ModeShape(j, L);
      for (int k = 0; k < 48; ++k) {
        const double xx = 0.5 * L * (x[k] + 1);
        mij += 0.5 * L * w[k] * m.mass_per_length_kg_m * rod.ModeShape(i, xx) *
               rod.ModeShape(j, xx);
      }
      EXPECT_NEAR(mij, i == j ? 1.0 : 0.0, 1e-9) << i << " " << j;
    }
  }
}

TEST(ModalRod, FrequenciesOfTheDefaultRodInAirAndWater) {
  const config::SystemConfig cfg;
  ModelEffects air_effects;  // added mass on, but ρ = 1.2 in air
  for (double rho : {1.2, 1000.0}) {
    const ModalRodDynamics rod(cfg.rod, cfg.tip, air_effects, rho, 3);
    const RodMassProperties& m = rod.masses();
    const double L = cfg.rod.length_m;
    const double base =
        std::sqrt(cfg.rod.EI() / (m.mass_per_length_kg_m * std::pow(L, 4)));
    const RodDynamics lumped(cfg.rod, cfg.tip, air_effects, rho);
    std::printf(
        "rho %6.1f: mu %.4f, omega 1..3 = %.3f %.3f %.3f rad/s "
        "(%.3f %.3f %.3f Hz), lumped %.3f rad/s (%.3f Hz)\n",
        rho, rod.mass_ratio(), rod.omega(0), rod.omega(1), rod.omega(2),
        rod.omega(0) / (2 * M_PI), rod.omega(1) / (2 * M_PI), rod.omega(2) / (2 * M_PI),
        lumped.natural_frequency_rad_s(), lumped.natural_frequency_rad_s() / (2 * M_PI));
    for (int i = 0; i < 3; ++i) {
      // ω_i = (β_i L)² √(EI/(ρA L⁴)) with β_i L a root of the equation.
      EXPECT_NEAR(rod.omega(i), rod.beta_L(i) * rod.beta_L(i) * base,
                  1e-9 * rod.omega(i));
      EXPECT_NEAR(FrequencyEquation(rod.beta_L(i), rod.mass_ratio()), 0.0, 1e-12);
    }
    // The lumped single-mode model (Rayleigh's static shape, 33/140 of the
    // rod) overestimates ω₁ by at most 1.5 % (μ = 0, 3.567 vs 1.8751² =
    // 3.516) and less with a tip mass: 2 % tolerance; it must be above.
    EXPECT_NEAR(lumped.natural_frequency_rad_s(), rod.omega(0), 0.02 * rod.omega(0));
    EXPECT_GT(lumped.natural_frequency_rad_s(), rod.omega(0));
  }
}

TEST(ModalRod, StaticTipLoadConvergesToTheCantilever) {
  // Σ φ_i(L)²/ω_i² is the tip compliance L³/(3EI); the series converges like
  // 1/N³ (8 modes: < 0.01 %). The base moment converges slowly (like 1/N):
  // 8 modes within 3 % of F L.
  const config::SystemConfig cfg;
  ModalRodDynamics rod(cfg.rod, cfg.tip, ModelEffects::Nominal(), 1.2, 8);
  const double F = 0.05, L = cfg.rod.length_m;
  rod.SetStaticTipLoad(F);
  EXPECT_NEAR(rod.Deflection(L), F * L * L * L / (3 * cfg.rod.EI()),
              1e-4 * F * L * L * L / (3 * cfg.rod.EI()));
  EXPECT_NEAR(rod.BaseMoment(), F * L, 0.03 * F * L);
  ModalRodDynamics one(cfg.rod, cfg.tip, ModelEffects::Nominal(), 1.2, 1);
  one.SetStaticTipLoad(F);
  EXPECT_NEAR(one.Deflection(L), F * L * L * L / (3 * cfg.rod.EI()),
              0.02 * F * L * L * L / (3 * cfg.rod.EI()));
}

TEST(ModalRod, FreeVibrationConservesEnergyAndRingsAtOmega1) {
  // No damping, no drag: the exact per-mode update conserves each mode's
  // energy to round-off; one mode released from q₀ follows q₀ cos ω₁t.
  config::SystemConfig cfg;
  cfg.rod.damping_ratio = 0.0;
  ModalRodDynamics rod(cfg.rod, cfg.tip, ModelEffects::Nominal(), 1.2, 3);
  rod.SetStaticTipLoad(0.02);
  const double q0 = rod.q(0);
  const RodBaseMotion still;
  for (int k = 0; k < 1000; ++k) rod.Step(1e-3, still);
  EXPECT_NEAR(rod.q(0), q0 * std::cos(rod.omega(0) * 1.0), 1e-12 * std::abs(q0));
}

TEST(ModalRod, HeldTipGivesTheStaticContactForce) {
  // The tip held at the static deflection of F: the projection's constraint
  // force equals F in the static limit (the base moment then is the modal
  // series of the previous test). 8 modes, 1 kHz, 1 s of holding; the O(dt)
  // projection error and the damped transients are < 1 %.
  const config::SystemConfig cfg;
  ModalRodDynamics rod(cfg.rod, cfg.tip, ModelEffects::Nominal(), 1.2, 8);
  const double F = 0.05, L = cfg.rod.length_m;
  const double y = F * L * L * L / (3 * cfg.rod.EI());
  rod.SetStaticTipLoad(F);
  const RodBaseMotion still;
  for (int k = 0; k < 1000; ++k) rod.StepConstrained(1e-3, still, L, y, 0.0);
  EXPECT_NEAR(rod.Deflection(L), y, 1e-12);
  EXPECT_NEAR(rod.constraint_force(), F, 0.01 * F);
  EXPECT_NEAR(rod.BaseMoment(), F * L, 0.03 * F * L);
  // Free steps report no constraint force.
  rod.Step(1e-3, still);
  EXPECT_EQ(rod.constraint_force(), 0.0);
}

TEST(ModalRod, SteadySweepDeflectsLikeTheLumpedModel) {
  // A steady sweep in water (drag on, base turning at 0.5 rad/s) bends both
  // models the same way; the lumped model's drag uses the rigid chord, the
  // modal one the deflected shape: agreement to 5 %.
  const config::SystemConfig cfg;
  const ModelEffects e;  // defaults: drag and added mass on
  ModalRodDynamics modal(cfg.rod, cfg.tip, e, 1000.0, 3);
  RodDynamics lumped(cfg.rod, cfg.tip, e, 1000.0);
  RodBaseMotion base;
  base.angular_velocity = 0.5;
  for (int k = 0; k < 3000; ++k) {
    modal.Step(1e-3, base);
    lumped.Step(1e-3, base);
    base.angle += 0.5e-3;
  }
  ASSERT_LT(lumped.psi(), 0.0);  // drag bends the rod back
  EXPECT_NEAR(modal.BaseMoment(), lumped.BaseMoment(),
              0.05 * std::abs(lumped.BaseMoment()));
}

}  // namespace
}  // namespace feeler::model
