// Internal: the wall sampling's random stream (map_metrics.cc), the numbers
// of std::mt19937_64 and of std::uniform_real_distribution<double>(0, 1) on
// it, made cheaper: the state is twisted 312 numbers at a time and tempered
// per number, and the numbers that are skipped (Discard) are twisted but not
// tempered. The wall sampling draws ~2 numbers per 2 mm of wall (2.2 M on
// pool_wall) and keeps a few thousand.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace feeler::evaluation::internal {

class RandomStream {
 public:
  /// std::mt19937_64(seed)'s state.
  explicit RandomStream(uint64_t seed) {
    state_[0] = seed;
    for (int i = 1; i < kN; ++i)
      state_[i] = 6364136223846793005ULL * (state_[i - 1] ^ (state_[i - 1] >> 62)) +
                  static_cast<uint64_t>(i);
    next_ = kN;
  }

  /// The engine's next number.
  uint64_t Next() {
    if (next_ >= kN) Twist();
    uint64_t x = state_[next_++];
    x ^= (x >> 29) & 0x5555555555555555ULL;
    x ^= (x << 17) & 0x71D67FFFEDA60000ULL;
    x ^= (x << 37) & 0xFFF7EEE000000000ULL;
    x ^= x >> 43;
    return x;
  }

  /// std::uniform_real_distribution<double>(0, 1) on the engine, as
  /// libstdc++ computes it (std::generate_canonical: one 64-bit number
  /// divided by 2⁶⁴, and the largest double below 1 for what rounds to 1).
  double Uniform01() {
    // × 2⁻⁶⁴ is the division by 2⁶⁴ exactly (a power of two: no rounding).
    const double u = ToDouble(Next()) * 0x1p-64;
    return u < 1.0 ? u : std::nextafter(1.0, 0.0);
  }

  /// static_cast<double>(x): x rounded once to the nearest double. Without a
  /// branch: for x ≥ 2⁶³ (half of the numbers, at random) the compiler's
  /// conversion takes a second path, mispredicted half of the time. The two
  /// 32-bit halves are exact doubles (the high one × 2³² too), and their sum
  /// is x rounded once, as the conversion rounds it.
  static double ToDouble(uint64_t x) {
    return static_cast<double>(static_cast<int64_t>(x >> 32)) * 0x1p32 +
           static_cast<double>(static_cast<int64_t>(x & 0xFFFFFFFFULL));
  }

  /// As `n` calls of Next (std::mt19937_64::discard).
  void Discard(uint64_t n) {
    while (n > 0) {
      if (next_ >= kN) Twist();
      const uint64_t step = std::min<uint64_t>(n, static_cast<uint64_t>(kN - next_));
      next_ += static_cast<int>(step);
      n -= step;
    }
  }

 private:
  static constexpr int kN = 312, kM = 156;
  static constexpr uint64_t kUpper = ~uint64_t{0} << 31, kLower = ~kUpper;
  static constexpr uint64_t kMatrix = 0xB5026F5AA96619E9ULL;

  static uint64_t Mix(uint64_t hi, uint64_t lo, uint64_t far) {
    const uint64_t y = (hi & kUpper) | (lo & kLower);
    return far ^ (y >> 1) ^ ((0 - (y & 1)) & kMatrix);
  }
  void Twist() {
    for (int k = 0; k < kN - kM; ++k)
      state_[k] = Mix(state_[k], state_[k + 1], state_[k + kM]);
    for (int k = kN - kM; k < kN - 1; ++k)
      state_[k] = Mix(state_[k], state_[k + 1], state_[k + kM - kN]);
    state_[kN - 1] = Mix(state_[kN - 1], state_[0], state_[kM - 1]);
    next_ = 0;
  }

  uint64_t state_[kN];
  int next_ = kN;
};

}  // namespace feeler::evaluation::internal
