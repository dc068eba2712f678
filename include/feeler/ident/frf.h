// Non-parametric frequency response H(jω) = Y/U from an input u to an output y
// sampled on the same uniform grid (resample.h), by two methods:
//   - FFT ratio: H = Y(ω_k)/U(ω_k) at the bins of the whole record where the
//     input has energy. No averaging: noisy, unbiased for periodic-like inputs,
//     leakage for transients. Coherence is not defined (NaN).
//   - Welch H1: Hann-windowed segments with 50 % overlap, averaged auto/cross
//     spectra, H1 = P_uy/P_uu and coherence γ² = |P_uy|²/(P_uu P_yy). H1 is
//     unbiased for noise on y only; noise on u biases |H| down. The resolution
//     is fs/segment_length; a lightly damped peak narrower than a few bins is
//     smeared (ζ biased up).
// Each signal has its mean removed (per record / per segment). FFTs use Eigen's
// FFT module (kissfft). Frequencies are returned in rad/s, phase unwrapped
// along frequency from the lowest point.
//
// Band: a point is returned if ω > 0, ω_min ≤ ω ≤ ω_max with ω_max capped at
// max_fraction_of_rate × 2π fs (below Nyquist: the tent filter of the
// resampler and aliasing), and the input spectrum at that frequency is at
// least input_energy_threshold × its maximum over the band (the excitation
// covers it).
#pragma once

#include <complex>
#include <limits>
#include <string>
#include <vector>

namespace feeler::ident {

struct FrfPoint {
  double omega_rad_s = 0.0;
  std::complex<double> response;  ///< H(jω).
  double magnitude = 0.0;         ///< |H|.
  double phase_rad = 0.0;         ///< arg H, unwrapped along frequency.
  double coherence = std::numeric_limits<double>::quiet_NaN();  ///< γ² (NaN for FFT).
};

struct FrequencyResponse {
  std::string method;             ///< "fft" or "welch".
  std::vector<FrfPoint> points;   ///< Increasing ω.
  double resolution_rad_s = 0.0;  ///< Bin spacing 2π fs/N.
};

struct FrfOptions {
  enum class Method { kFft, kWelch };
  Method method = Method::kWelch;  ///< Estimator.
  size_t segment_length = 512;   ///< Welch segment (samples, ≥ 16); ≤ record length.
  double min_omega_rad_s = 0.0;  ///< Lower band edge (0: from the first bin).
  double max_omega_rad_s = std::numeric_limits<double>::infinity();  ///< Upper band edge.
  double max_fraction_of_rate = 0.4;  ///< ω_max ≤ this × 2π fs, in (0, 0.5].
  double input_energy_threshold =
      1e-3;  ///< Relative input power to keep a bin, in [0, 1).

  bool IsValid(std::string* error) const;
};

// Estimates H from u to y (same size, sampled at sample_rate_hz).
// Returns false with a message if the options are invalid, the sizes differ, a
// value is not finite, the record is shorter than 16 samples (or than one
// Welch segment), the input is constant (no excitation), or no frequency is
// left in the band.
bool EstimateFrf(const std::vector<double>& u, const std::vector<double>& y,
                 double sample_rate_hz, const FrfOptions& options, FrequencyResponse* out,
                 std::string* error);

// Unwraps a phase sequence in place (jumps > π are taken as 2π wraps).
void UnwrapPhase(std::vector<double>* phase_rad);

// True if the signal is constant to within 1e-9 × max(1, max |x|) (std dev).
bool IsConstant(const std::vector<double>& x);

}  // namespace feeler::ident
