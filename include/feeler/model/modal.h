// N-mode rod dynamics (the higher_modes effect, SYSTEM.md §6): assumed modes
// of the clamped-free Euler–Bernoulli beam with a tip point mass.
//
// Beam: mass per length ρA (rod, plus ρ C_A π d²/4 with the added_mass effect),
// beam mass m_b = ρA L, tip mass M (sphere, plus C_A ρ (4/3) π r³), μ = M/m_b,
// stiffness EI (stiffness_scale applied). βL are the roots of
//   1 + cos βL cosh βL + μ βL (cos βL sinh βL − sin βL cosh βL) = 0,
// ω_i = (β_i L)² √(EI / (ρA L⁴)). Mode shapes
//   φ_i(x) = cosh βx − cos βx − σ (sinh βx − sin βx),
//   σ = (cosh βL + cos βL)/(sinh βL + sin βL)   (no moment at the tip),
// evaluated in a cancellation-free form and mass-normalised:
// ∫ ρA φ_i φ_j dx + M φ_i(L) φ_j(L) = δ_ij. The lateral deflection in A is
// y(x, t) = Σ q_i(t) φ_i(x), the base moment Γ = EI y''(0) = EI Σ q_i φ_i''(0).
//
// Modal equations, in the base frame A (rotating and translating):
//   q̈_i + 2 ζ ω_i q̇_i + ω_i² q_i = Q_i,
//   Q_i = ∫ f(x) φ_i(x) dx + F_tip φ_i(L),
//   f(x)  = −ρA (e⊥·a_WA + x θ̈_abs) − ½ ρ C_D d |v⊥| v⊥,
//   F_tip = −M (e⊥·a_WA + L θ̈_abs) − ½ ρ C_D π r² |v| v⊥,
//   v⊥(x) = e⊥·v_WA + x θ̇_abs + ẏ(x),  e⊥ = y_A in W,
// drag only with the quadratic_drag effect, ζ = RodConfig::damping_ratio (a
// small linear structural damping on every mode). The centrifugal stiffening
// and Coriolis terms of the rotating base (θ̇_abs² ≪ ω_1²) are neglected; the
// sphere's drag uses its full velocity magnitude.
// Integrals: 24-point Gauss–Legendre (modes up to 8, ≤ 8 half-waves).
//
// Integrator: each mode is advanced by the exact solution of the damped
// oscillator with Q_i held over the step (zero-order hold, forcing from the
// state at the start of the step). Unconditionally stable: the 8th mode
// (~1.6 kHz) does not limit the simulator's 1 kHz step; the forcing's
// first-order hold error is O(dt) on the drag and base-acceleration terms.
//
// Contact: StepConstrained() holds the lateral deflection at a distance a
// along the rod (tip: a = L) to a value the caller gives (from the wall
// geometry, y_a ≈ a ψ for tip contact): a free step, then the projection of q
// and q̇ onto the constraint in the modal mass metric (the smallest change of
// kinetic energy); the constraint force is the impulse of the velocity
// projection divided by dt (exact in the static limit).
//
// No allocation and no exceptions in Step/StepConstrained.
#pragma once

#include <array>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/model/rod.h"
#include "feeler/model/rod_dynamics.h"

namespace feeler::model {

/// Left side of the frequency equation divided by cosh βL (same roots,
/// bounded): 1/cosh x + cos x + μ x (cos x tanh x − sin x), x = βL.
double FrequencyEquation(double beta_L, double mu);

/// The first n roots βL (ascending) of the frequency equation for the mass
/// ratio μ >= 0: a scan for sign changes (step 0.01) and bisection to machine
/// precision. Setup-time (allocates). Aborts if n < 1 or μ < 0.
std::vector<double> FrequencyEquationRoots(double mu, int n);

class ModalRodDynamics {
 public:
  static constexpr int kMaxModes = 8;

  /// num_modes in [1, kMaxModes] (aborts otherwise); by default
  /// effects.higher_modes.value. fluid_density_kg_m3: SystemConfig::fluid_density().
  ModalRodDynamics(const config::RodConfig& rod, const config::TipConfig& tip,
                   const config::ModelEffects& effects, double fluid_density_kg_m3,
                   int num_modes);
  ModalRodDynamics(const config::RodConfig& rod, const config::TipConfig& tip,
                   const config::ModelEffects& effects, double fluid_density_kg_m3)
      : ModalRodDynamics(rod, tip, effects, fluid_density_kg_m3,
                         static_cast<int>(effects.higher_modes.value)) {}

  int num_modes() const { return n_; }
  double mass_ratio() const { return mu_; }
  double beta_L(int i) const { return beta_L_[i]; }
  /// ω_i (rad/s), i in [0, num_modes).
  double omega(int i) const { return omega_[i]; }
  const RodMassProperties& masses() const { return masses_; }

  /// Mass-normalised mode shape φ_i(x) and its derivatives (x in [0, L]).
  double ModeShape(int i, double x) const { return Shape(i, x, 0); }
  double ModeSlope(int i, double x) const { return Shape(i, x, 1); }
  double ModeCurvature(int i, double x) const { return Shape(i, x, 2); }
  double ModeShear(int i, double x) const { return Shape(i, x, 3); }

  // State: modal coordinates q_i and rates (unit modal mass).
  double q(int i) const { return q_[i]; }
  double q_dot(int i) const { return q_dot_[i]; }
  /// Sets mode i's coordinate and rate (i in [0, num_modes); others ignored).
  void SetModeState(int i, double q, double q_dot) {
    if (i < 0 || i >= n_) return;
    q_[i] = q;
    q_dot_[i] = q_dot;
  }
  void Reset();
  /// Sets the state to the static shape under a tip force F (N, along y_A):
  /// q_i = F φ_i(L) / ω_i², q̇ = 0.
  void SetStaticTipLoad(double force);

  /// Lateral deflection y(x) (m, along y_A) and its rate.
  double Deflection(double x) const;
  double DeflectionRate(double x) const;
  /// ψ = atan2(y(L), L) (small-deflection chord angle, rad).
  double ChordAngle() const;
  /// Γ = EI Σ q_i φ_i''(0) (N·m).
  double BaseMoment() const;
  /// The constraint force (N, along y_A) of the last StepConstrained, 0 after Step.
  double constraint_force() const { return constraint_force_; }

  /// Free step of dt (s, > 0; dt <= 0 does nothing).
  void Step(double dt, const RodBaseMotion& base);
  /// Step with the deflection at distance a (m, 0 < a <= L, clamped) held at
  /// y_a (m) moving at y_a_dot (m/s) at the end of the step.
  void StepConstrained(double dt, const RodBaseMotion& base, double a, double y_a,
                       double y_a_dot);

 private:
  double Shape(int i, double x, int derivative) const;
  void Forces(const RodBaseMotion& base, double* Q) const;

  int n_;
  double length_m_;
  double EI_;
  double mu_;
  RodMassProperties masses_;
  double zeta_;
  bool drag_;
  double rod_drag_k_;
  double sphere_drag_k_;
  std::array<double, kMaxModes> beta_L_{};
  std::array<double, kMaxModes> beta_{};
  std::array<double, kMaxModes> sigma_{};
  std::array<double, kMaxModes> epsilon_{};  // 1 − σ, computed without cancellation
  std::array<double, kMaxModes> scale_{};    // mass normalisation
  std::array<double, kMaxModes> omega_{};
  static constexpr int kPoints = 24;
  std::array<double, kPoints> x_{};  // quadrature nodes on [0, L]
  std::array<double, kPoints> w_{};
  std::array<std::array<double, kPoints>, kMaxModes> phi_at_x_{};
  std::array<double, kMaxModes> phi_tip_{};
  std::array<double, kMaxModes> q_{};
  std::array<double, kMaxModes> q_dot_{};
  double constraint_force_ = 0.0;
};

}  // namespace feeler::model
