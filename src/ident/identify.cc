#include "feeler/ident/identify.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "feeler/common/error.h"

namespace feeler::ident {
namespace {

std::string Num(double x) {
  if (!std::isfinite(x)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.10g", x);
  return buf;
}

// NaN/inf as YAML's .nan/.inf.
std::string YamlNum(double x) {
  if (std::isnan(x)) return ".nan";
  if (std::isinf(x)) return x > 0 ? ".inf" : "-.inf";
  return Num(x);
}

template <typename F>
std::string List(size_t n, F item) {
  std::string s = "[";
  for (size_t i = 0; i < n; ++i) s += (i ? ", " : "") + item(i);
  return s + "]";
}

// YAML flow sequences of numbers (tf.yaml).
std::string ComplexList(const std::vector<std::complex<double>>& v) {
  return List(v.size(), [&](size_t i) {
    return "[" + YamlNum(v[i].real()) + ", " + YamlNum(v[i].imag()) + "]";
  });
}

std::string VectorList(const Eigen::VectorXd& v) {
  return List(static_cast<size_t>(v.size()), [&](size_t i) { return YamlNum(v[i]); });
}

double MedianCoherence(const FrequencyResponse& frf) {
  std::vector<double> c;
  for (const auto& p : frf.points)
    if (std::isfinite(p.coherence)) c.push_back(p.coherence);
  if (c.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::nth_element(c.begin(), c.begin() + c.size() / 2, c.end());
  return c[c.size() / 2];
}

// FRFs and fit of one system; false (with *error) on failure.
bool IdentifySystem(const std::vector<double>& u, const std::vector<double>& y,
                    double rate_hz, const IdentifyOptions& o, size_t segment_length,
                    int m, int n, SystemIdentification* sys,
                    std::vector<std::string>* warnings, std::string* error) {
  FrfOptions fo;
  fo.segment_length = segment_length;
  fo.min_omega_rad_s = o.band_min_rad_s;
  fo.max_omega_rad_s = o.band_max_rad_s;
  fo.max_fraction_of_rate = o.resample.trustworthy_fraction;
  fo.input_energy_threshold = o.input_energy_threshold;
  fo.method = FrfOptions::Method::kFft;
  if (!EstimateFrf(u, y, rate_hz, fo, &sys->fft, error)) return false;
  fo.method = FrfOptions::Method::kWelch;
  if (!EstimateFrf(u, y, rate_hz, fo, &sys->welch, error)) return false;
  TfFitOptions to;
  to.numerator_order = m;
  to.denominator_order = n;
  to.weighting = o.weighting;
  if (!FitTransferFunction(sys->welch, to, &sys->fit, error)) return false;
  for (const auto& w : sys->fit.warnings) warnings->push_back(sys->name + " fit: " + w);
  if (!(sys->fit.fit_percent >= 50.0))
    warnings->push_back(sys->name +
                        ": the fitted transfer function matches the response "
                        "only " +
                        Num(sys->fit.fit_percent) +
                        " %: other orders, another band or weighting, or a response "
                        "that is not linear (drag in water)");
  const double coh = MedianCoherence(sys->welch);
  if (coh < 0.5)
    warnings->push_back(sys->name + ": median coherence " + Num(coh) +
                        " < 0.5 in the band: noisy or nonlinear response");
  sys->identified = true;
  return true;
}

// The output-error fit as the system's model.
void UseOutputError(const OeFit& f, SystemIdentification* sys) {
  TfFitResult t;
  t.model = f.model;
  t.poles = f.model.Poles();
  t.zeros = f.model.Zeros();
  t.modes = f.modes;
  t.fit_percent = f.fit_validation_percent;
  t.initial_fit_percent = f.fit_train_percent;
  t.num_points = f.num_train + f.num_validation;
  t.solver_converged = true;
  t.solver_report = "output error, " + std::to_string(f.iterations) + " iterations";
  sys->fit = t;
  sys->oe = f;
  sys->output_error = true;
}

// The trustworthy band of an output-error fit on a log-spaced grid over
// [lo, hi]: a frequency qualifies if the fit's relative standard error is at
// most max_std and the data's correction (UnmodelledResponse) is at most
// max_unmodelled of the response; the band runs from the lowest to the
// highest qualifying frequency, the stretches inside it that do not qualify
// (anti-resonances, lightly damped peaks' heights) in holes. Also fills
// sys->stamps: the model plus the correction, the nonparametric response on
// the stamps. False if no frequency qualifies.
bool OutputErrorBand(const HeldSignal& held, const std::vector<int64_t>& t_ns,
                     const std::vector<double>& y, const TransferFunction* prefilter,
                     double lo, double hi, const IdentifyOptions& o,
                     SystemIdentification* sys) {
  sys->band_holes.clear();
  sys->stamps = FrequencyResponse();
  sys->stamps.method = "stamps";
  const OeFit& f = sys->oe;
  if (!(hi > lo && lo > 0.0)) return false;
  const int n = 200;
  std::vector<double> w(n);
  for (int i = 0; i < n; ++i) w[i] = lo * std::pow(hi / lo, i / (n - 1.0));
  std::vector<double> residual(y.size());
  for (size_t i = 0; i < y.size(); ++i) residual[i] = y[i] - f.prediction[i];
  const std::vector<std::complex<double>> dy =
      UnmodelledResponse(held, f.delay_s, t_ns, residual, w);
  // Both bounds at the resolution of the correction (±5 %): relative to the
  // RMS response over the same window, so that a lightly damped peak is
  // judged by its level there and not by the exact height of its top.
  std::vector<std::complex<double>> h(n), kd(n);
  std::vector<double> abs_std(n);
  for (int i = 0; i < n; ++i) {
    h[i] = f.model.Evaluate(w[i]);
    const std::complex<double> k = prefilter ? prefilter->Evaluate(w[i]) : 1.0;
    // The delay is the model's too: the correction is relative to K e^{−jωd} H.
    kd[i] = k * std::exp(std::complex<double>(0.0, -w[i] * f.delay_s));
    abs_std[i] = f.RelativeStd(w[i]) * std::abs(h[i]);
  }
  std::vector<bool> good(n);
  std::vector<double> phase;
  int first = -1, last = -1;
  for (int i = 0; i < n; ++i) {
    double level_h = 0.0, level_kh = 0.0, level_std = 0.0;
    int count = 0;
    for (int l = 0; l < n; ++l)
      if (std::abs(std::log(w[l] / w[i])) <= 0.05) {
        level_h += std::norm(h[l]);
        level_kh += std::norm(kd[l] * h[l]);
        level_std += abs_std[l] * abs_std[l];
        ++count;
      }
    const double rel_std = std::sqrt(level_std / level_h);
    const double unmodelled = std::abs(dy[i]) / std::sqrt(level_kh / count);
    good[i] = rel_std <= o.max_relative_std && unmodelled <= o.max_unmodelled;
    FrfPoint pt;
    pt.omega_rad_s = w[i];
    pt.response = h[i] + dy[i] / kd[i];
    pt.magnitude = std::abs(pt.response);
    pt.coherence = unmodelled;  // written as the relative_std column
    phase.push_back(std::arg(pt.response));
    sys->stamps.points.push_back(pt);
    if (good[i]) {
      if (first < 0) first = i;
      last = i;
    }
  }
  UnwrapPhase(&phase);
  for (int i = 0; i < n; ++i) sys->stamps.points[i].phase_rad = phase[i];
  if (first < 0 || last == first) return false;
  sys->band_min_rad_s = w[first];
  sys->band_max_rad_s = w[last];
  for (int i = first; i <= last; ++i) {
    if (good[i]) continue;
    int k = i;
    while (k + 1 <= last && !good[k + 1]) ++k;
    // Stretches that share an edge (one frequency in between met the
    // bounds) are one.
    if (!sys->band_holes.empty() && sys->band_holes.back().second >= w[i - 1])
      sys->band_holes.back().second = w[k + 1];
    else
      sys->band_holes.push_back({w[i - 1], w[k + 1]});
    i = k;
  }
  return true;
}

// Output-error fits of the motor and the rod (see identify.h), replacing the
// fits to the Welch responses. A failure gives a warning and keeps those.
void IdentifyOutputError(const BenchStreams& streams, size_t i0,
                         const IdentifyOptions& options, IdentifyResult* result) {
  HeldSignal held;
  const int64_t delay_ns =
      static_cast<int64_t>(std::llround(1e9 * options.command_delay_s));
  held.t_ns.reserve(streams.cmd_stamp_ns.size());
  for (int64_t t : streams.cmd_stamp_ns) held.t_ns.push_back(t + delay_ns);
  held.value = streams.theta_ref_rad;
  const std::vector<int64_t> t_ns(streams.stamp_ns.begin() + i0, streams.stamp_ns.end());
  const std::vector<double> theta(streams.theta_rad.begin() + i0,
                                  streams.theta_rad.end());
  const std::vector<double> gamma(streams.gamma_Nm.begin() + i0, streams.gamma_Nm.end());
  const double nyquist = result->nyquist_rad_s;
  const double excited_min = result->band_min_rad_s;
  const double excited_max = std::min(result->band_max_rad_s, nyquist);
  OeOptions oo = options.oe;
  oo.grid_min_rad_s = std::max(0.5 * excited_min, 0.1);
  oo.grid_max_rad_s = std::max(nyquist, 2.0 * oo.grid_min_rad_s);
  std::string e;

  OeStructure ms;
  ms.numerator_order = options.motor_numerator_order;
  ms.denominator_order = options.motor_denominator_order;
  ms.delay_s = options.command_delay_s;
  ms.estimate_delay = options.estimate_command_delay;
  OeFit motor;
  if (!FitOutputErrorFromGrid(held, t_ns, theta, ms, oo, &motor, &e)) {
    result->warnings.push_back("motor: output-error fit failed (" + e +
                               "); kept the fit to the Welch response");
    return;
  }
  UseOutputError(motor, &result->motor);
  if (!OutputErrorBand(held, t_ns, theta, nullptr, excited_min, excited_max, options,
                       &result->motor)) {
    result->motor.band_min_rad_s = result->motor.band_max_rad_s = 0.0;
    result->warnings.push_back("motor: no frequency where the response is known to " +
                               Num(100 * options.max_relative_std) +
                               " % (and the data "
                               "confirm it to " +
                               Num(100 * options.max_unmodelled) + " %)");
  }
  result->trustworthy_min_rad_s = result->motor.band_min_rad_s;
  result->trustworthy_max_rad_s = result->motor.band_max_rad_s;
  if (motor.fit_validation_percent < 90.0)
    result->warnings.push_back("motor: validation fit " +
                               Num(motor.fit_validation_percent) +
                               " %: other orders, a command delay, or a nonlinear servo "
                               "(velocity limit)?");

  if (!options.identify_rod || IsConstant(gamma)) return;
  OeStructure rs;
  rs.prefilter = motor.model;
  rs.delay_s = motor.delay_s;
  OeFit rod;
  bool ok = false;
  if (options.rod_auto_order) {
    std::vector<double> params;
    for (int k = 1; k <= options.max_rod_modes; ++k) {
      rs.numerator_order = rs.denominator_order = 2 * k;
      params = GridStart(held, t_ns, gamma, rs, params, oo);
      OeFit cand;
      if (!FitOutputError(held, t_ns, gamma, rs, params, oo, &cand, &e)) {
        result->warnings.push_back("rod: " + std::to_string(k) + " modes: " + e);
        break;
      }
      params = cand.pole_params;
      result->rod.candidates.push_back(cand);
      // Two modes within one resonance (closer than the sum of their half
      // bandwidths ζω) are not two peaks: a nonlinear or mismatched response
      // near that mode. Such a candidate is not a model order.
      std::string overlap;
      for (size_t a = 0; a + 1 < cand.modes.size(); ++a) {
        const Mode& m1 = cand.modes[a];
        const Mode& m2 = cand.modes[a + 1];
        if (m2.natural_frequency_rad_s - m1.natural_frequency_rad_s <
            std::abs(m1.damping_ratio) * m1.natural_frequency_rad_s +
                std::abs(m2.damping_ratio) * m2.natural_frequency_rad_s)
          overlap = Num(m1.natural_frequency_rad_s) + " and " +
                    Num(m2.natural_frequency_rad_s) + " rad/s";
      }
      // A mode above Nyquist or below the searched range (half the lowest
      // excited frequency) is no resonance the data can show.
      std::string outside;
      for (const Mode& m : cand.modes)
        if (m.natural_frequency_rad_s > nyquist ||
            m.natural_frequency_rad_s < oo.grid_min_rad_s)
          outside = Num(m.natural_frequency_rad_s);
      if (!outside.empty()) {
        result->rod.candidates.back().admissible = false;
        result->warnings.push_back("rod: " + std::to_string(k) + " modes: a mode at " +
                                   outside + " rad/s, outside " + Num(oo.grid_min_rad_s) +
                                   "–" + Num(nyquist) +
                                   " rad/s (excitation, Nyquist); not a model order");
        continue;
      }
      if (!overlap.empty()) {
        result->rod.candidates.back().admissible = false;
        result->warnings.push_back("rod: " + std::to_string(k) + " modes: poles at " +
                                   overlap +
                                   " within one resonance (not distinct peaks); not a "
                                   "model order");
        continue;
      }

      if (!ok || cand.bic_validation < rod.bic_validation) {
        rod = cand;
        ok = true;
      }
    }
  } else {
    rs.numerator_order = options.rod_numerator_order;
    rs.denominator_order = options.rod_denominator_order;
    ok = FitOutputErrorFromGrid(held, t_ns, gamma, rs, oo, &rod, &e);
    if (!ok) result->warnings.push_back("rod: output-error fit failed: " + e);
  }
  if (!ok) return;
  result->rod.name = "rod";
  UseOutputError(rod, &result->rod);
  result->rod.identified = true;
  if (!OutputErrorBand(held, t_ns, gamma, &motor.model, excited_min, excited_max, options,
                       &result->rod)) {
    result->rod.band_min_rad_s = result->rod.band_max_rad_s = 0.0;
    result->warnings.push_back("rod: no frequency where the response is known to " +
                               Num(100 * options.max_relative_std) +
                               " % (and the data "
                               "confirm it to " +
                               Num(100 * options.max_unmodelled) + " %)");
  }
  for (const Mode& m : rod.modes)
    if (!InBand(result->rod, m.natural_frequency_rad_s))
      result->warnings.push_back("rod: the mode at " + Num(m.natural_frequency_rad_s) +
                                 " rad/s is outside the trustworthy band");
}

}  // namespace

bool InBand(const SystemIdentification& sys, double w) {
  return w >= sys.band_min_rad_s && w <= sys.band_max_rad_s;
}

bool IdentifyOptions::IsValid(std::string* error) const {
  const std::string p = "IdentifyOptions: ";
  TfFitOptions t;
  t.numerator_order = rod_numerator_order;
  t.denominator_order = rod_denominator_order;
  std::string e;
  if (!t.IsValid(&e)) return common::Fail(error, p + "rod orders: " + e);
  t.numerator_order = motor_numerator_order;
  t.denominator_order = motor_denominator_order;
  if (!t.IsValid(&e)) return common::Fail(error, p + "motor orders: " + e);
  if (welch_segment_length < 64)
    return common::Fail(error, p + "welch_segment_length must be >= 64");
  if (!(band_min_rad_s >= 0.0) || !(band_max_rad_s > band_min_rad_s))
    return common::Fail(error, p + "need 0 <= band_min_rad_s < band_max_rad_s");
  if (!(input_energy_threshold >= 0.0 && input_energy_threshold < 1.0))
    return common::Fail(error, p + "input_energy_threshold must be in [0, 1)");
  if (!arx.IsValid(&e)) return common::Fail(error, p + e);
  if (!resample.IsValid(&e)) return common::Fail(error, p + e);
  if (!oe.IsValid(&e)) return common::Fail(error, p + e);
  if (max_rod_modes < 1 || max_rod_modes > 6)
    return common::Fail(error, p + "max_rod_modes must be in [1, 6]");
  if (!(max_relative_std > 0.0))
    return common::Fail(error, p + "max_relative_std must be > 0");
  if (!(max_unmodelled > 0.0))
    return common::Fail(error, p + "max_unmodelled must be > 0");
  if (!std::isfinite(command_delay_s) || std::abs(command_delay_s) > 1.0)
    return common::Fail(error, p + "command_delay_s must be within ±1 s");
  return true;
}

std::string IdentifyResult::BriefReport() const {
  std::ostringstream s;
  s << "ident: " << grid.size() << " samples at " << Num(grid.rate_hz) << " Hz ("
    << Num(duration_s) << " s), excited " << Num(band_min_rad_s) << "–"
    << Num(band_max_rad_s) << " rad/s, trustworthy " << Num(trustworthy_min_rad_s) << "–"
    << Num(trustworthy_max_rad_s) << " rad/s, " << grid.gaps.size() << " gaps\n";
  for (const SystemIdentification* sys : {&motor, &rod}) {
    if (!sys->identified) continue;
    s << sys->name << ": fit " << Num(sys->fit.fit_percent) << " %"
      << (sys->output_error ? " (validation, output error)" : "");
    for (const auto& m : sys->fit.modes)
      s << ", ω_n " << Num(m.natural_frequency_rad_s) << " rad/s ζ "
        << Num(m.damping_ratio);
    if (sys->output_error && sys == &motor)
      s << ", command delay " << Num(1e3 * motor.oe.delay_s) << " ms";
    if (sys->output_error)
      s << "; trustworthy " << Num(sys->band_min_rad_s) << "–" << Num(sys->band_max_rad_s)
        << " rad/s";
    s << "\n";
  }
  if (rod_structural_ok)
    s << "rod (damping-independent): ω_n " << Num(rod_structural.omega_n_rad_s)
      << " rad/s, c " << Num(rod_structural.stiffness_Nm_rad) << " N·m/rad\n";
  s << "arx(" << arx.model.a.size() << "," << arx.model.b.size() << "," << arx.model.nk
    << "): fit train " << Num(arx.fit_train_percent) << " %, validation "
    << Num(arx.fit_validation_percent) << " %\n";
  for (const auto& w : warnings) s << "warning: " << w << "\n";
  return s.str();
}

bool Identify(const BenchStreams& streams, const IdentifyOptions& options,
              IdentifyResult* result, std::string* error) {
  *result = IdentifyResult();
  if (!options.IsValid(error)) return false;
  const std::string p = "Identify: ";
  const size_t n = streams.stamp_ns.size();
  if (streams.gamma_Nm.size() != n || streams.theta_rad.size() != n)
    return common::Fail(
        error, p + "haptic streams differ in size (stamp_ns " + std::to_string(n) +
                   ", gamma_Nm " + std::to_string(streams.gamma_Nm.size()) +
                   ", theta_rad " + std::to_string(streams.theta_rad.size()) + ")");
  if (streams.cmd_stamp_ns.size() != streams.theta_ref_rad.size())
    return common::Fail(error, p + "command streams differ in size (cmd_stamp_ns " +
                                   std::to_string(streams.cmd_stamp_ns.size()) +
                                   ", theta_ref_rad " +
                                   std::to_string(streams.theta_ref_rad.size()) + ")");
  if (streams.cmd_stamp_ns.empty()) return common::Fail(error, p + "no motor command");
  for (size_t k = 0; k < streams.cmd_stamp_ns.size(); ++k) {
    if (k > 0 && streams.cmd_stamp_ns[k] <= streams.cmd_stamp_ns[k - 1])
      return common::Fail(
          error,
          p + "command stamps not strictly increasing at command " + std::to_string(k));
    if (!std::isfinite(streams.theta_ref_rad[k]))
      return common::Fail(error,
                          p + "non-finite reference at command " + std::to_string(k));
  }
  for (size_t k = 1; k < n; ++k)
    if (streams.stamp_ns[k] <= streams.stamp_ns[k - 1])
      return common::Fail(error, p + "haptic stamps not strictly increasing at frame " +
                                     std::to_string(k));

  // Haptic frames from the first command on (with trim_to_excitation, from the
  // last command before θ* first changes); θ* held at each frame.
  int64_t start_ns = streams.cmd_stamp_ns.front();
  bool trimmed = false;
  if (options.trim_to_excitation) {
    const double ref0 = streams.theta_ref_rad.front();
    for (size_t k = 1; k < streams.theta_ref_rad.size(); ++k)
      if (streams.theta_ref_rad[k] != ref0) {
        start_ns = streams.cmd_stamp_ns[k - 1];
        trimmed = k > 1;
        break;
      }
  }
  const auto first =
      std::lower_bound(streams.stamp_ns.begin(), streams.stamp_ns.end(), start_ns);
  const size_t i0 = static_cast<size_t>(first - streams.stamp_ns.begin());
  if (i0 >= n)
    return common::Fail(error,
                        p + (trimmed ? "θ* first changes after the last haptic frame"
                                     : "the command stream starts after the last "
                                       "haptic frame"));
  if (i0 > 0)
    result->warnings.push_back(
        std::to_string(i0) + " haptic frames (" +
        Num(1e-9 * static_cast<double>(start_ns - streams.stamp_ns.front())) +
        " s) before " + (trimmed ? "θ* starts to change" : "the first command") +
        " were left out");
  const std::vector<int64_t> stamps(streams.stamp_ns.begin() + i0,
                                    streams.stamp_ns.end());
  const std::vector<double> theta(streams.theta_rad.begin() + i0,
                                  streams.theta_rad.end());
  const std::vector<double> gamma(streams.gamma_Nm.begin() + i0, streams.gamma_Nm.end());
  const std::vector<double> theta_ref =
      InterpolateAt(streams.cmd_stamp_ns, streams.theta_ref_rad, stamps,
                    options.reference_interpolation);

  const bool oe_method = options.method == IdentifyOptions::Method::kOutputError;
  ResampleOptions ro = options.resample;
  // The output-error fit does not use the grid: the Welch responses (display,
  // excitation) may then go up to the Nyquist frequency.
  if (oe_method) ro.trustworthy_fraction = 0.5;
  ro.min_samples = std::max<size_t>(ro.min_samples, 128);
  UniformSignal& grid = result->grid;
  std::string e;
  const bool resampled =
      ResampleUniform(stamps, {&theta_ref, &theta, &gamma}, ro, &grid, &e);
  for (const auto& g : grid.gaps)
    result->warnings.push_back("gap of " + Num(g.duration_s()) + " s after stamp " +
                               std::to_string(g.start_stamp_ns) + " ns");
  if (!resampled) return common::Fail(error, p + e);
  if (!grid.gaps.empty())
    result->warnings.push_back("kept the longest gap-free segment, frames " +
                               std::to_string(grid.first_input_index + i0) + ".." +
                               std::to_string(grid.last_input_index + i0));
  const size_t N = grid.size();
  const double fs = grid.rate_hz;
  result->duration_s = (N - 1) * grid.sample_time_s;
  result->trustworthy_max_rad_s = 2.0 * M_PI * grid.trustworthy_max_hz;
  const std::vector<double>& u = grid.channels[0];
  const std::vector<double>& th = grid.channels[1];
  const std::vector<double>& gm = grid.channels[2];
  if (IsConstant(u))
    return common::Fail(
        error, p + "the motor reference θ* is constant over the log: no excitation, "
                   "nothing to identify");
  if (IsConstant(th))
    return common::Fail(
        error, p + "the measured motor angle θ is constant: the motor did not move "
                   "(torque off, or wrong channel?)");
  result->nyquist_rad_s = M_PI * fs;
  if (!oe_method && options.band_max_rad_s > result->trustworthy_max_rad_s &&
      std::isfinite(options.band_max_rad_s))
    result->warnings.push_back("requested band up to " + Num(options.band_max_rad_s) +
                               " rad/s capped at the trustworthy " +
                               Num(result->trustworthy_max_rad_s) + " rad/s (0.4 fs)");

  // Welch segment: at most half the log (so that there are ≥ 3 segments).
  size_t L = options.welch_segment_length;
  while (L > N / 2 && L >= 128) L /= 2;
  if (L > N / 2)
    return common::Fail(error, p + "log too short: " + std::to_string(N) + " samples (" +
                                   Num(result->duration_s) + " s) at " + Num(fs) +
                                   " Hz, need at least 128");
  if (L != options.welch_segment_length)
    result->warnings.push_back("log too short for Welch segments of " +
                               std::to_string(options.welch_segment_length) +
                               " samples: used " + std::to_string(L));
  result->welch_segment_length = L;
  const double resolution = 2.0 * M_PI * fs / static_cast<double>(L);
  if (options.band_min_rad_s > 0.0 && options.band_min_rad_s < 2.0 * resolution)
    result->warnings.push_back(
        "the log/segment is too short for the requested band: "
        "Welch resolution " +
        Num(resolution) + " rad/s, band starts at " + Num(options.band_min_rad_s) +
        " rad/s");

  // Motor θ* → θ.
  result->motor.name = "motor";
  result->motor.input = "theta_ref_rad";
  result->motor.output = "theta_rad";
  IdentifyOptions welch_options = options;
  welch_options.resample.trustworthy_fraction = ro.trustworthy_fraction;
  if (!IdentifySystem(u, th, fs, welch_options, L, options.motor_numerator_order,
                      options.motor_denominator_order, &result->motor, &result->warnings,
                      &e))
    return common::Fail(error, p + "motor: " + e);
  result->band_min_rad_s = result->motor.welch.points.front().omega_rad_s;
  result->band_max_rad_s = result->motor.welch.points.back().omega_rad_s;
  if (options.band_min_rad_s > 0.0 &&
      result->band_min_rad_s > options.band_min_rad_s + 2.0 * resolution)
    result->warnings.push_back("the excitation starts at " + Num(result->band_min_rad_s) +
                               " rad/s, above the requested " +
                               Num(options.band_min_rad_s));
  const double requested_max =
      std::min(options.band_max_rad_s, result->trustworthy_max_rad_s);
  if (result->band_max_rad_s < requested_max - 2.0 * resolution)
    result->warnings.push_back("the excitation ends at " + Num(result->band_max_rad_s) +
                               " rad/s, below the band's " + Num(requested_max) +
                               " rad/s");

  // Rod θ → Γ.
  result->rod.name = "rod";
  result->rod.input = "theta_rad";
  result->rod.output = "gamma_Nm";
  if (!options.identify_rod) {
    result->warnings.push_back("rod identification disabled");
  } else if (IsConstant(gm)) {
    result->warnings.push_back("gamma_Nm is constant: rod not identified");
  } else if (!IdentifySystem(th, gm, fs, welch_options, L, options.rod_numerator_order,
                             options.rod_denominator_order, &result->rod,
                             &result->warnings, &e)) {
    result->warnings.push_back("rod not identified: " + e);
    result->rod.identified = false;
  }
  result->motor.band_min_rad_s = result->band_min_rad_s;
  result->motor.band_max_rad_s = result->band_max_rad_s;
  result->rod.band_min_rad_s = result->band_min_rad_s;
  result->rod.band_max_rad_s = result->band_max_rad_s;
  if (oe_method) {
    result->trustworthy_min_rad_s = 0.0;
    result->trustworthy_max_rad_s = 0.0;
    IdentifyOutputError(streams, i0, options, result);
  }
  // The damping-independent ω_n assumes one mode: only for a rod model with
  // one mode (in its trustworthy band, for the output-error fit).
  std::vector<double> rod_modes_in_band;
  for (const Mode& m : result->rod.fit.modes)
    if (!result->rod.output_error || InBand(result->rod, m.natural_frequency_rad_s))
      rod_modes_in_band.push_back(m.natural_frequency_rad_s);
  const bool single_mode = result->rod.output_error
                               ? rod_modes_in_band.size() == 1
                               : result->rod.fit.model.denominator_order() == 2;
  if (result->rod.identified && single_mode && !result->rod.welch.points.empty()) {
    RodFitOptions rf;
    if (!rod_modes_in_band.empty()) rf.initial_omega_n_rad_s = rod_modes_in_band[0];
    result->rod_structural_ok =
        FitRodNaturalFrequency(result->rod.welch, rf, &result->rod_structural, &e);
    if (!result->rod_structural_ok)
      result->warnings.push_back("rod: no damping-independent ω_n: " + e);
  }

  // ARX of the motor.
  if (!FitArx(u, th, grid.sample_time_s, options.arx, &result->arx, &e))
    return common::Fail(error, p + "ARX: " + e);
  for (const auto& w : result->arx.warnings) result->warnings.push_back("arx: " + w);
  return true;
}

bool WriteIdentification(const IdentifyResult& r, const std::string& output_dir,
                         std::string* error) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(output_dir, ec);
  if (ec)
    return common::Fail(
        error, "WriteIdentification: cannot create " + output_dir + ": " + ec.message());
  auto write = [&](const std::string& name, const std::string& text) {
    const std::string path = (fs::path(output_dir) / name).string();
    std::ofstream f(path);
    if (!f) return common::Fail(error, "WriteIdentification: cannot open " + path);
    f << text;
    f.close();
    if (!f) return common::Fail(error, "WriteIdentification: write failed: " + path);
    return true;
  };
  const std::vector<const SystemIdentification*> systems = {&r.motor, &r.rod};

  std::ostringstream csv;
  csv << "system,method,omega_rad_s,magnitude,phase_rad,coherence,relative_std\n";
  for (const auto* sys : systems) {
    if (!sys->identified) continue;
    for (const FrequencyResponse* frf : {&sys->fft, &sys->welch})
      for (const auto& pt : frf->points)
        csv << sys->name << ',' << frf->method << ',' << Num(pt.omega_rad_s) << ','
            << Num(pt.magnitude) << ',' << Num(pt.phase_rad) << ','
            << (std::isfinite(pt.coherence) ? Num(pt.coherence) : "nan") << ",nan\n";
    if (!sys->output_error || !sys->welch.points.size()) continue;
    // The output-error model from the lowest Welch frequency to Nyquist, with
    // its relative standard error (the band is where it is small).
    const double lo = sys->welch.points.front().omega_rad_s, hi = r.nyquist_rad_s;
    std::vector<double> phase;
    std::vector<std::complex<double>> h;
    const int n = 300;
    for (int i = 0; i < n; ++i) {
      const double w = lo * std::pow(hi / lo, i / (n - 1.0));
      h.push_back(sys->oe.model.Evaluate(w));
      phase.push_back(std::arg(h.back()));
    }
    UnwrapPhase(&phase);
    for (int i = 0; i < n; ++i) {
      const double w = lo * std::pow(hi / lo, i / (n - 1.0));
      csv << sys->name << ",oe," << Num(w) << ',' << Num(std::abs(h[i])) << ','
          << Num(phase[i]) << ",nan," << Num(sys->oe.RelativeStd(w)) << '\n';
    }
    for (const auto& pt : sys->stamps.points)
      csv << sys->name << ",stamps," << Num(pt.omega_rad_s) << ',' << Num(pt.magnitude)
          << ',' << Num(pt.phase_rad) << ",nan," << Num(pt.coherence) << '\n';
  }
  if (!write("frf.csv", csv.str())) return false;

  std::ostringstream y;
  y << "# Continuous transfer functions fitted by feeler::ident; polynomials in s\n"
       "# (rad/s), highest power first; poles/zeros as [re, im] in rad/s.\n";
  for (const auto* sys : systems) {
    if (!sys->identified) continue;
    const auto& f = sys->fit;
    y << sys->name << ":\n"
      << "  input: " << sys->input << "\n  output: " << sys->output << "\n"
      << "  numerator: " << VectorList(f.model.numerator) << "\n"
      << "  denominator: " << VectorList(f.model.denominator) << "\n"
      << "  poles: " << ComplexList(f.poles) << "\n"
      << "  zeros: " << ComplexList(f.zeros) << "\n"
      << "  natural_frequencies_rad_s: "
      << List(f.modes.size(),
              [&](size_t i) { return YamlNum(f.modes[i].natural_frequency_rad_s); })
      << "\n  damping_ratios: "
      << List(f.modes.size(), [&](size_t i) { return YamlNum(f.modes[i].damping_ratio); })
      << "\n  dc_gain: " << YamlNum(f.model.DcGain()) << "\n"
      << "  fit_percent: " << YamlNum(f.fit_percent) << "\n"
      << "  fitted_to: " << sys->welch.method << "\n";
  }
  const auto& am = r.arx.model;
  y << "arx:\n"
    << "  input: theta_ref_rad\n  output: theta_rad\n"
    << "  na: " << am.a.size() << "\n  nb: " << am.b.size() << "\n  nk: " << am.nk << "\n"
    << "  sample_time_s: " << YamlNum(am.sample_time_s) << "\n"
    << "  a: " << VectorList(am.a) << "\n  b: " << VectorList(am.b) << "\n"
    << "  offset: " << YamlNum(am.offset) << "\n"
    << "  discrete_poles: " << ComplexList(r.arx.discrete_poles) << "\n"
    << "  continuous_poles: " << ComplexList(r.arx.continuous_poles) << "\n";
  if (!write("tf.yaml", y.str())) return false;

  // The headline resonances: the rod's, or the motor's if the rod was skipped.
  // Non-finite numbers are written as null.
  using Json = nlohmann::ordered_json;
  const SystemIdentification& head = r.rod.identified ? r.rod : r.motor;
  auto complex_json = [](const std::vector<std::complex<double>>& v) {
    Json a = Json::array();
    for (const auto& z : v) a.push_back({z.real(), z.imag()});
    return a;
  };
  auto modes_json = [](const TfFitResult& f, Json* j) {
    Json& wn = (*j)["resonances_rad_s"] = Json::array();
    for (const auto& m : f.modes) wn.push_back(m.natural_frequency_rad_s);
    Json& zeta = (*j)["damping"] = Json::array();
    for (const auto& m : f.modes) zeta.push_back(m.damping_ratio);
    (*j)["fit_percent"] = f.fit_percent;
  };
  Json j;
  if (!r.log_dir.empty()) j["log"] = r.log_dir;
  j["system"] = head.name;
  modes_json(head.fit, &j);
  for (const auto* sys : systems) {
    Json& s = j[sys->name];
    s["identified"] = sys->identified;
    if (sys->identified) {
      modes_json(sys->fit, &s);
      s["initial_fit_percent"] = sys->fit.initial_fit_percent;
      s["median_coherence"] = MedianCoherence(sys->welch);
      s["numerator_order"] = sys->fit.model.numerator_order();
      s["denominator_order"] = sys->fit.model.denominator_order();
      s["poles"] = complex_json(sys->fit.poles);
      s["fitted_to"] = sys->output_error ? "samples" : "welch";
      s["trustworthy_band_rad_s"] = {sys->band_min_rad_s, sys->band_max_rad_s};
      Json& holes = s["uncertain_within_band_rad_s"] = Json::array();
      for (const auto& h : sys->band_holes) holes.push_back({h.first, h.second});
      Json& in_band = s["resonance_in_band"] = Json::array();
      for (const auto& m : sys->fit.modes)
        in_band.push_back(InBand(*sys, m.natural_frequency_rad_s));
      if (sys->output_error) {
        const OeFit& f = sys->oe;
        s["fit_train_percent"] = f.fit_train_percent;
        s["fit_validation_percent"] = f.fit_validation_percent;
        s["fit_all_percent"] = f.fit_all_percent;
        s["residual_rms"] = f.noise_std;
        s["input_delay_s"] = f.delay_s;
        s["num_train"] = f.num_train;
        s["num_validation"] = f.num_validation;
        s["numerator"] =
            std::vector<double>(f.model.numerator.data(),
                                f.model.numerator.data() + f.model.numerator.size());
        s["denominator"] =
            std::vector<double>(f.model.denominator.data(),
                                f.model.denominator.data() + f.model.denominator.size());
        Json& c = s["order_candidates"] = Json::array();
        for (const OeFit& k : sys->candidates) {
          Json w = Json::array();
          for (const auto& m : k.modes) w.push_back(m.natural_frequency_rad_s);
          c.push_back({{"denominator_order", k.structure.denominator_order},
                       {"resonances_rad_s", w},
                       {"bic_validation", k.bic_validation},
                       {"fit_validation_percent", k.fit_validation_percent},
                       {"admissible", k.admissible},
                       {"chosen",
                        k.structure.denominator_order == f.structure.denominator_order}});
        }
      }
      if (sys == &r.rod && r.rod_structural_ok) {
        const RodFitResult& rs = r.rod_structural;
        double zmin = 0.0, zmax = 0.0;
        if (!rs.damping.empty()) {
          zmin = *std::min_element(rs.damping.begin(), rs.damping.end());
          zmax = *std::max_element(rs.damping.begin(), rs.damping.end());
        }
        s["damping_independent"] = {{"omega_n_rad_s", rs.omega_n_rad_s},
                                    {"stiffness_Nm_rad", rs.stiffness_Nm_rad},
                                    {"rms_residual", rs.rms_residual},
                                    {"num_points", rs.num_points},
                                    {"damping_range", {zmin, zmax}}};
      }
    }
    s["input"] = sys->input;
    s["output"] = sys->output;
  }
  Json& arx = j["arx"];
  arx["na"] = am.a.size();
  arx["nb"] = am.b.size();
  arx["nk"] = am.nk;
  arx["fit_train_percent"] = r.arx.fit_train_percent;
  arx["fit_validation_percent"] = r.arx.fit_validation_percent;
  arx["num_train"] = r.arx.num_train;
  arx["num_validation"] = r.arx.num_validation;
  arx["continuous_poles"] = complex_json(r.arx.continuous_poles);
  Json& arx_wn = arx["natural_frequencies_rad_s"] = Json::array();
  for (const auto& m : r.arx.continuous_modes)
    arx_wn.push_back(m.natural_frequency_rad_s);
  Json& arx_zeta = arx["damping"] = Json::array();
  for (const auto& m : r.arx.continuous_modes) arx_zeta.push_back(m.damping_ratio);
  arx["dc_gain"] = am.DcGain();
  j["sample_rate_hz"] = r.grid.rate_hz;
  j["num_samples"] = r.grid.size();
  j["duration_s"] = r.duration_s;
  j["median_interval_s"] = r.grid.median_interval_s;
  j["interval_std_s"] = r.grid.interval_std_s;
  j["method"] = r.motor.output_error ? "output_error" : "welch_fit";
  j["trustworthy_band_rad_s"] = {r.trustworthy_min_rad_s, r.trustworthy_max_rad_s};
  j["nyquist_rad_s"] = r.nyquist_rad_s;
  j["band_rad_s"] = {r.band_min_rad_s, r.band_max_rad_s};
  j["welch_segment_length"] = r.welch_segment_length;
  Json& gaps = j["gaps"] = Json::array();
  for (const auto& g : r.grid.gaps)
    gaps.push_back({{"start_stamp_ns", g.start_stamp_ns},
                    {"end_stamp_ns", g.end_stamp_ns},
                    {"duration_s", g.duration_s()}});
  j["warnings"] = r.warnings;
  // Bytes that are not UTF-8 (a warning quoting a file name) become U+FFFD.
  return write("summary.json",
               j.dump(2, ' ', false, Json::error_handler_t::replace) + "\n");
}

bool IdentifyBench(const BenchStreams& streams, const IdentifyOptions& options,
                   const std::string& output_dir, IdentifyResult* result,
                   std::string* error) {
  return Identify(streams, options, result, error) &&
         WriteIdentification(*result, output_dir, error);
}

}  // namespace feeler::ident
