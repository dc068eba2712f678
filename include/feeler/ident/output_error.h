// Output-error identification on the true sample stamps (tracker issue 20).
//
// The input is the command as the servo held it: u(t) = value[j] on
// [t_s[j], t_s[j+1]) (a zero-order hold, exact, no resampling). The model
//   y(t) = [K(s) N(s)/D(s)] u(t) + free response + offset
// (K a known series factor, e.g. the identified servo in front of the rod) is
// simulated exactly between the stamps: D's and K's poles p as first-order
// filters x' = p x + u, advanced by e^{ph} from stamp to stamp, and the output
// taken at each sample instant t_i (haptic stamp minus the FT latency, with its
// jitter). Nothing is interpolated, so the jitter adds no error.
//
// For fixed poles the output is linear in N's coefficients, the free response
// (one term per pole: any initial state, e.g. a rod still ringing) and the
// offset; these are solved by least squares (variable projection) and only
// the poles are searched, by Levenberg–Marquardt from a grid start: each
// pole pair as (ln ω_n, ln ζ), a real pole as ln a (pole −a).
//
// Held-out data: the samples are cut into blocks of `block_s`; every
// round(1/validation_fraction)-th block is left out of the cost (the
// simulation still runs through it), so that training and validation both
// span the whole chirp. Orders are compared by BIC on the validation samples:
//   BIC = N_v ln(RSS_v/N_v) + p ln N_v   (p: all parameters).
//
// The method's own error: the parameters' covariance σ²(JᵀJ)⁻¹ (J of the
// residuals on all samples, σ² their variance) gives the relative standard
// error of H(jω) = N/D at each frequency (RelativeStd); the trustworthy band
// is where it stays below a bound (identify.h).
#pragma once

#include <Eigen/Core>
#include <complex>
#include <cstdint>
#include <string>
#include <vector>

#include "feeler/ident/transfer_function.h"

namespace feeler::ident {

// A piecewise-constant input: value[j] from t_ns[j] until t_ns[j+1]
// (the last one held to the end; before t_ns[0], value[0]). t_ns strictly
// increasing. Stamps are integers so that equal intervals are exactly equal.
struct HeldSignal {
  std::vector<int64_t> t_ns;
  std::vector<double> value;
};

struct OeStructure {
  int numerator_order = 1;    ///< m ≥ 0 of N.
  int denominator_order = 2;  ///< n ≥ 1 of D: n/2 pole pairs, one real pole if odd.
  /// Known series factor K(s) before N/D (empty numerator: none).
  TransferFunction prefilter;
  bool offset = true;         ///< A constant added to y.
  bool initial_state = true;  ///< Free response of every pole (any initial state).
  /// The input acts delay_s after its stamps; with estimate_delay the delay
  /// is a parameter (started at delay_s, within ±20 ms), the last of
  /// OeFit::pole_params, in ms.
  double delay_s = 0.0;
  bool estimate_delay = false;
};

struct OeOptions {
  double validation_fraction = 0.25;  ///< Share of blocks held out, in [0, 0.5].
  double block_s = 0.5;               ///< Block length for the split.
  int max_iterations = 60;            ///< Levenberg–Marquardt iterations.
  /// Grid start of a new pole pair or real pole: ω_n log-spaced with this
  /// ratio over [grid_min_rad_s, grid_max_rad_s]; ζ of a pair from grid_zeta.
  double grid_ratio = 1.04;
  double grid_min_rad_s = 1.0;
  double grid_max_rad_s = 1000.0;
  std::vector<double> grid_zeta{0.05, 0.5};

  bool IsValid(std::string* error) const;
};

struct OeFit {
  OeStructure structure;
  TransferFunction model;               ///< N/D (K not included), highest power first.
  std::vector<double> pole_params;      ///< (ln ω_n, ln ζ) per pair, ln a, delay (ms).
  double delay_s = 0.0;                 ///< The input delay used (estimated or given).
  std::vector<Mode> modes;              ///< Of D.
  double fit_train_percent = 0.0;       ///< NRMSE fit on the training samples.
  double fit_validation_percent = 0.0;  ///< On the held-out samples.
  double fit_all_percent = 0.0;         ///< Final model (refitted on all samples).
  double bic_validation = 0.0;
  double noise_std = 0.0;  ///< RMS residual of the final model.
  size_t num_train = 0, num_validation = 0;
  int num_params = 0;  ///< Linear and pole parameters.
  int iterations = 0;
  /// Covariance of [N's coefficients (ascending), pole_params].
  Eigen::MatrixXd covariance;
  std::vector<double> prediction;  ///< ŷ at every sample (final model).
  /// Set by the order selection (identify.h): false if two of its modes lie
  /// within one resonance.
  bool admissible = true;

  // Relative standard error |δH|/|H| of N/D at ω (from `covariance`).
  double RelativeStd(double omega_rad_s) const;
};

// Fits the structure with the poles started at `initial_pole_params`
// (layout as OeFit::pole_params); the validation fit is that of the model
// fitted on the training samples, the final model is refitted on all.
// False with a message on bad sizes/options or a singular problem.
bool FitOutputError(const HeldSignal& u, const std::vector<int64_t>& t_sample_ns,
                    const std::vector<double>& y, const OeStructure& structure,
                    const std::vector<double>& initial_pole_params,
                    const OeOptions& options, OeFit* fit, std::string* error);

// Grid start for `structure` whose first (size of `fixed`) pole parameters are
// `fixed`, the remaining factor (one pair, or the real pole when the
// denominator order is odd and the pairs are all fixed) searched on the grid
// by the training cost. Returns the full parameter vector.
std::vector<double> GridStart(const HeldSignal& u,
                              const std::vector<int64_t>& t_sample_ns,
                              const std::vector<double>& y, const OeStructure& structure,
                              const std::vector<double>& fixed, const OeOptions& options);

// Fits a structure from scratch: factor by factor, each from the grid with
// the earlier ones kept, then all refined (FitOutputError).
bool FitOutputErrorFromGrid(const HeldSignal& u, const std::vector<int64_t>& t_sample_ns,
                            const std::vector<double>& y, const OeStructure& structure,
                            const OeOptions& options, OeFit* fit, std::string* error);

// What the fitted model leaves out, by frequency, from the data alone:
//   ΔY(ω) = Σ_k E(ω_k) U*(ω_k) / Σ_k |U(ω_k)|²  over ω_k within ±5 % of ω,
// with E the Hann-windowed Fourier integral of the residual over the sample
// instants (trapezoid weights on the true stamps) and U that of the held
// input (exact: the integral of the windowed steps, at the input's stamps
// shifted by delay_s). ΔY/K(jω) is then the correction to N/D that the data
// ask for (noise included: where the input is weak it is large). The
// trapezoid sums err by about (ωh)²/12 of the correction itself (h the frame
// period): an estimate of the model's error, not an exact one near Nyquist.
// Hann segments: 7, half overlapping.
// `omegas` increasing; returns one value per ω.
std::vector<std::complex<double>> UnmodelledResponse(
    const HeldSignal& u, double delay_s, const std::vector<int64_t>& t_sample_ns,
    const std::vector<double>& residual, const std::vector<double>& omegas);

// The response of `model` to the held input at the sample instants, from
// zero state at t_sample_ns[0] (the input held before it). For tests.
std::vector<double> SimulateHeldModel(const HeldSignal& u,
                                      const std::vector<int64_t>& t_sample_ns,
                                      const TransferFunction& model);

}  // namespace feeler::ident
