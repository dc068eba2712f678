#include "feeler/ident/tf_fit.h"

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "feeler/common/error.h"

namespace feeler::ident {
namespace {

// Real and imaginary parts of j^k.
inline void JPower(int k, double* re, double* im) {
  switch (k % 4) {
    case 0:
      *re = 1;
      *im = 0;
      break;
    case 1:
      *re = 0;
      *im = 1;
      break;
    case 2:
      *re = -1;
      *im = 0;
      break;
    default:
      *re = 0;
      *im = -1;
      break;
  }
}

// Residual of one frequency point, in the scaled frequency ω' = ω/ω0:
//   r = √w · (H − N(jω')/D(jω'))  split in (Re, Im),
// N(jω') = Σ_k b_k (jω')^k, D(jω') = (jω')^n + Σ_{k<n} a_k (jω')^k.
// Parameter block (one, size m + 1 + n): b_0…b_m, a_0…a_{n−1} (ascending).
struct FrfResidual {
  FrfResidual(double omega, std::complex<double> h, double sqrt_w, int m, int n)
      : omega(omega), h(h), sqrt_w(sqrt_w), m(m), n(n) {}

  template <typename T>
  bool operator()(T const* const* params, T* residual) const {
    const T* p = params[0];
    T nr(0.0), ni(0.0), dr(0.0), di(0.0);
    double wk = 1.0;
    for (int k = 0; k <= std::max(m, n); ++k, wk *= omega) {
      double cr, ci;
      JPower(k, &cr, &ci);
      if (k <= m) {
        nr += p[k] * (cr * wk);
        ni += p[k] * (ci * wk);
      }
      if (k < n) {
        dr += p[m + 1 + k] * (cr * wk);
        di += p[m + 1 + k] * (ci * wk);
      } else if (k == n) {
        dr += T(cr * wk);
        di += T(ci * wk);
      }
    }
    const T den = dr * dr + di * di;
    if (!(den > T(0.0))) return false;
    const T hr = (nr * dr + ni * di) / den;
    const T hi = (ni * dr - nr * di) / den;
    residual[0] = sqrt_w * (h.real() - hr);
    residual[1] = sqrt_w * (h.imag() - hi);
    return true;
  }

  double omega;
  std::complex<double> h;
  double sqrt_w;
  int m, n;
};

// Polynomial Σ c_k (jω)^k with ascending coefficients; leading 1 at power `monic`
// if monic >= 0.
std::complex<double> PolyAscending(const Eigen::VectorXd& c, double omega,
                                   int monic = -1) {
  const std::complex<double> s(0.0, omega);
  std::complex<double> acc = monic >= 0 ? 1.0 : 0.0;
  const int top = monic >= 0 ? monic - 1 : static_cast<int>(c.size()) - 1;
  for (int k = top; k >= 0; --k) acc = acc * s + c[k];
  return acc;
}

// Model from the parameter vector (scaled, ascending) to a TransferFunction in
// rad/s (highest power first).
TransferFunction Unscale(const Eigen::VectorXd& x, int m, int n, double w0) {
  TransferFunction tf;
  tf.numerator.resize(m + 1);
  tf.denominator.resize(n + 1);
  for (int k = 0; k <= m; ++k) tf.numerator[m - k] = x[k] * std::pow(w0, n - k);
  tf.denominator[0] = 1.0;
  for (int k = 0; k < n; ++k) tf.denominator[n - k] = x[m + 1 + k] * std::pow(w0, n - k);
  return tf;
}

}  // namespace

bool TfFitOptions::IsValid(std::string* error) const {
  const std::string p = "TfFitOptions: ";
  if (numerator_order < 0) return common::Fail(error, p + "numerator_order must be >= 0");
  if (denominator_order < 1)
    return common::Fail(error, p + "denominator_order must be >= 1");
  if (numerator_order > denominator_order)
    return common::Fail(
        error, p + "numerator_order must be <= denominator_order (proper model)");
  if (denominator_order > 20)
    return common::Fail(error, p + "denominator_order must be <= 20");
  if (!(min_omega_rad_s >= 0.0) || !(max_omega_rad_s > min_omega_rad_s))
    return common::Fail(error, p + "need 0 <= min_omega_rad_s < max_omega_rad_s");
  if (linear_iterations < 1)
    return common::Fail(error, p + "linear_iterations must be >= 1");
  if (max_solver_iterations < 0)
    return common::Fail(error, p + "max_solver_iterations must be >= 0");
  return true;
}

double FrfFitPercent(const FrequencyResponse& frf, const TransferFunction& model) {
  if (frf.points.empty()) return 0.0;
  std::complex<double> mean = 0.0;
  for (const auto& pt : frf.points) mean += pt.response;
  mean /= static_cast<double>(frf.points.size());
  double num = 0.0, den = 0.0;
  for (const auto& pt : frf.points) {
    num += std::norm(pt.response - model.Evaluate(pt.omega_rad_s));
    den += std::norm(pt.response - mean);
  }
  if (!(den > 0.0)) return num > 0.0 ? -std::numeric_limits<double>::infinity() : 100.0;
  return 100.0 * (1.0 - std::sqrt(num / den));
}

bool FitTransferFunction(const FrequencyResponse& frf, const TfFitOptions& options,
                         TfFitResult* result, std::string* error) {
  *result = TfFitResult();
  if (!options.IsValid(error)) return false;
  const std::string p = "FitTransferFunction: ";
  const int m = options.numerator_order, n = options.denominator_order;
  const int num_params = m + 1 + n;

  // Points in the band, and their weights.
  FrequencyResponse used;
  used.method = frf.method;
  for (const auto& pt : frf.points) {
    if (!(pt.omega_rad_s > 0.0) || pt.omega_rad_s < options.min_omega_rad_s ||
        pt.omega_rad_s > options.max_omega_rad_s)
      continue;
    if (!std::isfinite(pt.response.real()) || !std::isfinite(pt.response.imag()))
      continue;
    used.points.push_back(pt);
  }
  const int N = static_cast<int>(used.points.size());
  if (2 * N < num_params + 1)
    return common::Fail(error, p + std::to_string(N) +
                                   " points in the band, need at least " +
                                   std::to_string(num_params / 2 + 1) + " for orders " +
                                   std::to_string(m) + "/" + std::to_string(n));
  if (N < num_params)
    result->warnings.push_back("only " + std::to_string(N) + " points for " +
                               std::to_string(num_params) + " parameters");
  double max_mag2 = 0.0;
  for (const auto& pt : used.points)
    max_mag2 = std::max(max_mag2, std::norm(pt.response));
  if (!(max_mag2 > 0.0))
    return common::Fail(error, p + "the response is zero at every point");
  std::vector<double> weight(N);
  for (int i = 0; i < N; ++i) {
    const auto& pt = used.points[i];
    const double coh = std::isfinite(pt.coherence) ? std::max(pt.coherence, 0.0) : 1.0;
    const double inv_mag2 = 1.0 / std::max(std::norm(pt.response), 1e-12 * max_mag2);
    switch (options.weighting) {
      case TfFitOptions::Weighting::kUniform:
        weight[i] = 1.0 / max_mag2;
        break;
      case TfFitOptions::Weighting::kInverseMagnitude:
        weight[i] = inv_mag2;
        break;
      case TfFitOptions::Weighting::kCoherence:
        weight[i] = coh / max_mag2;
        break;
      case TfFitOptions::Weighting::kCoherenceInverseMagnitude:
        weight[i] = coh * inv_mag2;
        break;
    }
  }
  const double w0 =
      std::sqrt(used.points.front().omega_rad_s * used.points.back().omega_rad_s);
  std::vector<double> om(N);
  for (int i = 0; i < N; ++i) om[i] = used.points[i].omega_rad_s / w0;

  auto cost = [&](const Eigen::VectorXd& x) {
    double c = 0.0;
    for (int i = 0; i < N; ++i) {
      const std::complex<double> h_hat =
          PolyAscending(x.head(m + 1), om[i]) / PolyAscending(x.tail(n), om[i], n);
      c += weight[i] * std::norm(used.points[i].response - h_hat);
    }
    return c;
  };

  // Levy (first pass, D_prev = 1) then Sanathanan–Koerner: minimise
  // Σ w |N − H D|²/|D_prev|², linear in (b, a).
  Eigen::VectorXd x_best;
  double cost_best = std::numeric_limits<double>::infinity();
  Eigen::VectorXd a_prev = Eigen::VectorXd::Zero(n);
  bool have_prev = false;
  for (int it = 0; it < options.linear_iterations; ++it) {
    Eigen::MatrixXd A(2 * N, num_params);
    Eigen::VectorXd rhs(2 * N);
    for (int i = 0; i < N; ++i) {
      const std::complex<double> h = used.points[i].response;
      const double scale = std::sqrt(weight[i]) /
                           (have_prev ? std::abs(PolyAscending(a_prev, om[i], n)) : 1.0);
      double wk = 1.0;
      for (int k = 0; k <= std::max(m, n); ++k, wk *= om[i]) {
        double cr, ci;
        JPower(k, &cr, &ci);
        const std::complex<double> sk(cr * wk, ci * wk);
        if (k <= m) {
          A(2 * i, k) = scale * sk.real();
          A(2 * i + 1, k) = scale * sk.imag();
        }
        if (k < n) {
          const std::complex<double> v = -h * sk;
          A(2 * i, m + 1 + k) = scale * v.real();
          A(2 * i + 1, m + 1 + k) = scale * v.imag();
        } else if (k == n) {
          const std::complex<double> v = h * sk;
          rhs[2 * i] = scale * v.real();
          rhs[2 * i + 1] = scale * v.imag();
        }
      }
    }
    Eigen::VectorXd x = A.colPivHouseholderQr().solve(rhs);
    if (!x.allFinite()) break;
    // Mirror unstable poles into the left half plane.
    std::vector<std::complex<double>> roots;
    {
      Eigen::VectorXd d(n + 1);
      d[0] = 1.0;
      for (int k = 0; k < n; ++k) d[n - k] = x[m + 1 + k];
      roots = PolynomialRoots(d);
    }
    bool mirrored = false;
    for (auto& r : roots)
      if (r.real() > 0.0) {
        r = std::complex<double>(-r.real(), r.imag());
        mirrored = true;
      }
    if (mirrored) {
      const Eigen::VectorXd d = PolynomialFromRoots(roots);
      for (int k = 0; k < n; ++k) x[m + 1 + k] = d[n - k];
    }
    const double c = cost(x);
    if (c < cost_best) {
      cost_best = c;
      x_best = x;
    }
    const bool converged =
        have_prev && (x.tail(n) - a_prev).norm() <= 1e-10 * (1.0 + a_prev.norm());
    a_prev = x.tail(n);
    have_prev = true;
    if (converged) break;
  }
  if (x_best.size() == 0)
    return common::Fail(error, p + "the linear (Levy/SK) start failed: singular system");
  result->initial_fit_percent = FrfFitPercent(used, Unscale(x_best, m, n, w0));

  // Nonlinear refinement.
  std::vector<double> x(x_best.data(), x_best.data() + num_params);
  ceres::Problem problem;
  for (int i = 0; i < N; ++i) {
    auto* cf = new ceres::DynamicAutoDiffCostFunction<FrfResidual, 8>(
        new FrfResidual(om[i], used.points[i].response, std::sqrt(weight[i]), m, n));
    cf->AddParameterBlock(num_params);
    cf->SetNumResiduals(2);
    problem.AddResidualBlock(cf, nullptr, x.data());
  }
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.max_solver_iterations;
  solver_options.function_tolerance = 1e-14;
  solver_options.parameter_tolerance = 1e-12;
  solver_options.gradient_tolerance = 1e-16;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  result->solver_report = summary.BriefReport();
  result->solver_converged = summary.termination_type == ceres::CONVERGENCE;
  Eigen::VectorXd x_final = Eigen::Map<Eigen::VectorXd>(x.data(), num_params);
  if (!summary.IsSolutionUsable() || !x_final.allFinite() ||
      !(cost(x_final) <= cost_best)) {
    result->warnings.push_back(
        "nonlinear refinement failed or did not improve; kept the "
        "linear start (" +
        summary.BriefReport() + ")");
    x_final = x_best;
  }
  result->model = Unscale(x_final, m, n, w0);
  result->poles = result->model.Poles();
  result->zeros = result->model.Zeros();
  result->modes = ModesFromPoles(result->poles);
  result->num_points = static_cast<size_t>(N);
  result->fit_percent = FrfFitPercent(used, result->model);
  for (const auto& pole : result->poles)
    if (pole.real() >= 0.0) {
      result->warnings.push_back("the fitted model has an unstable pole (" +
                                 std::to_string(pole.real()) + " + " +
                                 std::to_string(pole.imag()) + "j rad/s)");
      break;
    }
  return true;
}

}  // namespace feeler::ident
