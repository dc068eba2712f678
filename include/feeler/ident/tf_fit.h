// Parametric fit of a continuous-time transfer function to a frequency
// response (frf.h):
//   Ĥ(s) = (b_m s^m + … + b_0)/(s^n + a_{n−1} s^{n−1} + … + a_0)   (monic, no delay)
// minimising Σ_i w_i |H(jω_i) − Ĥ(jω_i)|² (real and imaginary parts as two
// residuals) with Ceres (Levenberg–Marquardt, automatic derivatives), started
// from a linear Levy / Sanathanan–Koerner iteration solved with Eigen. The
// frequency axis is scaled by the geometric mean of the band for conditioning.
// Unstable poles of the linear start are mirrored into the left half plane; the
// final model is not constrained (an unstable result is flagged in `warnings`).
//
// Limits: orders must be chosen by the user; at least (m + n)/2 + 1 points are
// needed (two equations per point, m + n + 1 unknowns); fewer than m + n + 1
// points gives a warning. The fit percentage is
// 100·(1 − ‖H − Ĥ‖/‖H − mean(H)‖) over the points used (unweighted, complex
// norms), as SYSTEM.md §5's NRMSE.
#pragma once

#include <string>
#include <vector>

#include "feeler/ident/frf.h"
#include "feeler/ident/transfer_function.h"

namespace feeler::ident {

struct TfFitOptions {
  enum class Weighting {
    kUniform,                    ///< w = 1 (absolute error: dominated by the peak).
    kInverseMagnitude,           ///< w = 1/|H|² (relative error over the band).
    kCoherence,                  ///< w = γ² (1 where γ² is NaN).
    kCoherenceInverseMagnitude,  ///< w = γ²/|H|².
  };
  int numerator_order = 0;    ///< m ≥ 0.
  int denominator_order = 2;  ///< n ≥ 1, ≥ m (proper).
  Weighting weighting = Weighting::kCoherenceInverseMagnitude;  ///< Residual weights.
  double min_omega_rad_s = 0.0;    ///< Use points with ω ≥ this.
  double max_omega_rad_s = 1e300;  ///< Use points with ω ≤ this.
  int linear_iterations = 30;  ///< Sanathanan–Koerner iterations (the first is Levy's).
  int max_solver_iterations = 200;  ///< Ceres iterations.

  bool IsValid(std::string* error) const;
};

struct TfFitResult {
  TransferFunction model;  ///< Numerator and monic denominator.
  std::vector<std::complex<double>> poles;
  std::vector<std::complex<double>> zeros;
  std::vector<Mode> modes;            ///< Complex pole pairs: ω_n, ζ.
  double fit_percent = 0.0;           ///< Final model over the points used.
  double initial_fit_percent = 0.0;   ///< Linear (SK) start.
  size_t num_points = 0;              ///< Points used.
  bool solver_converged = false;      ///< Ceres reported convergence.
  std::string solver_report;          ///< Ceres BriefReport().
  std::vector<std::string> warnings;  ///< Unstable poles, few points, …
};

// Fits the model to `frf`. Returns false with a message if the options are
// invalid, too few points are in the band, or the linear start fails
// (singular). A Ceres failure keeps the linear start and adds a warning.
bool FitTransferFunction(const FrequencyResponse& frf, const TfFitOptions& options,
                         TfFitResult* result, std::string* error);

// 100·(1 − ‖H − Ĥ‖/‖H − mean(H)‖) over the points of frf.
double FrfFitPercent(const FrequencyResponse& frf, const TransferFunction& model);

}  // namespace feeler::ident
