// Residual spectra (tracker issue 15, report.html): the power spectral
// density of each channel's normalised residual z before and after the
// selected effects, by Welch's method on the rows' own rate.
//
// The rows of a channel are taken in order as sampled at the rate the gap
// grid gives them (gap_grid.h: the haptic frame rate, or the IMU rows' rate),
// so the spectrum and the grid's octave bands describe the same sequence. A
// channel's rows are cut into runs where t_s does not go back (the IMU
// channels hold their axes one after the other); segments never straddle two
// runs. Each segment (length L, 50 % overlap, periodic Hann window w, no
// detrending: a constant bias belongs to the gap as it does in the grid's
// lowest band) gives |Z_k|² / Σ w², and the PSD is their mean over the
// segments: the density in units of z² per (f_s / 2) one-sided, so that a
// white residual of unit variance (the model's noise floor) has PSD 1 in
// every bin, and the band's mean PSD is its excess + 1. FFTs use Eigen's FFT
// module (kissfft). A stationary white residual's estimate has, per bin,
// relative standard deviation ≈ 1 / √(0.9 · segments) (the Hann overlap's
// correlation).
#pragma once

#include <string>
#include <vector>

#include "feeler/diagnosis/replay.h"

namespace feeler::diagnosis {

struct SpectrumOptions {
  /// Largest segment (rows, a power of two ≥ 16); a channel gets the largest
  /// power of two ≤ its longest run / 4 up to this (that run then holds ≥ 7
  /// half-overlapping segments), and at least min_segment_length.
  int max_segment_length = 256;
  int min_segment_length = 16;  ///< Channels without a run this long: none.
  bool IsValid(std::string* error) const;
};

/// Welch PSD of one sequence cut into runs (`run_starts`: first index of each
/// run, increasing, the first 0) with segments of `segment_length` samples.
/// A non-finite value is skipped and ends its stretch: segments lie inside
/// the finite stretches of a run. Bins k = 0 … L/2 at f_k = k · rate_hz / L.
/// False when no stretch holds a segment.

bool WelchPsd(const std::vector<double>& z, const std::vector<size_t>& run_starts,
              int segment_length, double rate_hz, std::vector<double>* f_hz,
              std::vector<double>* psd, int* segments);

/// The first index of each run of a channel's rows: a run ends where t_s
/// goes back (the IMU channels' axes one after the other) and, with
/// `split_at_gaps`, where the next row comes more than 1.5 sampling periods
/// (1 / rate_hz) later (rows left out: contacts, settle windows, pose gaps).
std::vector<size_t> ResidualRunStarts(const std::vector<ResidualRow>& rows,
                                      double rate_hz, bool split_at_gaps);

struct ResidualSpectrum {
  int channel = 0;
  double rate_hz = 0.0;  ///< The rows' rate (Nyquist at rate_hz / 2).
  int segment_length = 0;
  int segments_before = 0, segments_after = 0;
  std::vector<double> f_hz;        ///< Bins 0 … L/2.
  std::vector<double> psd_before;  ///< The model's residual (1: the noise floor).
  std::vector<double> psd_after;   ///< With the selected effects (empty: no rows).
  /// The gap grid's octave band edges inside (0, Nyquist), decreasing
  /// (f_s/4, f_s/8, …); empty for the contact channel (one band).
  std::vector<double> band_edges_hz;
};

/// The spectra of every channel with enough rows in `before` (the model's
/// replay) and, where it has them, `after` (the replay with the selected
/// effects; the same replay when none is selected). `max_levels`: the gap
/// grid's (GapOptions::max_levels), for the band edges.
std::vector<ResidualSpectrum> ResidualSpectra(const ReplayResult& before,
                                              const ReplayResult& after,
                                              const SpectrumOptions& options,
                                              int max_levels);

/// The spectra as inline SVG panels (one per channel) with a heading, for
/// report.html: 10 log10 PSD against log f, the noise floor (0 dB) as a
/// line, the octave band edges dotted. Empty when there is no spectrum.
std::string ResidualSpectraHtml(const std::vector<ResidualSpectrum>& spectra);

}  // namespace feeler::diagnosis
