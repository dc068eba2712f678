#include "feeler/ident/rod_fit.h"

#include <ceres/ceres.h>

#include <cmath>
#include <limits>

namespace feeler::ident {
namespace {

// √w (ω_n² Re(H/(c+H))/ω² − 1); parameters (c, ω_n).
struct RealPartResidual {
  RealPartResidual(double omega, std::complex<double> h, double sqrt_w)
      : omega(omega), hr(h.real()), hi(h.imag()), sqrt_w(sqrt_w) {}
  template <typename T>
  bool operator()(const T* const c, const T* const wn, T* residual) const {
    // Re(H/(c+H)) = (hr (c + hr) + hi²)/((c + hr)² + hi²).
    const T dr = c[0] + T(hr);
    const T re = (T(hr) * dr + T(hi * hi)) / (dr * dr + T(hi * hi));
    residual[0] = T(sqrt_w) * (wn[0] * wn[0] * re / T(omega * omega) - T(1.0));
    return true;
  }
  double omega, hr, hi, sqrt_w;
};

}  // namespace

bool FitRodNaturalFrequency(const FrequencyResponse& frf, const RodFitOptions& options,
                            RodFitResult* result, std::string* error) {
  *result = RodFitResult();
  std::vector<const FrfPoint*> pts;
  for (const auto& p : frf.points) {
    if (!(p.omega_rad_s >= options.min_omega_rad_s) ||
        !(p.omega_rad_s <= options.max_omega_rad_s) || !(p.omega_rad_s > 0.0))
      continue;
    if (std::isfinite(p.coherence) && p.coherence < options.min_coherence) continue;
    if (!std::isfinite(p.response.real()) || !std::isfinite(p.response.imag())) continue;
    pts.push_back(&p);
  }
  if (pts.size() < 3) {
    if (error)
      *error = "FitRodNaturalFrequency: " + std::to_string(pts.size()) +
               " points with coherence >= " + std::to_string(options.min_coherence) +
               " in the band, need 3";
    return false;
  }
  double c = options.initial_stiffness_Nm_rad;
  if (!(c > 0.0)) c = std::abs(pts.back()->response);
  double wn = options.initial_omega_n_rad_s;
  if (!(wn > 0.0)) {
    const FrfPoint* peak = pts.front();
    for (const auto* p : pts)
      if (std::abs(p->response) > std::abs(peak->response)) peak = p;
    wn = peak->omega_rad_s;
  }
  // The cost has local minima in c; for a fixed c it is quadratic in x = ω_n²
  // (residual √w (x a − 1), a = Re(H/(c+H))/ω²), so scan c over four decades
  // around the start with x in closed form, then refine both with Ceres.
  auto best_x = [&](double cc, double* cost) {
    double saa = 0.0, sa = 0.0, sw = 0.0;
    for (const auto* p : pts) {
      const double w = std::isfinite(p->coherence) ? std::max(p->coherence, 0.0) : 1.0;
      const double a =
          (p->response / (cc + p->response)).real() / (p->omega_rad_s * p->omega_rad_s);
      saa += w * a * a;
      sa += w * a;
      sw += w;
    }
    if (!(saa > 0.0) || !(sa > 0.0)) {
      *cost = std::numeric_limits<double>::infinity();
      return 0.0;
    }
    const double x = sa / saa;
    *cost = sw - sa * sa / saa;  // Σ w (x a − 1)² at the optimum
    return x;
  };
  if (options.initial_stiffness_Nm_rad <= 0.0) {
    const double c0 = c;
    double cost_best = std::numeric_limits<double>::infinity();
    for (int k = 0; k <= 400; ++k) {
      const double cc = c0 * std::pow(10.0, -2.0 + 4.0 * k / 400.0);
      double cost;
      const double x = best_x(cc, &cost);
      if (cost < cost_best && x > 0.0) {
        cost_best = cost;
        c = cc;
        wn = std::sqrt(x);
      }
    }
  }
  ceres::Problem problem;
  for (const auto* p : pts) {
    const double w = std::isfinite(p->coherence) ? std::max(p->coherence, 0.0) : 1.0;
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<RealPartResidual, 1, 1, 1>(
            new RealPartResidual(p->omega_rad_s, p->response, std::sqrt(w))),
        nullptr, &c, &wn);
  }
  problem.SetParameterLowerBound(&c, 0, 1e-12);
  problem.SetParameterLowerBound(&wn, 0, 1e-12);
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = 200;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  result->solver_converged = summary.termination_type == ceres::CONVERGENCE;
  if (!std::isfinite(c) || !std::isfinite(wn) || !(c > 0.0) || !(wn > 0.0)) {
    if (error) *error = "FitRodNaturalFrequency: the fit diverged";
    return false;
  }
  result->omega_n_rad_s = wn;
  result->stiffness_Nm_rad = c;
  result->num_points = pts.size();
  double ss = 0.0;
  for (const auto* p : pts) {
    const std::complex<double> g = p->response / (c + p->response);
    const double r = wn * wn * g.real() / (p->omega_rad_s * p->omega_rad_s) - 1.0;
    ss += r * r;
    result->omega_rad_s.push_back(p->omega_rad_s);
    result->damping.push_back(-wn * g.imag() / (2.0 * p->omega_rad_s));
  }
  result->rms_residual = std::sqrt(ss / pts.size());
  return true;
}

}  // namespace feeler::ident
