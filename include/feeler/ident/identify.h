// Bench identification (tracker issue 8): from the decoded streams of a bench
// test (antenna on the FT sensor, fixed base; SYSTEM.md §5, §6), computes
//   - the motor frequency response θ* → θ and the rod response θ → Γ, each by
//     the FFT ratio and by Welch's H1 (frf.h);
//   - continuous transfer functions fitted to the Welch responses (tf_fit.h);
//   - an ARX model of the motor θ* → θ with its validation fit (arx.h);
// and writes them to an output directory (WriteIdentification).
//
// Pipeline: θ* (the command stream, its own stamps) is sampled at the haptic
// stamps by zero-order hold (the servo holds the last target), haptic samples
// before the first command (with trim_to_excitation: before the first command
// that changes θ*) are dropped, then θ*, θ and Γ are resampled
// together onto the uniform grid of the longest gap-free segment (resample.h),
// so the interpolation acts alike on input and output. The band is the
// requested one, capped at 0.4 × the sample rate (trustworthy band) and
// limited to where θ* has energy.
//
// Rod model orders: with drag on the absolute tip velocity (SYSTEM.md §6),
//   Γ/θ = −c (s² + 2ζω_n s)/(s² + 2ζω_n s + ω_n²),
// a high-pass with one resonance, so the default rod model is numerator 2 /
// denominator 2 (two modes: 4/4). The motor default is 1/2 like G(s) of §5.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "feeler/ident/arx.h"
#include "feeler/ident/frf.h"
#include "feeler/ident/resample.h"
#include "feeler/ident/rod_fit.h"
#include "feeler/ident/tf_fit.h"

namespace feeler::ident {

// The decoded streams of one bench log.
struct BenchStreams {
  std::vector<int64_t> stamp_ns;  ///< Haptic frames (≈ 77 Hz, jittery), increasing.
  std::vector<double> gamma_Nm;  ///< Bending moment Γ per frame (zeroed, SYSTEM.md §2).
  std::vector<double> theta_rad;      ///< Measured motor angle θ per frame.
  std::vector<int64_t> cmd_stamp_ns;  ///< Motor commands, increasing.
  std::vector<double> theta_ref_rad;  ///< Reference θ* per command.
};

struct IdentifyOptions {
  int rod_numerator_order = 2;        ///< m of the rod model θ → Γ (see above).
  int rod_denominator_order = 2;      ///< n of the rod model (2 per mode).
  int motor_numerator_order = 1;      ///< m of the motor model θ* → θ.
  int motor_denominator_order = 2;    ///< n of the motor model.
  size_t welch_segment_length = 512;  ///< Samples per Welch segment (≥ 64; halved,
                                      ///< with a warning, while the log is shorter
                                      ///< than two segments).
  double band_min_rad_s = 0.0;        ///< Lower band edge (0: the first bin).
  double band_max_rad_s = std::numeric_limits<double>::infinity();  ///< Upper band edge,
                                                                    ///< capped at 0.4 fs.
  double input_energy_threshold = 1e-3;  ///< Relative input power to keep a bin.
  TfFitOptions::Weighting weighting =
      TfFitOptions::Weighting::kCoherenceInverseMagnitude;  ///< TF fit weights.
  ArxOptions arx;  ///< ARX orders and validation fraction (na 2, nb 2, nk 1, 0.3).
  ResampleOptions resample;  ///< Gap factor, minimum samples, trustworthy fraction.
  bool identify_rod = true;  ///< Fit θ → Γ (skipped with a warning if Γ is constant).
  /// Start the analysis at the first command that changes θ*: what the rod does
  /// before (a release test, a hand on the rod) is not a response to θ* and
  /// would dominate the low-frequency end of θ → Γ.
  bool trim_to_excitation = true;
  /// How θ* is sampled at the haptic stamps: kZeroOrderHold is the target the
  /// servo holds (exact, but its steps alias into the band when the command
  /// rate is not well above the excited band); kLinear treats the commands as
  /// samples of a smooth signal (no aliasing, but the hold's delay of half a
  /// command period becomes part of the motor response).
  Interpolation reference_interpolation = Interpolation::kZeroOrderHold;

  bool IsValid(std::string* error) const;
};

// One system's frequency responses and fitted model.
struct SystemIdentification {
  std::string name;           ///< "motor" or "rod".
  std::string input, output;  ///< Signal names, e.g. "theta_ref_rad", "theta_rad".
  bool identified = false;    ///< False if skipped (see warnings).
  FrequencyResponse fft;      ///< FFT ratio.
  FrequencyResponse welch;    ///< Welch H1 with coherence.
  TfFitResult fit;            ///< Fitted to `welch`.
};

struct IdentifyResult {
  /// The log the streams were read from (set by pipeline::IdentifyLog; the
  /// "log" of summary.json when not empty).
  std::string log_dir;
  UniformSignal grid;       ///< Channels θ*, θ, Γ on the uniform grid, gaps.
  double duration_s = 0.0;  ///< Of the kept segment.
  double trustworthy_max_rad_s = 0.0;  ///< 2π × grid.trustworthy_max_hz.
  double band_min_rad_s = 0.0;         ///< Band actually covered by the motor FRF.
  double band_max_rad_s = 0.0;
  size_t welch_segment_length = 0;  ///< Used (may be shorter than requested).
  SystemIdentification motor;
  SystemIdentification rod;
  /// ω_n and c of the rod from Re(H/(c+H)) (rod_fit.h): independent of an
  /// amplitude-dependent damping (water); single-mode rod models only
  /// (rod_denominator_order 2). Valid if rod_structural_ok.
  RodFitResult rod_structural;
  bool rod_structural_ok = false;
  ArxResult arx;
  std::vector<std::string> warnings;  ///< Gaps, short log, low coherence, skipped parts.

  // A few lines: rate, band, modes, fits, warnings.
  std::string BriefReport() const;
};

// Runs the pipeline above. Returns false with a message if the options are
// invalid, stream sizes differ, stamps are not increasing, a value is not
// finite, the command stream does not overlap the haptic stream, the kept
// segment is too short (< 128 samples, or too short for the ARX split), θ* or
// θ is constant (no excitation / the motor did not move), or the motor fit
// fails. A failure of the rod part only gives a warning.
bool Identify(const BenchStreams& streams, const IdentifyOptions& options,
              IdentifyResult* result, std::string* error);

// Writes into output_dir (created if missing):
//   frf.csv      system,method,omega_rad_s,magnitude,phase_rad,coherence
//   tf.yaml      per system: numerator, denominator (highest power first),
//                poles, zeros ([re, im] rad/s), modes, fit_percent; the ARX model
//   summary.json log (result.log_dir, if set), resonances_rad_s, damping,
//                fit_percent (rod, or motor when the rod was skipped), motor
//                and rod blocks, arx {na, nb, nk,
//                fit_train_percent, fit_validation_percent, continuous poles},
//                sample rate, trustworthy band, band, gaps, warnings
// Returns false with a message if a file cannot be written.
bool WriteIdentification(const IdentifyResult& result, const std::string& output_dir,
                         std::string* error);

// Identify() then WriteIdentification().
bool IdentifyBench(const BenchStreams& streams, const IdentifyOptions& options,
                   const std::string& output_dir, IdentifyResult* result,
                   std::string* error);

}  // namespace feeler::ident
