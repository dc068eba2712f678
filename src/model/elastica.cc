#include "feeler/model/elastica.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>

#include "feeler/common/check.h"
#include "model/elastica_table_data.h"

namespace feeler::model {
namespace {

struct Shot {
  double phi, kappa, x, y;
};

// Integrates the dimensionless elastica (s in [0, 1], unit EI and L, load
// (fx, fy) = F L²/EI) from the clamp with initial curvature kappa0.
Shot Integrate(double kappa0, double fx, double fy, int steps) {
  const double h = 1.0 / steps;
  Shot s{0.0, kappa0, 0.0, 0.0};
  auto deriv = [fx, fy](const Shot& q) {
    return Shot{q.kappa, std::sin(q.phi) * fx - std::cos(q.phi) * fy, std::cos(q.phi),
                std::sin(q.phi)};
  };
  auto add = [](const Shot& a, const Shot& b, double k) {
    return Shot{a.phi + k * b.phi, a.kappa + k * b.kappa, a.x + k * b.x, a.y + k * b.y};
  };
  for (int i = 0; i < steps; ++i) {
    const Shot k1 = deriv(s);
    const Shot k2 = deriv(add(s, k1, h / 2));
    const Shot k3 = deriv(add(s, k2, h / 2));
    const Shot k4 = deriv(add(s, k3, h));
    s.phi += h / 6 * (k1.phi + 2 * k2.phi + 2 * k3.phi + k4.phi);
    s.kappa += h / 6 * (k1.kappa + 2 * k2.kappa + 2 * k3.kappa + k4.kappa);
    s.x += h / 6 * (k1.x + 2 * k2.x + 2 * k3.x + k4.x);
    s.y += h / 6 * (k1.y + 2 * k2.y + 2 * k3.y + k4.y);
  }
  return s;
}

}  // namespace

bool ElasticaOptions::IsValid(std::string* error) const {
  std::string e;
  if (steps < 10)
    e = "elastica.steps: must be >= 10";
  else if (!(tolerance > 0))
    e = "elastica.tolerance: must be > 0";
  else if (max_iterations < 1)
    e = "elastica.max_iterations: must be >= 1";
  if (error) *error = e;
  return e.empty();
}

ElasticaSolution SolveElastica(double EI, double length, double force, double direction,
                               const ElasticaOptions& options) {
  FEELER_CHECK(EI > 0 && length > 0) << "EI and length must be > 0";
  FEELER_CHECK(options.IsValid(nullptr)) << "invalid ElasticaOptions";
  const double k = force * length * length / EI;  // dimensionless load
  const double fx = k * std::cos(direction);
  const double fy = k * std::sin(direction);
  ElasticaSolution out;
  out.force = force;
  // Residual: tip curvature (must vanish). Secant from the linear guess, with
  // a bracket kept for a bisection fallback.
  Shot last{};  // the shot of the latest residual evaluation, which is at k1
  auto residual = [&](double kappa0) {
    last = Integrate(kappa0, fx, fy, options.steps);
    return last.kappa;
  };
  // Small deflection: M(0) = L F_y; a caller's guess is usually far closer.
  const bool guessed = std::isfinite(options.initial_curvature);
  double k0 = guessed ? options.initial_curvature : fy;
  double k1 = guessed ? k0 + 1e-7 * (1.0 + std::abs(k0)) : fy * 1.05 + 1e-3;
  double r0 = residual(k0);
  double r1 = residual(k1);
  double lo = 0, hi = 0, rlo = 0, rhi = 0;
  bool bracketed = false;
  auto update_bracket = [&](double kk, double rr) {
    if (!bracketed) return;
    if ((rr < 0) == (rlo < 0)) {
      lo = kk;
      rlo = rr;
    } else {
      hi = kk;
      rhi = rr;
    }
  };
  if ((r0 < 0) != (r1 < 0)) {
    bracketed = true;
    lo = k0;
    rlo = r0;
    hi = k1;
    rhi = r1;
  }
  int it = 0;
  for (; it < options.max_iterations; ++it) {
    if (std::abs(r1) < options.tolerance) break;
    double next;
    if (r1 != r0) {
      next = k1 - r1 * (k1 - k0) / (r1 - r0);
    } else {
      next = k1 + 1e-3;
    }
    if (bracketed && !(next > std::min(lo, hi) && next < std::max(lo, hi))) {
      next = 0.5 * (lo + hi);
    }
    const double rn = residual(next);
    if (!bracketed && (rn < 0) != (r1 < 0)) {
      bracketed = true;
      lo = k1;
      rlo = r1;
      hi = next;
      rhi = rn;
    } else {
      update_bracket(next, rn);
    }
    k0 = k1;
    r0 = r1;
    k1 = next;
    r1 = rn;
    if (!std::isfinite(k1)) break;
  }
  (void)rhi;
  const Shot& s = last;
  out.iterations = it;
  out.converged = std::isfinite(s.kappa) && std::abs(s.kappa) < options.tolerance * 10;
  out.p_AT = Eigen::Vector2d(s.x, s.y) * length;
  out.chord_angle = std::atan2(s.y, s.x);
  out.chord_length = out.p_AT.norm();
  out.tip_slope = s.phi;
  out.base_moment = k1 * EI / length;
  return out;
}

ElasticaSolution SolveElasticaForChordAngle(double EI, double length, double psi,
                                            double direction,
                                            const ElasticaOptions& options) {
  FEELER_CHECK(EI > 0 && length > 0) << "EI and length must be > 0";
  if (psi == 0.0) return SolveElastica(EI, length, 0.0, direction, options);
  // Signed load; the linear estimate F ≈ 3 EI ψ / (L² sin(direction)) sets the
  // scale. Bracket the chord-angle error in the load, then bisect.
  const double sd = std::sin(direction);
  double scale = 3.0 * EI * std::abs(psi) / (length * length);
  double sign = (sd * psi >= 0) ? 1.0 : -1.0;
  if (std::abs(sd) > 1e-3) scale /= std::abs(sd);
  auto err = [&](double f, ElasticaSolution* sol) {
    *sol = SolveElastica(EI, length, f, direction, options);
    return sol->chord_angle - psi;
  };
  ElasticaSolution sol;
  double lo = 0.0, hi = sign * scale;
  double elo = -psi;
  double ehi = err(hi, &sol);
  int expand = 0;
  while ((ehi < 0) == (elo < 0) && expand < 60) {
    lo = hi;
    elo = ehi;
    hi *= 1.5;
    ehi = err(hi, &sol);
    ++expand;
    if (!sol.converged) break;
  }
  if ((ehi < 0) == (elo < 0) || !sol.converged) {
    sol.converged = false;
    return sol;
  }
  for (int i = 0; i < 200; ++i) {
    // Regula falsi (Illinois) converges much faster than bisection here.
    const double mid = (lo * ehi - hi * elo) / (ehi - elo);
    const double em = err(mid, &sol);
    if (std::abs(em) < 1e-14 || !sol.converged) break;
    if ((em < 0) == (ehi < 0)) {
      hi = mid;
      ehi = em;
      elo *= 0.5;
    } else {
      lo = mid;
      elo = em;
      ehi *= 0.5;
    }
  }
  sol.converged = sol.converged && std::abs(sol.chord_angle - psi) < 1e-10;
  return sol;
}

ElasticaTable::ElasticaTable(double max_psi, int intervals)
    : max_psi_(max_psi), step_(max_psi / intervals) {
  FEELER_CHECK(max_psi > 0 && max_psi <= 1.2) << "max_psi must be in (0, 1.2]";
  FEELER_CHECK(intervals >= 8) << "intervals must be >= 8";
  if (max_psi == 0.8 && intervals == 320) {
    // SharedElasticaTable's grid: the sweep's numbers, compiled in (the sweep
    // took 16–24 ms of every process that localises, on a loaded machine).
    chord_ratio_.assign(std::begin(internal::kDefaultChordRatio),
                        std::end(internal::kDefaultChordRatio));
    moment_ratio_.assign(std::begin(internal::kDefaultMomentRatio),
                         std::end(internal::kDefaultMomentRatio));
    FEELER_CHECK(chord_ratio_.size() == 321 && moment_ratio_.size() == 321)
        << "the compiled-in elastica table has 321 points";
    return;
  }
  chord_ratio_.assign(intervals + 1, 1.0);
  moment_ratio_.assign(intervals + 1, 0.0);
  // Sweep the dimensionless perpendicular load F L²/EI in steps of 0.03
  // (Δψ ≈ 0.01 rad at small loads, less beyond) and resample on the ψ grid
  // by cubic Lagrange interpolation (the chord angle increases monotonically
  // with the load; the ratios are smooth in ψ, so the resampling error is
  // ~1e-9, far below that of the table's own linear interpolation).
  std::vector<double> psi_s{0.0}, chord_s{1.0}, moment_s{0.0};
  double k = 0.0;
  constexpr double kLoadStep = 0.03;
  ElasticaOptions opt;
  opt.steps = 100;  // RK4: tip error ~2e-10 L, far below the interpolation error
  // Warm start: κ(0) extrapolated linearly in the load from the last two
  // solutions (the shooting then needs two or three secant steps, not ~8).
  int beyond = 0;  // sweep points past max_psi (the cubic needs two)
  while (beyond < 2 || psi_s.size() < 4) {  // ... and four points in all
    k += kLoadStep;
    const std::size_t n = moment_s.size();
    opt.initial_curvature = n >= 2 ? 2.0 * moment_s[n - 1] - moment_s[n - 2]
                                   : std::numeric_limits<double>::quiet_NaN();
    const ElasticaSolution s = SolveElastica(1.0, 1.0, k, M_PI / 2, opt);
    FEELER_CHECK(s.converged && s.chord_angle > psi_s.back()) << "elastica sweep failed";
    psi_s.push_back(s.chord_angle);
    chord_s.push_back(s.chord_length);
    moment_s.push_back(s.base_moment);
    beyond += s.chord_angle > max_psi;
  }
  const std::size_t last = psi_s.size() - 1;
  std::size_t j = 0;
  for (int i = 0; i <= intervals; ++i) {
    const double p = i * step_;
    while (j + 1 < last && psi_s[j + 1] < p) ++j;
    // Four sweep points around [ψ_j, ψ_j+1], shifted inward at the ends.
    const std::size_t j0 = std::min(j == 0 ? 0 : j - 1, last - 3);
    double w[4];
    for (int a = 0; a < 4; ++a) {
      w[a] = 1.0;
      for (int b = 0; b < 4; ++b)
        if (b != a) w[a] *= (p - psi_s[j0 + b]) / (psi_s[j0 + a] - psi_s[j0 + b]);
    }
    chord_ratio_[i] = moment_ratio_[i] = 0.0;
    for (int a = 0; a < 4; ++a) {
      chord_ratio_[i] += w[a] * chord_s[j0 + a];
      moment_ratio_[i] += w[a] * moment_s[j0 + a];
    }
  }
}

double ElasticaTable::MomentRatio(double psi) const {
  const double m = Interpolate(moment_ratio_, std::abs(psi));
  return psi < 0 ? -m : m;
}

double ElasticaTable::ChordAngleFromMomentRatio(double m) const {
  if (!std::isfinite(m)) return std::numeric_limits<double>::quiet_NaN();
  const double a = std::abs(m);
  const std::size_t n = moment_ratio_.size();
  // The segment [k, k + 1] holding a (the last one beyond the table).
  std::size_t k = static_cast<std::size_t>(
      std::upper_bound(moment_ratio_.begin(), moment_ratio_.end(), a) -
      moment_ratio_.begin());
  k = k == 0 ? 0 : std::min(k - 1, n - 2);
  const double m0 = moment_ratio_[k], m1 = moment_ratio_[k + 1];
  const double psi = (static_cast<double>(k) + (a - m0) / (m1 - m0)) * step_;
  return m < 0 ? -psi : psi;
}

}  // namespace feeler::model
