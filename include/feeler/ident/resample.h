// Uniform resampling of the haptic stream (≈ 77 Hz, jittery stamps; SYSTEM.md
// §1) for frequency-domain identification, with gap detection.
//
// Method: the grid has the mean rate of the kept segment, (N − 1)/(t_last −
// t_first), and starts at its first stamp; each channel is interpolated
// linearly between the two neighbouring samples. Linear interpolation is a
// tent-kernel filter whose response depends on where a grid point falls
// between two samples (fraction δ): |(1 − δ) + δ e^{−jωT}|, between 1 (δ = 0)
// and cos(π f/fs) (δ = ½), with a delay of up to half a sample. It is −0.9 dB at
// 0.15 fs and −3.2 dB at 0.25 fs in the worst case. When input and output of an
// FRF are interpolated from the *same* stamps (θ and Γ of one haptic frame, and
// θ* sampled at the haptic stamps, see identify.h) the mean effect cancels in
// the ratio Y/U and what is left appears as noise (lower coherence) that grows
// with frequency; the band up to about 0.4 fs (~31 Hz at 77 Hz, short of Nyquist
// where leakage from aliasing dominates) is then trustworthy, which is what
// `trustworthy_max_hz` reports. A single channel compared with an exact signal
// is only trustworthy to about 0.15 fs.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace feeler::ident {

struct ResampleOptions {
  double gap_factor =
      3.0;  ///< An interval > gap_factor × median interval is a gap (> 1).
  size_t min_samples = 32;            ///< Fewest samples in the kept segment (≥ 2).
  double trustworthy_fraction = 0.4;  ///< Trustworthy band up to this × rate (0, 0.5].

  bool IsValid(std::string* error) const;
};

// A hole in the stream: no sample in (start_stamp_ns, end_stamp_ns).
struct Gap {
  size_t index = 0;            ///< Input index of the sample before the gap.
  int64_t start_stamp_ns = 0;  ///< Stamp before the gap.
  int64_t end_stamp_ns = 0;    ///< Stamp after the gap.
  double duration_s() const {
    return 1e-9 * static_cast<double>(end_stamp_ns - start_stamp_ns);
  }
};

struct UniformSignal {
  int64_t start_stamp_ns = 0;  ///< Stamp of grid sample 0 (first kept input stamp).
  double rate_hz = 0.0;        ///< Mean rate of the kept segment.
  double sample_time_s = 0.0;  ///< 1/rate_hz.
  std::vector<std::vector<double>> channels;  ///< Same order as the input channels.

  size_t first_input_index = 0;  ///< Kept input segment [first, last].
  size_t last_input_index = 0;
  std::vector<Gap> gaps;  ///< All gaps found in the input (not only the kept one's ends).

  double median_interval_s = 0.0;  ///< Of the whole input.
  double interval_std_s = 0.0;  ///< Standard deviation of the intervals in the segment.
  double trustworthy_max_hz = 0.0;  ///< trustworthy_fraction × rate_hz (see above).

  size_t size() const { return channels.empty() ? 0 : channels[0].size(); }
  // Stamp of grid sample k.
  int64_t stamp_ns(size_t k) const;
};

// Resamples the channels (each one value per stamp) onto the uniform grid of
// the longest gap-free segment of `stamp_ns`.
// Returns false with a message if: the options are invalid, there are no
// channels, a channel's size differs from the stamps', a value is not finite,
// stamps are not strictly increasing (the index is named), or the longest
// gap-free segment has fewer than min_samples samples. Gaps are reported in
// out->gaps whether or not the call succeeds.
bool ResampleUniform(const std::vector<int64_t>& stamp_ns,
                     const std::vector<const std::vector<double>*>& channels,
                     const ResampleOptions& options, UniformSignal* out,
                     std::string* error);

// Value of a stream (stamps strictly increasing) at the query stamps.
// kLinear interpolates and holds the end values outside; kZeroOrderHold gives
// the last sample at or before the query (the first sample before the stream).
// Requires non-empty, equal-size stamps and values; returns an empty vector
// otherwise.
enum class Interpolation { kLinear, kZeroOrderHold };
std::vector<double> InterpolateAt(const std::vector<int64_t>& stamp_ns,
                                  const std::vector<double>& value,
                                  const std::vector<int64_t>& query_stamp_ns,
                                  Interpolation method);

}  // namespace feeler::ident
