#include "feeler/model/rod_dynamics.h"

#include <gtest/gtest.h>

#include <cmath>

namespace feeler::model {
namespace {

using config::ModelEffects;

config::SystemConfig Undamped() {
  config::SystemConfig cfg;
  cfg.rod.damping_ratio = 0.0;
  return cfg;
}

TEST(RodDynamics, FreeOscillationMatchesTheHarmonicSolution) {
  // Nominal model (no drag), no damping, base at rest: ψ(t) = ψ₀ cos ω_n t.
  // RK4 at 1 kHz: relative phase error ≈ (ω dt)⁴/120 · ω t ≈ 5e-7 over 1 s
  // (ω dt = 0.036); 2e-6 ψ₀ bounds it and is far below any modelling error.
  const config::SystemConfig cfg = Undamped();
  RodDynamics rod(cfg.rod, cfg.tip, ModelEffects::Nominal(), 1.2);
  const double m = 0.00117 + 33.0 / 140.0 * 0.0024, L = 0.491;
  const double omega = std::sqrt(3 * cfg.rod.EI() / L / (m * L * L));
  EXPECT_NEAR(rod.natural_frequency_rad_s(), omega, 1e-12);
  const double psi0 = 0.05;
  rod.SetState(psi0, 0.0);
  const RodBaseMotion still;
  for (int k = 1; k <= 1000; ++k) {
    rod.Step(1e-3, still);
    ASSERT_NEAR(rod.psi(), psi0 * std::cos(omega * k * 1e-3), 2e-6 * psi0) << k;
  }
}

TEST(RodDynamics, StructuralDampingDecaysAtZetaOmega) {
  // ψ envelope e^{−ζ ω t}: the amplitude A = |(ψ, (ψ̇ + ζωψ)/ω_d)| of the
  // damped oscillator decays exactly so; RK4's error after 2 s is ~1e-6 A.
  const config::SystemConfig cfg;  // ζ = 0.01
  RodDynamics rod(cfg.rod, cfg.tip, ModelEffects::Nominal(), 1.2);
  rod.SetState(0.05, 0.0);
  const RodBaseMotion still;
  for (int k = 0; k < 2000; ++k) rod.Step(1e-3, still);
  const double w = rod.natural_frequency_rad_s(), z = 0.01;
  const double wd = w * std::sqrt(1 - z * z);
  const double amp = std::hypot(rod.psi(), (rod.psi_dot() + z * w * rod.psi()) / wd);
  const double amp0 = std::hypot(0.05, z * w * 0.05 / wd);
  EXPECT_NEAR(amp, amp0 * std::exp(-z * w * 2.0), 1e-6 * amp0);
}

TEST(RodDynamics, SteadySweepDeflectionMatchesDragClosedForm) {
  // Base turning at a constant ω in still water, drag on: at steady state
  // Γ(ψ) = τ_drag, with (SYSTEM.md §6) τ_drag = −½ρC_D d ω² L⁴/4 (rod) −
  // L ½ρC_D π r² (L ω)² (sphere) for the small ψ reached (the chord rate is
  // ω). The Gauss–Legendre rule is exact for r³ and the transient decays at
  // ~27 s⁻¹ (linearised drag): 1e-6 relative after 4 s. (Γ is the elastica's
  // moment here, large deflection being on by default; Γ/c is 1e-4 off ψ.)
  const config::SystemConfig cfg;
  const ModelEffects e;  // drag and added mass on
  RodDynamics rod(cfg.rod, cfg.tip, e, 1000.0);
  RodBaseMotion base;
  base.angular_velocity = 0.8;
  for (int k = 0; k < 4000; ++k) {
    rod.Step(1e-3, base);
    base.angle += 0.8e-3;
  }
  const double rho = 1000, L = 0.491, w = 0.8, r = 0.004;
  const double tau = -0.5 * rho * 1.2 * 0.00197 * w * w * std::pow(L, 4) / 4 -
                     L * 0.5 * rho * 0.47 * M_PI * r * r * (L * w) * (L * w);
  EXPECT_NEAR(rod.BaseMoment(), tau, 1e-6 * std::abs(tau));
  EXPECT_NEAR(rod.psi(), tau / rod.statics().stiffness(), 1e-3 * std::abs(rod.psi()));
  EXPECT_LT(rod.psi(), 0.0);
  // With the quadratic_drag effect off the sweep does not bend the rod.
  ModelEffects no_drag = e;
  no_drag.quadratic_drag.enabled = false;
  EXPECT_EQ(RodDynamics(cfg.rod, cfg.tip, no_drag, 1000.0).DragMoment(base, 0.0, 0.0),
            0.0);
}

TEST(RodDynamics, BaseAccelerationBendsTheRodBack) {
  // The base accelerating at a along y_A (rod along x_A), nominal model: the
  // equilibrium ψ = −m L a cos ψ / c, where the free acceleration vanishes
  // (to round-off).
  const config::SystemConfig cfg;
  const RodDynamics rod(cfg.rod, cfg.tip, ModelEffects::Nominal(), 1.2);
  RodBaseMotion base;
  base.a_WA = Eigen::Vector2d(0.0, 2.0);
  const double psi = -rod.lumped_mass_kg() * 0.491 * 2.0 / rod.statics().stiffness();
  // The chord tilts by ψ, so e⊥·a = a cos ψ: solve the small fixed point.
  double p = psi;
  for (int i = 0; i < 5; ++i) p = psi * std::cos(p);
  EXPECT_NEAR(rod.FreeDeflectionAcceleration(base, p, 0.0), 0.0, 1e-12);
}

TEST(RodDynamics, ContactForceBalancesTheSpringAtRest) {
  // Static tip contact: F = c ψ / L (the wall pushes along e⊥ for ψ > 0).
  const config::SystemConfig cfg;
  const RodDynamics rod(cfg.rod, cfg.tip, ModelEffects::Nominal(), 1.2);
  const RodBaseMotion still;
  EXPECT_NEAR(rod.ContactForce(still, 0.1, 0.0, 0.0),
              rod.statics().stiffness() * 0.1 / 0.491, 1e-12);
  // Consistency with the free equation: the force is zero on the free path.
  RodBaseMotion moving;
  moving.angular_velocity = 0.3;
  moving.a_WA = Eigen::Vector2d(0.1, -0.2);
  const double acc = rod.FreeDeflectionAcceleration(moving, 0.02, 0.1);
  EXPECT_NEAR(rod.ContactForce(moving, 0.02, 0.1, acc), 0.0, 1e-12);
}

TEST(RodDynamics, AddedMassLowersTheFrequencyInWater) {
  const config::SystemConfig cfg;
  const ModelEffects e;
  const RodDynamics air(cfg.rod, cfg.tip, e, 1.2);
  const RodDynamics water(cfg.rod, cfg.tip, e, 1000.0);
  ModelEffects no_added = e;
  no_added.added_mass.enabled = false;
  const RodDynamics water_no_added(cfg.rod, cfg.tip, no_added, 1000.0);
  EXPECT_LT(water.natural_frequency_rad_s(), 0.92 * air.natural_frequency_rad_s());
  EXPECT_DOUBLE_EQ(water_no_added.lumped_mass_kg(), 0.00117 + 33.0 / 140.0 * 0.0024);
}

TEST(RodDynamics, BaseMotionFromTheRovState) {
  // Pure yaw rate r about the centre of mass, ROV heading 90°: A at (0, h)
  // moves with speed r h along −x_W; centripetal acceleration r² h towards B.
  const Eigen::Vector3d nu(0, 0, 0.5), nu_dot(0, 0, 0), p_BA(0.3, 0, 0);
  const RodBaseMotion b = MakeRodBaseMotion(M_PI / 2, nu, nu_dot, p_BA, 0.1, 0.2, 0.3);
  EXPECT_NEAR(b.angle, M_PI / 2 + 0.1, 1e-15);
  EXPECT_NEAR(b.angular_velocity, 0.7, 1e-15);
  EXPECT_NEAR(b.angular_acceleration, 0.3, 1e-15);
  EXPECT_TRUE(b.v_WA.isApprox(Eigen::Vector2d(-0.15, 0.0), 1e-12));
  EXPECT_TRUE(b.a_WA.isApprox(Eigen::Vector2d(0.0, -0.075), 1e-12));
}

}  // namespace
}  // namespace feeler::model
