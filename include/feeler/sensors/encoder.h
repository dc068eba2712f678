// Motor encoder ticks ↔ angle (SYSTEM.md §2): θ = (ticks − zero_ticks)·2π/ticks_per_rev,
// wrapped to (−π, π].
#pragma once

#include <cmath>

namespace feeler::sensors {

/// Wraps an angle to (−π, π].
inline double WrapAngle(double a) {
  constexpr double kPi = 3.14159265358979323846;
  a = std::remainder(a, 2.0 * kPi);  // [−π, π]
  return a <= -kPi ? a + 2.0 * kPi : a;
}

inline double TicksToAngle(int ticks, int zero_ticks, int ticks_per_rev = 4096) {
  constexpr double kTwoPi = 6.28318530717958647692;
  return WrapAngle((ticks - zero_ticks) * (kTwoPi / ticks_per_rev));
}

/// The nearest tick for angle `theta` (the encoder's quantisation), not wrapped:
/// the caller clamps to the valid range.
inline int AngleToTicks(double theta, int zero_ticks, int ticks_per_rev = 4096) {
  constexpr double kTwoPi = 6.28318530717958647692;
  return zero_ticks + static_cast<int>(std::lround(theta * ticks_per_rev / kTwoPi));
}

/// The encoder's quantisation of `theta`: the angle of its nearest tick, in
/// (−π, π] (within half a tick, π/ticks_per_rev, of the wrapped angle).
/// Non-finite angles are returned unchanged.
inline double QuantizeAngle(double theta, int zero_ticks, int ticks_per_rev = 4096) {
  if (!std::isfinite(theta)) return theta;
  return TicksToAngle(AngleToTicks(WrapAngle(theta), zero_ticks, ticks_per_rev),
                      zero_ticks, ticks_per_rev);
}

}  // namespace feeler::sensors
