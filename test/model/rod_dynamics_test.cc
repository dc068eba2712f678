#include "feeler/model/rod_dynamics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "common/scenario_run.h"
#include "feeler/sensors/haptic_decoder.h"
#include "feeler/sensors/haptic_frame.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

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

// The lumped free rod's force on the sensor: the shear Γ/L across the chord,
// by hand at Γ = 49.1 mN·m, ψ = 0.1 rad, L = 0.491 m: |F| = 0.1 N at
// 90° + 0.1 rad from x_A; a negative moment reverses it.
TEST(RodDynamics, FreeRodBaseForceIsTheShearAcrossTheChord) {
  const Eigen::Vector2d f = FreeRodBaseForce(0.0491, 0.1, 0.491);
  EXPECT_NEAR(f.x(), -0.1 * std::sin(0.1), 1e-15);
  EXPECT_NEAR(f.y(), 0.1 * std::cos(0.1), 1e-15);
  const Eigen::Vector2d g = FreeRodBaseForce(-0.0491, -0.1, 0.491);
  EXPECT_NEAR(g.x(), -0.1 * std::sin(0.1), 1e-15);
  EXPECT_NEAR(g.y(), -0.1 * std::cos(0.1), 1e-15);
}

// Against the simulator's own free frames: calib_yaw's first 1.5 s (the ROV
// turns from rest at once, the free rod bent by its drag and inertia up to
// Γ ≈ 11 mN·m: the decoder's zero frames), the FT's noise set to 0 (its
// zero offset is 5 σ · N(0, 1), so 0 too). Each free frame's raw (Fx, Fy)
// against FreeRodBaseForce at the truth's Γ and ψ. Tolerance 4e-4 N: the
// frame's fields round each channel to 1e-4 V (±5e-5 V), which the
// calibration rows of Fx, Fy (Σ|C_ij| 6.8 and 5.7) turn into at most 3.4e-4
// and 2.9e-4 N; the force itself reaches 20 mN (asserted above 10 mN, so
// that the comparison is not of zeros).
TEST(RodDynamics, FreeRodBaseForceIsTheSimulatorsFreeWrench) {
  sim::Scenario scenario;
  config::SystemConfig system;
  std::string error;
  ASSERT_TRUE(sim::LoadScenario(
      testing::ScenarioPath("calib_yaw"),
      {"duration_s=1.5", "seed=1", "config.sensors.ft.noise_std=[0,0,0,0,0,0]"},
      &scenario, &system, &error))
      << error;
  auto sim = sim::Simulator::Create(
      scenario, system, sim::ScenarioDirectory(testing::ScenarioPath("calib_yaw")),
      &error);
  ASSERT_NE(sim, nullptr) << error;
  struct Listener : sim::SimulationListener {
    std::vector<std::string> frames;
    std::vector<sim::AntennaTruth> truth;
    void OnHaptic(int64_t, const char* frame, const sim::AntennaTruth& t) override {
      frames.emplace_back(frame);
      truth.push_back(t);
    }
    void OnMotorCommand(int64_t, int, int) override {}
    void OnMocap(int64_t, const Eigen::Vector3d&, const Eigen::Quaterniond&) override {}
    void OnImu(int64_t, const Eigen::Vector3d&, const Eigen::Vector3d&) override {}
    void OnDepth(int64_t, double) override {}
    void OnTruePose(int64_t, const Eigen::Isometry3d&) override {}
  } l;
  sim->AddListener(&l);
  while (sim->Step()) {
  }
  ASSERT_TRUE(sim->error().empty()) << sim->error();
  const sensors::HapticDecoder decoder(
      sensors::HapticDecoder::Options::FromConfig(system));
  int free_frames = 0;
  double max_force = 0.0, max_err = 0.0;
  for (size_t k = 0; k < l.frames.size(); ++k) {
    if (l.truth[k].contact) continue;
    sensors::RawHapticFrame raw;
    ASSERT_EQ(sensors::ParseHapticFrame(l.frames[k], decoder.options().limits, &raw),
              sensors::FrameError::kNone);
    const sensors::Wrench w = decoder.RawWrench(raw);
    const Eigen::Vector2d f =
        FreeRodBaseForce(l.truth[k].gamma_N_m, l.truth[k].psi_rad, system.rod.length_m);
    max_err = std::max(max_err, (w.head<2>() - f).cwiseAbs().maxCoeff());
    max_force = std::max(max_force, f.norm());
    ++free_frames;
  }
  EXPECT_GE(free_frames, 100);  // 77 Hz over 1.5 s, no wall within reach
  EXPECT_GT(max_force, 0.01);
  EXPECT_LT(max_err, 4e-4);
}

}  // namespace
}  // namespace feeler::model
