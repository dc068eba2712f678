// Differences of int64 nanosecond stamps without signed overflow: a log's
// stamps may span more than 2^63 ns (a corrupted or hostile stamp), and a
// plain `a - b` is then undefined behaviour.
#pragma once

#include <cstdint>
#include <limits>

namespace feeler::common {

/// a − b in seconds; exact to the nanosecond while a − b fits int64, else
/// computed in long double (the difference is then beyond 292 years).
inline double StampDiffSeconds(int64_t a_ns, int64_t b_ns) {
  int64_t d_ns = 0;
  if (!__builtin_sub_overflow(a_ns, b_ns, &d_ns)) return static_cast<double>(d_ns) * 1e-9;
  return static_cast<double>(
      (static_cast<long double>(a_ns) - static_cast<long double>(b_ns)) * 1e-9L);
}

/// a − b in nanoseconds, saturated at the int64 limits.
inline int64_t StampSubSaturated(int64_t a_ns, int64_t b_ns) {
  int64_t d_ns = 0;
  if (!__builtin_sub_overflow(a_ns, b_ns, &d_ns)) return d_ns;
  return b_ns < 0 ? std::numeric_limits<int64_t>::max()
                  : std::numeric_limits<int64_t>::min();
}

}  // namespace feeler::common
