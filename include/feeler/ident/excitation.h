// Excitation signals for the bench identification tests (tracker issue 8):
// chirps (for frequency responses) and APRBS (for the ARX model of the motor),
// evaluated at any time or sampled on a uniform grid, and the writer of the
// motor command file that the bench replays.
//
// All signals are motor-1 reference angles θ* in rad (SYSTEM.md §2), times in s
// from the start of the test. Outside [0, duration] a signal holds its offset
// (chirp) or its first/last level (APRBS).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace feeler::ident {

// An excitation signal, a function of time.
class Excitation {
 public:
  virtual ~Excitation() = default;
  // θ*(t) in rad; t in s since the start of the test.
  virtual double Value(double t_s) const = 0;
  // Length of the test in s.
  virtual double duration_s() const = 0;
};

// Sine sweep θ*(t) = offset + A sin(φ(t)), φ(0) = 0.
//   linear:      f(t) = f0 + (f1 − f0) t/T,   φ = 2π (f0 t + (f1 − f0) t²/(2T))
//   logarithmic: f(t) = f0 (f1/f0)^(t/T),     φ = 2π f0 T (k^(t/T) − 1)/ln k, k = f1/f0
// (exponential sweep: equal time per octave, more cycles at low frequency).
struct ChirpOptions {
  enum class Sweep { kLinear, kLogarithmic };
  Sweep sweep = Sweep::kLogarithmic;  ///< How the frequency goes from start to end.
  double amplitude_rad = 0.1;         ///< A > 0.
  double start_hz = 0.2;              ///< f0 > 0 (≥ 0 for a linear sweep).
  double end_hz = 15.0;               ///< f1 > 0, ≠ f0 (either direction).
  double duration_s = 120.0;          ///< T > 0.
  double offset_rad = 0.0;            ///< Mean angle; the value outside [0, T].

  bool IsValid(std::string* error) const;
};

class Chirp : public Excitation {
 public:
  // Returns nullopt (and the reason in *error) if the options are invalid.
  static std::optional<Chirp> Create(const ChirpOptions& options, std::string* error);

  double Value(double t_s) const override;
  double duration_s() const override { return options_.duration_s; }
  // f(t) = φ'(t)/(2π) in Hz; t clamped to [0, T].
  double InstantaneousFrequencyHz(double t_s) const;
  // φ(t) in rad; t clamped to [0, T].
  double Phase(double t_s) const;
  const ChirpOptions& options() const { return options_; }

 private:
  explicit Chirp(const ChirpOptions& options) : options_(options) {}
  ChirpOptions options_;
};

// Amplitude-modulated pseudo-random binary sequence: a staircase whose levels
// are uniform in [min_level_rad, max_level_rad] and whose hold times are
// uniform in [min_hold_s, max_hold_s] (the last hold is cut at the duration).
// Deterministic for a seed on every platform: std::mt19937_64 with uniform
// deviates formed from its raw 64-bit output (not std::uniform_real_distribution,
// whose algorithm is implementation-defined).
// Choose min_hold_s near the rise time of the system and max_hold_s long enough
// to reach steady state (a few time constants: for the motor of SYSTEM.md §5,
// 0.05–0.5 s).
struct AprbsOptions {
  double min_level_rad = -0.2;  ///< Lowest level.
  double max_level_rad = 0.2;   ///< Highest level (> min_level_rad).
  double min_hold_s = 0.05;     ///< Shortest hold time, > 0.
  double max_hold_s = 0.5;      ///< Longest hold time, ≥ min_hold_s.
  double duration_s = 120.0;    ///< Length of the test, > 0.
  uint64_t seed = 1;            ///< Seed of std::mt19937_64.

  bool IsValid(std::string* error) const;
};

class Aprbs : public Excitation {
 public:
  // Returns nullopt (and the reason in *error) if the options are invalid or
  // would need more than 10⁷ steps.
  static std::optional<Aprbs> Create(const AprbsOptions& options, std::string* error);

  double Value(double t_s) const override;
  double duration_s() const override { return options_.duration_s; }
  // Times (s) at which each level starts; switch_times_s()[0] = 0.
  const std::vector<double>& switch_times_s() const { return switch_times_s_; }
  // The level held from switch_times_s()[i] on.
  const std::vector<double>& levels_rad() const { return levels_rad_; }
  const AprbsOptions& options() const { return options_; }

 private:
  explicit Aprbs(const AprbsOptions& options) : options_(options) {}
  AprbsOptions options_;
  std::vector<double> switch_times_s_;
  std::vector<double> levels_rad_;
};

// A signal on a uniform grid.
struct SampledSignal {
  std::vector<int64_t> stamp_ns;  ///< start_stamp_ns + round(k·1e9/rate_hz).
  std::vector<double> value;      ///< The excitation at each stamp (rad).
};

// Samples `excitation` at rate_hz over [0, duration] (both ends included when
// the duration is a multiple of the period), stamps offset by start_stamp_ns.
// Returns false with a message if rate_hz is not positive/finite.
bool SampleExcitation(const Excitation& excitation, double rate_hz,
                      int64_t start_stamp_ns, SampledSignal* out, std::string* error);

// Writes the motor command file replayed by the bench: header
// `stamp_ns,ticks1,ticks2`, one row per sample, ticks1 = round(θ*·4096/(2π)) +
// 2048 (SYSTEM.md §2, zero_ticks = 2048), ticks2 = 2048 (motor 2 held).
// Returns false with a message (nothing is promised about a partial file) if
// the sizes differ, the input is empty, stamps are not strictly increasing, a
// value is not finite or outside the single-turn range 0…4095 ticks, or the
// file cannot be written.
bool WriteMotorCommandCsv(const std::string& path, const std::vector<int64_t>& stamp_ns,
                          const std::vector<double>& theta_ref_rad, std::string* error);

}  // namespace feeler::ident
