// ARX(na, nb, nk) model identified by linear least squares on uniformly
// sampled time-domain data (SYSTEM.md §5: the motor θ* → θ was identified this
// way with na = 2, nb = 2, nk = 1):
//   y[k] + a1 y[k−1] + … + a_na y[k−na] = b1 u[k−nk] + … + b_nb u[k−nk−nb+1] + e[k].
// The data are split in a training part (first 1 − validation_fraction) and a
// validation part (the rest). The model is judged by *simulation* (ŷ from u
// only, the first max(na, nk + nb − 1) samples of each part taken from the
// measured y as initial conditions), not by one-step prediction, with the
// NRMSE fit of SYSTEM.md §5: fit = 100·(1 − ‖y − ŷ‖/‖y − mean(y)‖).
// With fit_offset a constant c is estimated with the coefficients (right-hand
// side + c): it absorbs offsets of θ or θ* (encoder zero, a reference offset)
// without the bias that removing the sample means would bring when the log
// does not start and end at rest.
//
// The discrete poles z_i (roots of z^na + a1 z^(na−1) + … + a_na) are mapped to
// continuous poles s_i = log(z_i)/Ts (principal branch) for comparison with
// G(s) = (−8.13 s + 1597)/(s² + 68.11 s + 1597). A negative real z-pole has no
// continuous equivalent (it maps to Im s = π/Ts) and is flagged in warnings.
// ARX is biased when the noise is not white in the equation error (e.g. noise
// on y only); use high SNR or a longer test.
#pragma once

#include <Eigen/Core>
#include <complex>
#include <string>
#include <vector>

#include "feeler/ident/transfer_function.h"

namespace feeler::ident {

struct ArxOptions {
  int na = 2;                        ///< Output lags (≥ 0).
  int nb = 2;                        ///< Input coefficients (≥ 1).
  int nk = 1;                        ///< Input delay in samples (≥ 0).
  double validation_fraction = 0.3;  ///< Held-out tail of the data, in [0, 0.9].
  bool fit_offset = true;            ///< Estimate a constant term c.

  bool IsValid(std::string* error) const;
};

struct ArxModel {
  Eigen::VectorXd a;  ///< a1 … a_na.
  Eigen::VectorXd b;  ///< b1 … b_nb.
  int nk = 1;
  double sample_time_s = 0.0;
  double offset = 0.0;  ///< Constant term c of the equation (0 without fit_offset).

  // Simulates from u, with y[k] = y_init[k] for the first max(na, nk+nb−1)
  // samples (fewer if y_init is shorter: 0). Returns
  // the same size as u.
  std::vector<double> Simulate(const std::vector<double>& u,
                               const std::vector<double>& y_init) const;
  // Discrete poles (roots of z^na + a1 z^(na−1) + … ).
  std::vector<std::complex<double>> DiscretePoles() const;
  // log(z)/Ts for each discrete pole (rad/s).
  std::vector<std::complex<double>> ContinuousPoles() const;
  // Σb/(1 + Σa) (the offset aside).
  double DcGain() const;
};

struct ArxResult {
  ArxModel model;
  double fit_train_percent = 0.0;  ///< Simulation fit on the training part.
  double fit_validation_percent =
      0.0;  ///< Simulation fit on the validation part (NaN if none).
  size_t num_train = 0;
  size_t num_validation = 0;
  std::vector<std::complex<double>> discrete_poles;
  std::vector<std::complex<double>> continuous_poles;  ///< rad/s.
  std::vector<Mode> continuous_modes;                  ///< ω_n, ζ of complex pairs.
  std::vector<std::string> warnings;
};

// Identifies the ARX model from u, y (same size, sample time sample_time_s).
// Returns false with a message if the options are invalid, the sizes differ, a
// value is not finite, the training or validation part is too short (fewer
// than 10 × the number of parameters, resp. 10 + the initial samples), the
// input is constant, or the regression is rank deficient.
bool FitArx(const std::vector<double>& u, const std::vector<double>& y,
            double sample_time_s, const ArxOptions& options, ArxResult* result,
            std::string* error);

// 100·(1 − ‖y − ŷ‖/‖y − mean(y)‖) over samples [begin, y.size()).
double NrmseFitPercent(const std::vector<double>& y, const std::vector<double>& y_hat,
                       size_t begin = 0);

}  // namespace feeler::ident
