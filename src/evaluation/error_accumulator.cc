#include "feeler/evaluation/error_accumulator.h"

#include <algorithm>
#include <cmath>

namespace feeler::evaluation {
namespace {

// Octaves [2^(e−1), 2^e) for frexp exponents e in [kMinExponent, kMaxExponent].
constexpr int kMinExponent = -39;  // 2^-40 …
constexpr int kMaxExponent = 23;   // … 2^23.
constexpr int kOctaves = kMaxExponent - kMinExponent + 1;
constexpr int kBinsPerOctave = 1 << ErrorAccumulator::kMantissaBits;

}  // namespace

void ErrorAccumulator::Add(double value) {
  ++count_;
  sum_ += value;
  sum_sq_ += value * value;
  if (!std::isfinite(value)) return;
  min_ = finite_ == 0 ? value : std::min(min_, value);
  max_ = finite_ == 0 ? value : std::max(max_, value);
  ++finite_;
  if (spilled_) {
    AddToHistogram(value);
    return;
  }
  values_.push_back(value);
  if (values_.size() > kExactValues) Spill();
}

void ErrorAccumulator::Spill() {
  spilled_ = true;
  bins_.assign(kOctaves, {});
  for (double v : values_) AddToHistogram(v);
  std::vector<double>().swap(values_);
}

void ErrorAccumulator::AddToHistogram(double value) {
  int e = 0;
  const double m = std::frexp(value, &e);  // value = m 2^e, m in [0.5, 1).
  if (value <= 0.0 || e < kMinExponent) {
    ++below_;
    return;
  }
  if (e > kMaxExponent) {
    ++above_;
    return;
  }
  std::vector<uint32_t>& octave = bins_[static_cast<size_t>(e - kMinExponent)];
  if (octave.empty()) octave.assign(kBinsPerOctave, 0);
  const int bin =
      std::min(kBinsPerOctave - 1, static_cast<int>((m - 0.5) * 2 * kBinsPerOctave));
  ++octave[static_cast<size_t>(bin)];
}

double ErrorAccumulator::rms() const {
  return count_ > 0 ? std::sqrt(sum_sq_ / static_cast<double>(count_)) : 0.0;
}

double ErrorAccumulator::max() const { return finite_ > 0 ? max_ : 0.0; }

int64_t ErrorAccumulator::finite_count() const { return finite_; }

double ErrorAccumulator::AtRank(int64_t k) const {
  if (finite_ == 0) return 0.0;
  k = std::clamp<int64_t>(k, 0, finite_ - 1);
  if (!spilled_) {
    // On a copy (at most kExactValues): a const query never writes the
    // object, so evaluators can be read from several threads.
    std::vector<double> v = values_;
    const auto at = v.begin() + static_cast<std::ptrdiff_t>(k);
    std::nth_element(v.begin(), at, v.end());
    return *at;
  }
  if (k == 0) return min_;  // The extremes are held exactly.
  if (k == finite_ - 1) return max_;
  int64_t seen = below_;
  if (k < seen) return min_;
  for (int o = 0; o < kOctaves; ++o) {
    const std::vector<uint32_t>& octave = bins_[static_cast<size_t>(o)];
    if (octave.empty()) continue;
    for (int b = 0; b < kBinsPerOctave; ++b) {
      seen += octave[static_cast<size_t>(b)];
      if (k >= seen) continue;
      // The bin [(0.5 + b/2048) 2^e, (0.5 + (b+1)/2048) 2^e): its midpoint.
      const double mid =
          std::ldexp(0.5 + (b + 0.5) / (2.0 * kBinsPerOctave), o + kMinExponent);
      return std::clamp(mid, min_, max_);
    }
  }
  return max_;  // In the bin above the octaves.
}

double ErrorAccumulator::Quantile(double q) const {
  if (finite_ == 0) return 0.0;
  return AtRank(static_cast<int64_t>(q * static_cast<double>(finite_ - 1) + 0.5));
}

}  // namespace feeler::evaluation
