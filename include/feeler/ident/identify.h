// Bench identification (tracker issues 8, 20): from the decoded streams of a
// bench test (antenna on the FT sensor, fixed base; SYSTEM.md §5, §6), computes
//   - the motor model θ* → θ and the rod model θ → Γ by output error on the
//     true sample stamps (output_error.h, the default): θ* held from each
//     command as the servo holds it, with the command delay estimated; the
//     servo fitted first (ω_n, ζ, its zero, the delay), the rod then from θ*
//     through the identified servo, so that neither the encoder's
//     quantisation of θ nor any interpolation enters as input noise;
//   - the rod's model order automatically: 1 … max_rod_modes modes fitted on
//     training blocks and compared by BIC on held-out blocks; a candidate with
//     two modes within one resonance, or a mode above Nyquist, is not an
//     order; every mode of the chosen model is reported;
//   - the trustworthy band of each system from the method's own error: where
//     the fit's relative standard error (covariance) is ≤ max_relative_std and
//     the data's correction to the model (UnmodelledResponse) is ≤
//     max_unmodelled of the response, at ±5 % frequency resolution, within the
//     excited band and below Nyquist; stretches inside it that fail
//     (anti-resonances, the top of a lightly damped peak) are listed;
//   - for display: the FFT ratio and Welch's H1 on a uniform grid (frf.h) and
//     the model plus the correction on the stamps ("stamps" rows of frf.csv);
//   - an ARX model of the motor θ* → θ with its validation fit (arx.h);
// and writes them to an output directory (WriteIdentification).
//
// Grid (display, ARX, and the whole method with Method::kWelchFit): θ* is
// sampled at the haptic stamps by zero-order hold, haptic samples before the
// first command (with trim_to_excitation: before the first command that
// changes θ*) are dropped, then θ*, θ and Γ are resampled together onto the
// uniform grid of the longest gap-free segment (resample.h). With kWelchFit the
// band is capped at 0.4 × the sample rate and the transfer functions are
// fitted to the Welch responses: on a jittery stream the interpolation error
// enters the input spectrum as noise and biases |H| low (issue 20).
//
// Rod model orders: with drag on the absolute tip velocity (SYSTEM.md §6),
//   Γ/θ = −c (s² + 2ζω_n s)/(s² + 2ζω_n s + ω_n²),
// a high-pass with one resonance: numerator 2k / denominator 2k for k modes
// (the automatic order's candidates; manual orders with rod_auto_order
// false). The motor default is 1/2 like G(s) of §5.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "feeler/ident/arx.h"
#include "feeler/ident/frf.h"
#include "feeler/ident/output_error.h"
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
  /// kOutputError (default): the models are fitted to the stamped samples
  /// with θ* held as the servo held it (output_error.h); the Welch responses
  /// are kept for display and for the damping-independent rod fit.
  /// kWelchFit: the transfer functions are fitted to the Welch responses on
  /// the resampled grid (biased when the stream is jittery, issue 20).
  enum class Method { kOutputError, kWelchFit };
  Method method = Method::kOutputError;
  /// Rod model order: with rod_auto_order, 1…max_rod_modes modes (numerator
  /// and denominator 2k) are fitted and the one with the lowest validation
  /// BIC is kept (output_error.h); otherwise the orders below.
  bool rod_auto_order = true;
  int max_rod_modes = 3;
  int rod_numerator_order = 2;        ///< m of the rod model θ → Γ (manual order).
  int rod_denominator_order = 2;      ///< n of the rod model (2 per mode; manual).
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
  /// Output error: the servo acts on a command this long after its stamp
  /// (negative: before).
  double command_delay_s = 0.0;
  /// Output error: estimate that delay with the motor model (started at
  /// command_delay_s); the rod then uses the motor's.
  bool estimate_command_delay = true;
  /// Output error: the trustworthy band is where the relative standard error
  /// of the fitted response (OeFit::RelativeStd) is at most this, within the
  /// excited band and below the stream's Nyquist frequency.
  double max_relative_std = 0.02;
  /// … and where the data's correction to the model (UnmodelledResponse:
  /// model error and noise) is at most this fraction of the response.
  double max_unmodelled = 0.05;
  OeOptions oe;  ///< Split, iterations, grid (its range is set from the log).

  bool IsValid(std::string* error) const;
};

// One system's frequency responses and fitted model.
struct SystemIdentification {
  std::string name;           ///< "motor" or "rod".
  std::string input, output;  ///< Signal names, e.g. "theta_ref_rad", "theta_rad".
  bool identified = false;    ///< False if skipped (see warnings).
  FrequencyResponse fft;      ///< FFT ratio (on the resampled grid).
  FrequencyResponse welch;    ///< Welch H1 with coherence (on the resampled grid).
  /// The model: the output-error fit (modes, poles, zeros, fit_percent = its
  /// validation fit), or with kWelchFit the fit to `welch`.
  TfFitResult fit;
  bool output_error = false;  ///< `oe` holds the output-error fit.
  OeFit oe;
  std::vector<OeFit> candidates;  ///< Rod orders compared (auto order).
  /// Where RelativeStd ≤ max_relative_std (output error), else the Welch band.
  double band_min_rad_s = 0.0, band_max_rad_s = 0.0;
  /// Output error: stretches inside the band where the bounds are not met
  /// (anti-resonances, where |H| is small; the height of a lightly damped peak).
  std::vector<std::pair<double, double>> band_holes;
  /// Output error: the model plus the data's correction on the true stamps
  /// (UnmodelledResponse), method "stamps"; `coherence` holds the relative
  /// size of the correction.
  FrequencyResponse stamps;
};

// True if ω lies in the system's trustworthy band [band_min, band_max].
bool InBand(const SystemIdentification& sys, double omega_rad_s);

struct IdentifyResult {
  /// The log the streams were read from (set by pipeline::IdentifyLog; the
  /// "log" of summary.json when not empty).
  std::string log_dir;
  UniformSignal grid;       ///< Channels θ*, θ, Γ on the uniform grid, gaps.
  double duration_s = 0.0;  ///< Of the kept segment.
  /// Output error: the motor's band (SystemIdentification::band_*); kWelchFit:
  /// 0 … 2π × grid.trustworthy_max_hz.
  double trustworthy_min_rad_s = 0.0;
  double trustworthy_max_rad_s = 0.0;
  double nyquist_rad_s = 0.0;   ///< π × the mean frame rate.
  double band_min_rad_s = 0.0;  ///< Band actually covered by the motor FRF.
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
//   frf.csv      system,method,omega_rad_s,magnitude,phase_rad,coherence,relative_std
//                (methods fft, welch; oe: the model, relative_std its relative
//                standard error; stamps: model plus the data's correction,
//                relative_std the correction's relative size)
//   tf.yaml      per system: numerator, denominator (highest power first),
//                poles, zeros ([re, im] rad/s), modes, fit_percent; the ARX model
//   summary.json log (result.log_dir, if set), method, resonances_rad_s, damping,
//                fit_percent (rod, or motor when the rod was skipped), motor
//                and rod blocks, arx {na, nb, nk,
//                fit_train_percent, fit_validation_percent, continuous poles},
//                sample rate, trustworthy band (the motor's; per system in
//                its block with the uncertain stretches, the fit on training
//                and validation, the input delay, the order candidates),
//                Nyquist, band, gaps, warnings
// Returns false with a message if a file cannot be written.
bool WriteIdentification(const IdentifyResult& result, const std::string& output_dir,
                         std::string* error);

// Identify() then WriteIdentification().
bool IdentifyBench(const BenchStreams& streams, const IdentifyOptions& options,
                   const std::string& output_dir, IdentifyResult* result,
                   std::string* error);

}  // namespace feeler::ident
