// Amplitude-independent natural frequency of a single-mode rod from its
// frequency response θ → Γ (the lumped model of SYSTEM.md §6).
//
// With the rod's inertia J = m L², stiffness c (Γ = c ψ) and any damping that,
// at the first harmonic, acts on the absolute chord velocity Θ̇ = θ̇ + ψ̇ with a
// coefficient b(ω) (linear drag, or the describing function of quadratic
// drag, whose b grows with the velocity amplitude and so changes along a
// chirp):
//   J Θ̈ + b Θ̇ + c Θ = c θ,   H = Γ/θ = c (Θ/θ − 1),
//   H/(c + H) = (ω² − j ω β)/ω_n²,   β = b/J,  ω_n² = c/J.
// The real part, Re(H/(c + H)) = ω²/ω_n², does not depend on the damping:
// ω_n and c are fitted to it (two parameters, Ceres, residuals
// √γ² (ω_n² Re(H/(c+H))/ω² − 1) over the points with coherence ≥
// min_coherence), and the imaginary part then gives an equivalent damping
// ratio per frequency, ζ_eq(ω) = β(ω)/(2 ω_n) = −ω_n Im(H/(c+H))/(2ω).
// A structural damping on ψ̇ (RodConfig::damping_ratio) breaks the identity
// only at second order in the damping.
//
// Where a linear transfer-function fit (tf_fit.h) is the general tool, this is
// for a rod in water, where the drag makes the damping, and so a linear fit,
// depend on the amplitude (SYSTEM.md §6).
#pragma once

#include <string>
#include <vector>

#include "feeler/ident/frf.h"

namespace feeler::ident {

struct RodFitOptions {
  double min_coherence = 0.5;  ///< Points below this γ² are left out (NaN: kept).
  double min_omega_rad_s = 0.0;
  double max_omega_rad_s = 1e300;
  double initial_omega_n_rad_s = 0.0;  ///< Start (≤ 0: the ω of the peak |H|).
  /// Start for c; ≤ 0: the best of a scan over 1e-2…1e2 × |H| at the top ω
  /// (ω_n in closed form for each c; the cost has local minima in c).
  double initial_stiffness_Nm_rad = 0.0;
};

struct RodFitResult {
  double omega_n_rad_s = 0.0;     ///< ω_n = √(c/J).
  double stiffness_Nm_rad = 0.0;  ///< c.
  double rms_residual = 0.0;      ///< RMS of the unweighted relative residuals.
  size_t num_points = 0;
  std::vector<double> omega_rad_s;  ///< The points used…
  std::vector<double> damping;      ///< …and ζ_eq there.
  bool solver_converged = false;
};

// False with a message if fewer than 3 points are usable or the fit gives a
// non-finite or non-positive ω_n or c.
bool FitRodNaturalFrequency(const FrequencyResponse& frf, const RodFitOptions& options,
                            RodFitResult* result, std::string* error);

}  // namespace feeler::ident
