// Stamp differences beyond the int64 range (UBSan reports `a - b` there).
#include "feeler/common/stamp.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "feeler/sensors/haptic_decoder.h"

namespace feeler::common {
namespace {

constexpr int64_t kMin = std::numeric_limits<int64_t>::min();
constexpr int64_t kMax = std::numeric_limits<int64_t>::max();

TEST(StampDiff, IsExactInRangeAndFiniteBeyondIt) {
  // The difference is exact in int64; its conversion to seconds rounds once.
  EXPECT_DOUBLE_EQ(StampDiffSeconds(1'700'000'000'013'000'001, 1'700'000'000'000'000'000),
                   0.013000001);
  EXPECT_EQ(StampSubSaturated(5, -7), 12);
  // kMax − kMin = 2^64 − 1 ns ≈ 1.8447e10 s; 1 s of tolerance is far below
  // the long double's resolution there (2^-64 relative ≈ 1e-9 s).
  EXPECT_NEAR(StampDiffSeconds(kMax, kMin), 18446744073.709551615, 1.0);
  EXPECT_NEAR(StampDiffSeconds(kMin, kMax), -18446744073.709551615, 1.0);
  EXPECT_EQ(StampSubSaturated(kMax, -1), kMax);
  EXPECT_EQ(StampSubSaturated(kMin, 1), kMin);
}

TEST(StampDiff, FilteredDecoderStaysFiniteAcrossAStampSpanBeyondInt64) {
  sensors::HapticDecoder::Options o =
      sensors::HapticDecoder::Options::FromConfig(config::SystemConfig());
  o.bias_samples = 1;
  o.filter = true;
  o.cutoff_hz = 5.0;
  sensors::HapticDecoder d(o);
  d.Push(kMin + 1, "250000250000250000250000250000250000304830480");
  d.Push(kMax, "260000230000255000250000250000250000407230480");
  sensors::HapticSample s;
  int n = 0;
  while (d.Pop(&s)) {
    ++n;
    for (int i = 0; i < 6; ++i) EXPECT_TRUE(std::isfinite(s.wrench_A[i]));
  }
  EXPECT_EQ(n, 2);
  // The gap is ≈ 585 years: the filter has reached its input (Mz 0.08734 N·m).
  EXPECT_NEAR(s.gamma(), 0.08734, 1e-9);
}

}  // namespace
}  // namespace feeler::common
