#include "feeler/ident/frf.h"

#include <algorithm>
#include <cmath>
#include <unsupported/Eigen/FFT>

#include "feeler/common/error.h"

namespace feeler::ident {
namespace {

// Largest n' ≤ n whose prime factors are 2, 3, 5 (kissfft is fast for them).
size_t SmoothLength(size_t n) {
  for (size_t m = n; m > 1; --m) {
    size_t r = m;
    for (size_t f : {2, 3, 5})
      while (r % f == 0) r /= f;
    if (r == 1) return m;
  }
  return n;
}

std::vector<double> Demeaned(const double* x, size_t n) {
  double mean = 0.0;
  for (size_t k = 0; k < n; ++k) mean += x[k];
  mean /= static_cast<double>(n);
  std::vector<double> out(n);
  for (size_t k = 0; k < n; ++k) out[k] = x[k] - mean;
  return out;
}

}  // namespace

bool FrfOptions::IsValid(std::string* error) const {
  const std::string p = "FrfOptions: ";
  if (segment_length < 16) return common::Fail(error, p + "segment_length must be >= 16");
  if (!(min_omega_rad_s >= 0.0))
    return common::Fail(error, p + "min_omega_rad_s must be >= 0");
  if (!(max_omega_rad_s > min_omega_rad_s))
    return common::Fail(error, p + "max_omega_rad_s must be > min_omega_rad_s");
  if (!(max_fraction_of_rate > 0.0 && max_fraction_of_rate <= 0.5))
    return common::Fail(error, p + "max_fraction_of_rate must be in (0, 0.5]");
  if (!(input_energy_threshold >= 0.0 && input_energy_threshold < 1.0))
    return common::Fail(error, p + "input_energy_threshold must be in [0, 1)");
  return true;
}

void UnwrapPhase(std::vector<double>* phase_rad) {
  auto& p = *phase_rad;
  double offset = 0.0;
  for (size_t k = 1; k < p.size(); ++k) {
    const double raw_prev = p[k - 1] - offset;  // wrapped value of the previous point
    double d = (p[k] - raw_prev);
    offset += -2.0 * M_PI * std::round(d / (2.0 * M_PI));
    p[k] += offset;
  }
}

bool IsConstant(const std::vector<double>& x) {
  if (x.empty()) return true;
  double mean = 0.0, maxabs = 0.0;
  for (double v : x) {
    mean += v;
    maxabs = std::max(maxabs, std::abs(v));
  }
  mean /= static_cast<double>(x.size());
  double var = 0.0;
  for (double v : x) var += (v - mean) * (v - mean);
  const double sd = std::sqrt(var / static_cast<double>(x.size()));
  return sd <= 1e-9 * std::max(1.0, maxabs);
}

bool EstimateFrf(const std::vector<double>& u, const std::vector<double>& y,
                 double sample_rate_hz, const FrfOptions& options, FrequencyResponse* out,
                 std::string* error) {
  *out = FrequencyResponse();
  if (!options.IsValid(error)) return false;
  const std::string p = "EstimateFrf: ";
  if (u.size() != y.size())
    return common::Fail(error, p + "input has " + std::to_string(u.size()) +
                                   " samples, output " + std::to_string(y.size()));
  if (!(sample_rate_hz > 0.0) || !std::isfinite(sample_rate_hz))
    return common::Fail(error, p + "sample_rate_hz must be > 0");
  for (size_t k = 0; k < u.size(); ++k)
    if (!std::isfinite(u[k]) || !std::isfinite(y[k]))
      return common::Fail(error, p + "non-finite value at sample " + std::to_string(k));
  if (u.size() < 16)
    return common::Fail(error, p + "record too short (" + std::to_string(u.size()) +
                                   " samples, need at least 16)");
  if (IsConstant(u))
    return common::Fail(
        error, p + "the input is constant: no excitation, no frequency response");
  const bool welch = options.method == FrfOptions::Method::kWelch;
  if (welch && u.size() < options.segment_length)
    return common::Fail(error, p + "record of " + std::to_string(u.size()) +
                                   " samples is shorter than one Welch segment (" +
                                   std::to_string(options.segment_length) + ")");

  Eigen::FFT<double> fft;
  size_t L = 0;
  std::vector<double> puu, pyy;
  std::vector<std::complex<double>> puy;
  if (welch) {
    L = options.segment_length;
    std::vector<double> w(L);
    for (size_t k = 0; k < L; ++k)
      w[k] = 0.5 - 0.5 * std::cos(2.0 * M_PI * k / L);  // periodic Hann
    puu.assign(L / 2 + 1, 0.0);
    pyy.assign(L / 2 + 1, 0.0);
    puy.assign(L / 2 + 1, 0.0);
    const size_t step = L / 2;
    std::vector<std::complex<double>> U, Y;
    for (size_t start = 0; start + L <= u.size(); start += step) {
      std::vector<double> us = Demeaned(&u[start], L), ys = Demeaned(&y[start], L);
      for (size_t k = 0; k < L; ++k) {
        us[k] *= w[k];
        ys[k] *= w[k];
      }
      fft.fwd(U, us);
      fft.fwd(Y, ys);
      for (size_t k = 0; k <= L / 2; ++k) {
        puu[k] += std::norm(U[k]);
        pyy[k] += std::norm(Y[k]);
        puy[k] += std::conj(U[k]) * Y[k];
      }
    }
  } else {
    L = SmoothLength(u.size());
    std::vector<double> us = Demeaned(u.data(), L), ys = Demeaned(y.data(), L);
    std::vector<std::complex<double>> U, Y;
    fft.fwd(U, us);
    fft.fwd(Y, ys);
    puu.resize(L / 2 + 1);
    pyy.resize(L / 2 + 1);
    puy.resize(L / 2 + 1);
    for (size_t k = 0; k <= L / 2; ++k) {
      puu[k] = std::norm(U[k]);
      pyy[k] = std::norm(Y[k]);
      puy[k] = std::conj(U[k]) * Y[k];
    }
  }
  out->method = welch ? "welch" : "fft";
  const double dw = 2.0 * M_PI * sample_rate_hz / static_cast<double>(L);
  out->resolution_rad_s = dw;
  const double w_max = std::min(options.max_omega_rad_s, options.max_fraction_of_rate *
                                                             2.0 * M_PI * sample_rate_hz);
  std::vector<size_t> band;
  double max_puu = 0.0;
  for (size_t k = 1; k <= L / 2; ++k) {
    const double w = k * dw;
    if (w < options.min_omega_rad_s || w > w_max) continue;
    band.push_back(k);
    max_puu = std::max(max_puu, puu[k]);
  }
  if (band.empty() || !(max_puu > 0.0))
    return common::Fail(error, p + "no frequency bin in the band [" +
                                   std::to_string(options.min_omega_rad_s) + ", " +
                                   std::to_string(w_max) + "] rad/s (resolution " +
                                   std::to_string(dw) + " rad/s)");
  std::vector<double> phase;
  for (size_t k : band) {
    if (puu[k] < options.input_energy_threshold * max_puu || !(puu[k] > 0.0)) continue;
    FrfPoint pt;
    pt.omega_rad_s = k * dw;
    pt.response = puy[k] / puu[k];
    pt.magnitude = std::abs(pt.response);
    if (welch) pt.coherence = pyy[k] > 0.0 ? std::norm(puy[k]) / (puu[k] * pyy[k]) : 0.0;
    out->points.push_back(pt);
    phase.push_back(std::arg(pt.response));
  }
  if (out->points.empty())
    return common::Fail(error, p + "the input has no energy in the band");
  UnwrapPhase(&phase);
  for (size_t i = 0; i < phase.size(); ++i) out->points[i].phase_rad = phase[i];
  return true;
}

}  // namespace feeler::ident
