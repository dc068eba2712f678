// Count, RMS, maximum and quantiles of a stream of non-negative values (the
// contact-point errors, the window's solve times) in memory that does not
// grow with the stream.
//
// The first kExactValues values are held as they are: their quantiles are
// exact. Beyond that the accumulator switches to a histogram on the values'
// binary exponent and the top kMantissaBits bits of their mantissa (1024
// bins per octave, each octave's bins allocated when first hit). The counts
// stay exact, so the bin holding the value of any rank is known, and
// Quantile returns that bin's midpoint clamped to [min, max] (the first and
// last ranks: min and max themselves, held exactly): its relative
// error against the exact value is at most 2^-(kMantissaBits + 1) = 1/2048
// (< 0.05 %) for values in [2^-40, 2^23); the count, RMS and maximum stay
// exact. Values below 2^-40 (or zero) fall in one bin and come out as the
// minimum; values from 2^23 on in another and come out as the maximum.
// Non-finite values count and enter the RMS (which becomes non-finite) but
// not the quantiles.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace feeler::evaluation {

class ErrorAccumulator {
 public:
  static constexpr std::size_t kExactValues = 8192;
  static constexpr int kMantissaBits = 10;

  void Add(double value);

  int64_t count() const { return count_; }
  double sum() const { return sum_; }
  double rms() const;  ///< 0 when empty.
  double max() const;  ///< 0 when empty.
  /// True while every value is held (quantiles exact).
  bool exact() const { return !spilled_; }

  /// The value of rank k (0-based, ascending) among the finite values, exact
  /// while exact(), else within the relative bound above. 0 when there are
  /// none; k is clamped to the last rank.
  double AtRank(int64_t k) const;
  /// The value of rank round(q (n − 1)), the nearest-rank quantile.
  double Quantile(double q) const;
  /// The number of finite values.
  int64_t finite_count() const;

 private:
  void Spill();
  void AddToHistogram(double value);

  int64_t count_ = 0;
  double sum_ = 0.0, sum_sq_ = 0.0;
  double min_ = 0.0, max_ = 0.0;  // Of the finite values.
  int64_t finite_ = 0;
  // Exact mode: the finite values (quantiles select on a copy).
  std::vector<double> values_;
  // Histogram mode: bins_[octave][bin], an octave's bins empty until hit;
  // below_ and above_ the values under and over the octaves' range.
  bool spilled_ = false;
  std::vector<std::vector<uint32_t>> bins_;
  int64_t below_ = 0, above_ = 0;
};

}  // namespace feeler::evaluation
