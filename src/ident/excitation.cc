#include "feeler/ident/excitation.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>

#include "feeler/common/error.h"

namespace feeler::ident {
namespace {

bool Finite(double x) { return std::isfinite(x); }

// Uniform deviate in [0, 1) from the top 53 bits of one draw: the same on
// every platform for a given seed.
double Uniform01(std::mt19937_64* gen) {
  return static_cast<double>((*gen)() >> 11) * (1.0 / 9007199254740992.0);
}

}  // namespace

bool ChirpOptions::IsValid(std::string* error) const {
  const std::string p = "ChirpOptions: ";
  if (!Finite(amplitude_rad) || amplitude_rad <= 0.0)
    return common::Fail(error, p + "amplitude_rad must be > 0");
  if (!Finite(duration_s) || duration_s <= 0.0)
    return common::Fail(error, p + "duration_s must be > 0");
  if (!Finite(offset_rad)) return common::Fail(error, p + "offset_rad must be finite");
  if (!Finite(start_hz) || !Finite(end_hz))
    return common::Fail(error, p + "frequencies must be finite");
  if (sweep == Sweep::kLogarithmic) {
    if (start_hz <= 0.0 || end_hz <= 0.0)
      return common::Fail(error,
                          p + "a logarithmic sweep needs start_hz > 0 and end_hz > 0");
    if (start_hz == end_hz) return common::Fail(error, p + "start_hz equals end_hz");
  } else if (start_hz < 0.0 || end_hz < 0.0 || start_hz == end_hz) {
    return common::Fail(error,
                        p + "a linear sweep needs start_hz, end_hz >= 0 and different");
  }
  return true;
}

std::optional<Chirp> Chirp::Create(const ChirpOptions& options, std::string* error) {
  if (!options.IsValid(error)) return std::nullopt;
  return Chirp(options);
}

double Chirp::Phase(double t_s) const {
  const double T = options_.duration_s;
  const double t = std::clamp(t_s, 0.0, T);
  const double f0 = options_.start_hz, f1 = options_.end_hz;
  if (options_.sweep == ChirpOptions::Sweep::kLinear)
    return 2.0 * M_PI * (f0 * t + (f1 - f0) * t * t / (2.0 * T));
  const double lnk = std::log(f1 / f0);
  return 2.0 * M_PI * f0 * T * std::expm1(lnk * t / T) / lnk;
}

double Chirp::InstantaneousFrequencyHz(double t_s) const {
  const double T = options_.duration_s;
  const double t = std::clamp(t_s, 0.0, T);
  const double f0 = options_.start_hz, f1 = options_.end_hz;
  if (options_.sweep == ChirpOptions::Sweep::kLinear) return f0 + (f1 - f0) * t / T;
  return f0 * std::pow(f1 / f0, t / T);
}

double Chirp::Value(double t_s) const {
  if (!(t_s >= 0.0 && t_s <= options_.duration_s)) return options_.offset_rad;
  return options_.offset_rad + options_.amplitude_rad * std::sin(Phase(t_s));
}

bool AprbsOptions::IsValid(std::string* error) const {
  const std::string p = "AprbsOptions: ";
  if (!Finite(min_level_rad) || !Finite(max_level_rad) || max_level_rad <= min_level_rad)
    return common::Fail(error, p + "need finite min_level_rad < max_level_rad");
  if (!Finite(min_hold_s) || min_hold_s <= 0.0)
    return common::Fail(error, p + "min_hold_s must be > 0");
  if (!Finite(max_hold_s) || max_hold_s < min_hold_s)
    return common::Fail(error, p + "max_hold_s must be >= min_hold_s");
  if (!Finite(duration_s) || duration_s <= 0.0)
    return common::Fail(error, p + "duration_s must be > 0");
  if (duration_s / min_hold_s > 1e7)
    return common::Fail(error, p + "duration_s/min_hold_s > 1e7 steps");
  return true;
}

std::optional<Aprbs> Aprbs::Create(const AprbsOptions& options, std::string* error) {
  if (!options.IsValid(error)) return std::nullopt;
  Aprbs a(options);
  std::mt19937_64 gen(options.seed);
  double t = 0.0;
  while (t < options.duration_s) {
    const double level =
        options.min_level_rad +
        (options.max_level_rad - options.min_level_rad) * Uniform01(&gen);
    const double hold =
        options.min_hold_s + (options.max_hold_s - options.min_hold_s) * Uniform01(&gen);
    a.switch_times_s_.push_back(t);
    a.levels_rad_.push_back(level);
    t += hold;
  }
  return a;
}

double Aprbs::Value(double t_s) const {
  if (!(t_s > 0.0)) return levels_rad_.front();  // also NaN
  // Last switch time <= t.
  auto it = std::upper_bound(switch_times_s_.begin(), switch_times_s_.end(), t_s);
  return levels_rad_[static_cast<size_t>(it - switch_times_s_.begin()) - 1];
}

bool SampleExcitation(const Excitation& excitation, double rate_hz,
                      int64_t start_stamp_ns, SampledSignal* out, std::string* error) {
  if (!Finite(rate_hz) || rate_hz <= 0.0)
    return common::Fail(error, "SampleExcitation: rate_hz must be > 0");
  const double T = excitation.duration_s();
  const int64_t n = static_cast<int64_t>(std::floor(T * rate_hz + 1e-9)) + 1;
  if (n > 100000000)
    return common::Fail(error, "SampleExcitation: more than 1e8 samples");
  out->stamp_ns.resize(n);
  out->value.resize(n);
  for (int64_t k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) / rate_hz;
    out->stamp_ns[k] = start_stamp_ns + static_cast<int64_t>(std::llround(t * 1e9));
    out->value[k] = excitation.Value(t);
  }
  return true;
}

bool WriteMotorCommandCsv(const std::string& path, const std::vector<int64_t>& stamp_ns,
                          const std::vector<double>& theta_ref_rad, std::string* error) {
  const std::string p = "WriteMotorCommandCsv(" + path + "): ";
  if (stamp_ns.size() != theta_ref_rad.size())
    return common::Fail(error, p + "stamp_ns has " + std::to_string(stamp_ns.size()) +
                                   " samples but theta_ref_rad " +
                                   std::to_string(theta_ref_rad.size()));
  if (stamp_ns.empty()) return common::Fail(error, p + "no samples");
  std::ostringstream body;
  body << "stamp_ns,ticks1,ticks2\n";
  for (size_t k = 0; k < stamp_ns.size(); ++k) {
    if (k > 0 && stamp_ns[k] <= stamp_ns[k - 1])
      return common::Fail(
          error, p + "stamps not strictly increasing at sample " + std::to_string(k));
    const double th = theta_ref_rad[k];
    if (!Finite(th))
      return common::Fail(error, p + "non-finite angle at sample " + std::to_string(k));
    const long long ticks = std::llround(th * 4096.0 / (2.0 * M_PI)) + 2048;
    if (ticks < 0 || ticks > 4095)
      return common::Fail(error, p + "angle " + std::to_string(th) + " rad at sample " +
                                     std::to_string(k) + " is outside 0..4095 ticks");
    body << stamp_ns[k] << ',' << ticks << ",2048\n";
  }
  std::ofstream f(path);
  if (!f) return common::Fail(error, p + "cannot open for writing");
  f << body.str();
  f.close();
  if (!f) return common::Fail(error, p + "write failed");
  return true;
}

}  // namespace feeler::ident
