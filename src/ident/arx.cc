#include "feeler/ident/arx.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "feeler/common/error.h"
#include "feeler/ident/frf.h"

namespace feeler::ident {
namespace {

int InitialSamples(int na, int nb, int nk) { return std::max(na, nk + nb - 1); }

}  // namespace

bool ArxOptions::IsValid(std::string* error) const {
  const std::string p = "ArxOptions: ";
  if (na < 0 || na > 50) return common::Fail(error, p + "na must be in 0..50");
  if (nb < 1 || nb > 50) return common::Fail(error, p + "nb must be in 1..50");
  if (nk < 0 || nk > 1000) return common::Fail(error, p + "nk must be in 0..1000");
  if (!(validation_fraction >= 0.0 && validation_fraction <= 0.9))
    return common::Fail(error, p + "validation_fraction must be in [0, 0.9]");
  return true;
}

std::vector<double> ArxModel::Simulate(const std::vector<double>& u,
                                       const std::vector<double>& y_init) const {
  const int na = static_cast<int>(a.size()), nb = static_cast<int>(b.size());
  const size_t k0 = static_cast<size_t>(InitialSamples(na, nb, nk));
  std::vector<double> y(u.size(), 0.0);
  for (size_t k = 0; k < u.size(); ++k) {
    if (k < k0) {
      y[k] = k < y_init.size() ? y_init[k] : 0.0;
      continue;
    }
    double v = offset;
    for (int i = 1; i <= na; ++i) v -= a[i - 1] * y[k - i];
    for (int j = 1; j <= nb; ++j) v += b[j - 1] * u[k - nk - j + 1];
    y[k] = v;
  }
  return y;
}

std::vector<std::complex<double>> ArxModel::DiscretePoles() const {
  Eigen::VectorXd c(a.size() + 1);
  c[0] = 1.0;
  c.tail(a.size()) = a;
  return PolynomialRoots(c);
}

std::vector<std::complex<double>> ArxModel::ContinuousPoles() const {
  std::vector<std::complex<double>> s;
  for (const auto& z : DiscretePoles()) s.push_back(std::log(z) / sample_time_s);
  return s;
}

double ArxModel::DcGain() const { return b.sum() / (1.0 + a.sum()); }

double NrmseFitPercent(const std::vector<double>& y, const std::vector<double>& y_hat,
                       size_t begin) {
  if (y.size() != y_hat.size() || begin >= y.size())
    return std::numeric_limits<double>::quiet_NaN();
  double mean = 0.0;
  for (size_t k = begin; k < y.size(); ++k) mean += y[k];
  mean /= static_cast<double>(y.size() - begin);
  double num = 0.0, den = 0.0;
  for (size_t k = begin; k < y.size(); ++k) {
    num += (y[k] - y_hat[k]) * (y[k] - y_hat[k]);
    den += (y[k] - mean) * (y[k] - mean);
  }
  if (!(den > 0.0)) return num > 0.0 ? -std::numeric_limits<double>::infinity() : 100.0;
  return 100.0 * (1.0 - std::sqrt(num / den));
}

bool FitArx(const std::vector<double>& u, const std::vector<double>& y,
            double sample_time_s, const ArxOptions& options, ArxResult* result,
            std::string* error) {
  *result = ArxResult();
  if (!options.IsValid(error)) return false;
  const std::string p = "FitArx: ";
  if (u.size() != y.size())
    return common::Fail(error, p + "u has " + std::to_string(u.size()) + " samples, y " +
                                   std::to_string(y.size()));
  if (!(sample_time_s > 0.0) || !std::isfinite(sample_time_s))
    return common::Fail(error, p + "sample_time_s must be > 0");
  for (size_t k = 0; k < u.size(); ++k)
    if (!std::isfinite(u[k]) || !std::isfinite(y[k]))
      return common::Fail(error, p + "non-finite value at sample " + std::to_string(k));
  const int na = options.na, nb = options.nb, nk = options.nk;
  const int np = na + nb;
  const size_t k0 = static_cast<size_t>(InitialSamples(na, nb, nk));
  const size_t n = u.size();
  const size_t n_valid = static_cast<size_t>(std::floor(options.validation_fraction * n));
  const size_t n_train = n - n_valid;
  if (n_train < k0 + 10 * static_cast<size_t>(np))
    return common::Fail(
        error, p + "training part has " + std::to_string(n_train) +
                   " samples, need at least " + std::to_string(k0 + 10 * np) +
                   " for na=" + std::to_string(na) + ", nb=" + std::to_string(nb) +
                   ", nk=" + std::to_string(nk));
  if (n_valid > 0 && n_valid < k0 + 10)
    return common::Fail(error, p + "validation part has " + std::to_string(n_valid) +
                                   " samples, need at least " + std::to_string(k0 + 10));
  std::vector<double> u_train(u.begin(), u.begin() + n_train);
  if (IsConstant(u_train))
    return common::Fail(
        error, p + "the input is constant over the training part: no excitation");

  ArxModel& model = result->model;
  model.nk = nk;
  model.sample_time_s = sample_time_s;
  // Regression y[k] = φ[k]ᵀ θ, φ = (−y[k−1] … −y[k−na], u[k−nk] … u[k−nk−nb+1], 1).
  const int cols = np + (options.fit_offset ? 1 : 0);
  const size_t rows = n_train - k0;
  Eigen::MatrixXd Phi(rows, cols);
  Eigen::VectorXd Y(rows);
  for (size_t r = 0; r < rows; ++r) {
    const size_t k = k0 + r;
    for (int i = 1; i <= na; ++i) Phi(r, i - 1) = -y[k - i];
    for (int j = 1; j <= nb; ++j) Phi(r, na + j - 1) = u[k - nk - j + 1];
    if (options.fit_offset) Phi(r, np) = 1.0;
    Y[r] = y[k];
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(Phi);
  if (qr.rank() < cols)
    return common::Fail(error, p + "the regression is rank deficient (rank " +
                                   std::to_string(qr.rank()) + " < " +
                                   std::to_string(cols) +
                                   "): the input does not excite the model orders");
  const Eigen::VectorXd theta = qr.solve(Y);
  model.a = theta.head(na);
  model.b = theta.segment(na, nb);
  model.offset = options.fit_offset ? theta[np] : 0.0;

  result->num_train = n_train;
  result->num_validation = n_valid;
  {
    std::vector<double> y_train(y.begin(), y.begin() + n_train);
    result->fit_train_percent =
        NrmseFitPercent(y_train, model.Simulate(u_train, y_train), k0);
  }
  if (n_valid > 0) {
    std::vector<double> u_val(u.begin() + n_train, u.end()),
        y_val(y.begin() + n_train, y.end());
    result->fit_validation_percent =
        NrmseFitPercent(y_val, model.Simulate(u_val, y_val), k0);
  } else {
    result->fit_validation_percent = std::numeric_limits<double>::quiet_NaN();
  }
  result->discrete_poles = model.DiscretePoles();
  result->continuous_poles = model.ContinuousPoles();
  result->continuous_modes = ModesFromPoles(result->continuous_poles);
  for (const auto& z : result->discrete_poles) {
    if (std::abs(z) >= 1.0)
      result->warnings.push_back("ARX pole outside the unit circle (|z| = " +
                                 std::to_string(std::abs(z)) + "): unstable model");
    if (z.real() < 0.0 && std::abs(z.imag()) < 1e-12)
      result->warnings.push_back(
          "ARX pole on the negative real axis (z = " + std::to_string(z.real()) +
          "): no continuous-time equivalent");
  }
  return true;
}

}  // namespace feeler::ident
