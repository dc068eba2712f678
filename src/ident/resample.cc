#include "feeler/ident/resample.h"

#include <algorithm>
#include <cmath>

#include "feeler/common/error.h"

namespace feeler::ident {

bool ResampleOptions::IsValid(std::string* error) const {
  if (!(gap_factor > 1.0) || !std::isfinite(gap_factor))
    return common::Fail(error, "ResampleOptions: gap_factor must be > 1");
  if (min_samples < 2)
    return common::Fail(error, "ResampleOptions: min_samples must be >= 2");
  if (!(trustworthy_fraction > 0.0 && trustworthy_fraction <= 0.5))
    return common::Fail(error,
                        "ResampleOptions: trustworthy_fraction must be in (0, 0.5]");
  return true;
}

int64_t UniformSignal::stamp_ns(size_t k) const {
  return start_stamp_ns + static_cast<int64_t>(std::llround(k * sample_time_s * 1e9));
}

bool ResampleUniform(const std::vector<int64_t>& stamp_ns,
                     const std::vector<const std::vector<double>*>& channels,
                     const ResampleOptions& options, UniformSignal* out,
                     std::string* error) {
  *out = UniformSignal();
  if (!options.IsValid(error)) return false;
  const std::string p = "ResampleUniform: ";
  if (channels.empty()) return common::Fail(error, p + "no channels");
  const size_t n = stamp_ns.size();
  for (size_t c = 0; c < channels.size(); ++c) {
    if (channels[c] == nullptr || channels[c]->size() != n)
      return common::Fail(error,
                          p + "channel " + std::to_string(c) + " has " +
                              std::to_string(channels[c] ? channels[c]->size() : 0) +
                              " values for " + std::to_string(n) + " stamps");
    for (size_t k = 0; k < n; ++k)
      if (!std::isfinite((*channels[c])[k]))
        return common::Fail(error, p + "channel " + std::to_string(c) +
                                       " is not finite at sample " + std::to_string(k));
  }
  if (n < options.min_samples)
    return common::Fail(error, p + "only " + std::to_string(n) +
                                   " samples, need at least " +
                                   std::to_string(options.min_samples));
  std::vector<double> dt(n - 1);
  for (size_t k = 0; k + 1 < n; ++k) {
    if (stamp_ns[k + 1] <= stamp_ns[k])
      return common::Fail(
          error, p + "stamps not strictly increasing at sample " + std::to_string(k + 1));
    dt[k] = 1e-9 * static_cast<double>(stamp_ns[k + 1] - stamp_ns[k]);
  }
  std::vector<double> sorted = dt;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double median = sorted[sorted.size() / 2];
  out->median_interval_s = median;

  // Gaps, and the longest (in time) segment between them.
  size_t seg_begin = 0, best_begin = 0, best_end = 0;
  double best_len = -1.0;
  auto close_segment = [&](size_t end) {
    const double len = 1e-9 * static_cast<double>(stamp_ns[end] - stamp_ns[seg_begin]);
    if (len > best_len) {
      best_len = len;
      best_begin = seg_begin;
      best_end = end;
    }
  };
  for (size_t k = 0; k + 1 < n; ++k) {
    if (dt[k] > options.gap_factor * median) {
      out->gaps.push_back({k, stamp_ns[k], stamp_ns[k + 1]});
      close_segment(k);
      seg_begin = k + 1;
    }
  }
  close_segment(n - 1);
  const size_t m = best_end - best_begin + 1;
  if (m < options.min_samples)
    return common::Fail(
        error, p + "the longest gap-free segment has " + std::to_string(m) +
                   " samples (" + std::to_string(out->gaps.size()) +
                   " gaps), need at least " + std::to_string(options.min_samples));

  const double span_s =
      1e-9 * static_cast<double>(stamp_ns[best_end] - stamp_ns[best_begin]);
  out->first_input_index = best_begin;
  out->last_input_index = best_end;
  out->start_stamp_ns = stamp_ns[best_begin];
  out->sample_time_s = span_s / static_cast<double>(m - 1);
  out->rate_hz = 1.0 / out->sample_time_s;
  out->trustworthy_max_hz = options.trustworthy_fraction * out->rate_hz;
  double mean = span_s / static_cast<double>(m - 1), var = 0.0;
  for (size_t k = best_begin; k < best_end; ++k) var += (dt[k] - mean) * (dt[k] - mean);
  out->interval_std_s = m > 2 ? std::sqrt(var / static_cast<double>(m - 2)) : 0.0;

  // Grid k at t0 + k·Ts (relative times in double s from the segment start:
  // ns resolution is kept for logs of up to ~100 days).
  out->channels.assign(channels.size(), std::vector<double>(m));
  size_t j = best_begin;  // input interval [j, j+1] holding the grid point
  for (size_t k = 0; k < m; ++k) {
    const double t = k * out->sample_time_s;
    while (j + 1 < best_end &&
           1e-9 * static_cast<double>(stamp_ns[j + 1] - stamp_ns[best_begin]) <= t)
      ++j;
    const double t0 = 1e-9 * static_cast<double>(stamp_ns[j] - stamp_ns[best_begin]);
    const double t1 = 1e-9 * static_cast<double>(stamp_ns[j + 1] - stamp_ns[best_begin]);
    const double w = std::clamp((t - t0) / (t1 - t0), 0.0, 1.0);
    for (size_t c = 0; c < channels.size(); ++c) {
      const auto& v = *channels[c];
      out->channels[c][k] = (1.0 - w) * v[j] + w * v[j + 1];
    }
  }
  return true;
}

std::vector<double> InterpolateAt(const std::vector<int64_t>& stamp_ns,
                                  const std::vector<double>& value,
                                  const std::vector<int64_t>& query_stamp_ns,
                                  Interpolation method) {
  if (stamp_ns.empty() || stamp_ns.size() != value.size()) return {};
  std::vector<double> out(query_stamp_ns.size());
  for (size_t q = 0; q < query_stamp_ns.size(); ++q) {
    const int64_t t = query_stamp_ns[q];
    auto it = std::upper_bound(stamp_ns.begin(), stamp_ns.end(), t);
    if (it == stamp_ns.begin()) {
      out[q] = value.front();
      continue;
    }
    const size_t i = static_cast<size_t>(it - stamp_ns.begin()) - 1;  // stamp[i] <= t
    if (method == Interpolation::kZeroOrderHold || i + 1 == stamp_ns.size()) {
      out[q] = value[i];
      continue;
    }
    const double w = static_cast<double>(t - stamp_ns[i]) /
                     static_cast<double>(stamp_ns[i + 1] - stamp_ns[i]);
    out[q] = (1.0 - w) * value[i] + w * value[i + 1];
  }
  return out;
}

}  // namespace feeler::ident
