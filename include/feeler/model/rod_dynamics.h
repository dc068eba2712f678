// Single-mode (lumped) rod dynamics, free and in contact (SYSTEM.md §6):
//
//   m L² Θ̈ = −Γ(ψ) + τ_drag + τ_inertial + τ_damping,    Θ = θ_abs + ψ,
//
// Θ the absolute chord angle in W, θ_abs = φ + θ the direction of x_A in W,
// ψ the deflection, Γ(ψ) the base moment (c ψ, c = 3EI/L with stiffness_scale;
// the elastica's moment if large deflection is on with the elastica model,
// see rod.h), m the lumped tip mass (sphere + 33/140 rod, plus the added mass
// C_A ρ (4/3) π r³ of the sphere and 33/140 of the rod's ρ C_A π d²/4 L if the
// added_mass effect is on).
//
//  τ_drag (quadratic_drag effect; 0 if off), water at rest, the rod taken
//   straight along the chord:
//     rod:    −∫₀ᴸ ½ ρ C_D d |v⊥(r)| v⊥(r) r dr,  v⊥(r) = e⊥·v_WA + r Θ̇,
//             6-point Gauss–Legendre (exact where v⊥ keeps its sign);
//     sphere: −L e⊥·(½ ρ C_D π r² |v| v),  v = v_WA + L Θ̇ e⊥ (full velocity).
//  τ_inertial = −m L e⊥·a_WA: the base translation's acceleration (the base's
//   angular acceleration enters through Θ̈ = θ̈_abs + ψ̈). The same lumped m is
//   used for rotation and translation, as in SYSTEM.md §6.
//  τ_damping = −2 ζ ω_n m L² ψ̇: a small linear structural damping, ζ =
//   RodConfig::damping_ratio (default 0.01), present whatever the effect
//   switches say (set it to 0 for an undamped rod).
//
// Integrator: classical RK4 on (ψ, ψ̇), the base motion extrapolated at
// constant linear and angular acceleration over the step. At the simulator's
// 1 kHz step ω_n dt ≈ 0.036 (air) — RK4's stability limit is 2.8 and its
// phase error ~(ω dt)⁴/120 per cycle is negligible. Any dt in (0, 0.01] s.
//
// Contact: in tip contact ψ is fixed by the geometry. The caller solves the
// contact (wall, θ, pose) for ψ and ψ̇ and calls SetState(ψ, ψ̇) instead of
// Step(); ContactForce() returns the wall force the motion requires (release
// when it would have to pull). Free motion: Step(dt, base).
//
//   RodDynamics rod(cfg.rod, cfg.tip, cfg.model, cfg.fluid_density());
//   for each 1 ms step:
//     RodBaseMotion base = MakeRodBaseMotion(yaw, nu, nu_dot, p_BA, θ, θ̇, θ̈);
//     if (in_contact) { rod.SetState(psi_c, psi_c_dot);
//                       F = rod.ContactForce(base, psi_c, psi_c_dot, psi_c_ddot); }
//     else            rod.Step(dt, base);
//     Γ = rod.BaseMoment();
//
// No allocation and no exceptions in Step/SetState/ContactForce.
#pragma once

#include <Eigen/Core>

#include "feeler/config/system_config.h"
#include "feeler/model/rod.h"

namespace feeler::model {

/// Planar motion of the antenna base A in W, relative to still water.
struct RodBaseMotion {
  double angle = 0.0;                 ///< θ_abs = φ + θ: x_A's direction in W (rad).
  double angular_velocity = 0.0;      ///< θ̇_abs (rad/s).
  double angular_acceleration = 0.0;  ///< θ̈_abs (rad/s²).
  Eigen::Vector2d v_WA = Eigen::Vector2d::Zero();  ///< Velocity of A's origin (m/s).
  Eigen::Vector2d a_WA = Eigen::Vector2d::Zero();  ///< Acceleration of A's origin (m/s²).
};

/// The base motion from the planar ROV state and the motor: yaw φ (rad),
/// nu = (u, v, r) and nu_dot in B (Fossen, SYSTEM.md §8), p_BA (m, only x, y
/// used), motor angle θ and its derivatives. Rigid-body kinematics:
///   v_WA = R(φ) [(u, v) + r × p_BA],
///   a_WA = R(φ) [(u̇ − r v, v̇ + r u) + ṙ × p_BA − r² p_BA].
RodBaseMotion MakeRodBaseMotion(double yaw, const Eigen::Vector3d& nu,
                                const Eigen::Vector3d& nu_dot,
                                const Eigen::Vector3d& p_BA, double theta,
                                double theta_dot, double theta_ddot);

/// The force (N, in A: x_A along the undeflected rod) that the lumped free
/// rod (SYSTEM.md §6) applies to the sensor at its base: the shear Γ / L
/// across the chord at deflection ψ, −Γ/L sin ψ along x_A and Γ/L cos ψ
/// along y_A, as the simulator's free frames carry it (sim/simulator.cc).
/// The decoder zeroes the wrench on its first frames: a rod bent then (drag
/// and inertia as the ROV starts to move) leaves this force in the zero of
/// every later frame, as its Γ in the moment's.
Eigen::Vector2d FreeRodBaseForce(double gamma_N_m, double psi_rad, double length_m);

class RodDynamics {
 public:
  /// fluid_density_kg_m3: SystemConfig::fluid_density() (water 1000, air 1.2).
  RodDynamics(const config::RodConfig& rod, const config::TipConfig& tip,
              const config::ModelEffects& effects, double fluid_density_kg_m3,
              const RodStatics::Options& statics_options = RodStatics::Options());

  const RodStatics& statics() const { return statics_; }
  const RodMassProperties& masses() const { return masses_; }
  double lumped_mass_kg() const { return masses_.lumped_mass_kg; }
  /// ω_n = √(c / (m L²)) (rad/s).
  double natural_frequency_rad_s() const { return omega_n_; }

  double psi() const { return psi_; }
  double psi_dot() const { return psi_dot_; }
  /// Γ(ψ) at the current state (N·m).
  double BaseMoment() const { return statics_.MomentFromDeflection(psi_); }

  /// Sets the state: at rest (Reset) or, in contact, from the geometry.
  void SetState(double psi, double psi_dot) {
    psi_ = psi;
    psi_dot_ = psi_dot;
  }
  void Reset() { SetState(0.0, 0.0); }

  /// Advances the free (no contact) rod by dt (s, > 0; dt <= 0 does nothing)
  /// under the base motion `base` at the start of the step.
  void Step(double dt, const RodBaseMotion& base);

  /// ψ̈ of the free rod at (ψ, ψ̇) for the base motion.
  double FreeDeflectionAcceleration(const RodBaseMotion& base, double psi,
                                    double psi_dot) const;
  /// The moments about A (N·m) at (ψ, ψ̇): quadratic drag (0 if the effect is
  /// off) and the base-translation inertial term.
  double DragMoment(const RodBaseMotion& base, double psi, double psi_dot) const;
  double InertialMoment(const RodBaseMotion& base, double psi) const;

  /// Tip contact: the force (N) the wall applies on the tip along e⊥ (the
  /// chord's normal, +90° from the chord) so that the rod follows (ψ, ψ̇, ψ̈):
  ///   F = (m L² Θ̈ + Γ(ψ) − τ_drag − τ_inertial − τ_damping) / L.
  double ContactForce(const RodBaseMotion& base, double psi, double psi_dot,
                      double psi_ddot) const;

 private:
  double ChordAngleAcceleration(const RodBaseMotion& base, double psi,
                                double psi_dot) const;

  RodStatics statics_;
  RodMassProperties masses_;
  double length_m_;
  double inertia_;  // m L²
  double omega_n_;
  double damping_;  // 2 ζ ω_n m L²
  bool drag_;
  double rod_drag_k_;     // ½ ρ C_D d
  double sphere_drag_k_;  // ½ ρ C_D π r²
  double gl_r_[6];        // Gauss–Legendre nodes on [0, L]
  double gl_w_[6];
  double psi_ = 0.0;
  double psi_dot_ = 0.0;
};

}  // namespace feeler::model
