#include "feeler/ident/resample.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace feeler::ident {
namespace {

// Haptic-like stamps: mean 1/77 s, each interval uniform in ±30 % of it.
std::vector<int64_t> JitteredStamps(size_t n, uint64_t seed,
                                    int64_t t0_ns = 1'000'000'000) {
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<double> jitter(0.7, 1.3);
  std::vector<int64_t> s(n);
  double t = static_cast<double>(t0_ns);
  for (size_t k = 0; k < n; ++k) {
    s[k] = static_cast<int64_t>(std::llround(t));
    t += 1e9 / 77.0 * jitter(gen);
  }
  return s;
}

TEST(Resample, JitteredStreamIsPutOnTheMeanRateGrid) {
  const auto stamps = JitteredStamps(3000, 1);
  const double f = 1.0;  // Hz
  std::vector<double> x(stamps.size()), y(stamps.size());
  for (size_t k = 0; k < stamps.size(); ++k) {
    const double t = 1e-9 * (stamps[k] - stamps[0]);
    x[k] = std::sin(2 * M_PI * f * t);
    y[k] = 3.0 * t;  // a ramp is reproduced exactly by linear interpolation
  }
  UniformSignal out;
  std::string error;
  ASSERT_TRUE(ResampleUniform(stamps, {&x, &y}, ResampleOptions(), &out, &error))
      << error;
  EXPECT_TRUE(out.gaps.empty());
  ASSERT_EQ(out.size(), 3000u);
  // The rate is the mean over the record, exactly (N − 1)/span ...
  EXPECT_NEAR(out.rate_hz, 2999.0 / (1e-9 * (stamps.back() - stamps.front())), 1e-9);
  // ... which for 2999 intervals of mean 1/77 s and sd 0.173/77 s is within
  // 3 sd = 3·0.173/√2999 ≈ 1 % of 77 Hz.
  EXPECT_NEAR(out.rate_hz, 77.0, 0.77);
  EXPECT_EQ(out.start_stamp_ns, stamps[0]);
  EXPECT_GT(out.interval_std_s, 0.1 / 77.0);  // the jitter is seen (≈ 0.17/77 s)
  // Error of linear interpolation ≤ max|x''|·h²/8 with h ≤ 1.3/77 s:
  // (2π)²·(1.3/77)²/8 = 1.4e-3.
  double max_err = 0.0;
  for (size_t k = 0; k < out.size(); ++k) {
    const double t = k * out.sample_time_s;
    max_err =
        std::max(max_err, std::abs(out.channels[0][k] - std::sin(2 * M_PI * f * t)));
    EXPECT_NEAR(out.channels[1][k], 3.0 * t, 1e-9);
  }
  EXPECT_LT(max_err, 1.5e-3);
  EXPECT_GT(max_err, 1e-5);  // it is an interpolation, not the exact signal
  EXPECT_NEAR(out.trustworthy_max_hz, 0.4 * out.rate_hz, 1e-12);
}

TEST(Resample, GapsAreReportedAndTheLongestSegmentIsKept) {
  auto stamps = JitteredStamps(2000, 2);
  // A 0.5 s hole after frame 500 and a 2 s hole after frame 1500.
  for (size_t k = 501; k < stamps.size(); ++k) stamps[k] += 500'000'000;
  for (size_t k = 1501; k < stamps.size(); ++k) stamps[k] += 2'000'000'000;
  std::vector<double> x(stamps.size());
  for (size_t k = 0; k < x.size(); ++k) x[k] = static_cast<double>(k);
  UniformSignal out;
  std::string error;
  ASSERT_TRUE(ResampleUniform(stamps, {&x}, ResampleOptions(), &out, &error)) << error;
  ASSERT_EQ(out.gaps.size(), 2u);
  EXPECT_EQ(out.gaps[0].index, 500u);
  EXPECT_EQ(out.gaps[1].index, 1500u);
  EXPECT_NEAR(out.gaps[1].duration_s(), 2.0 + 1.0 / 77.0, 0.3 / 77.0);
  EXPECT_EQ(out.first_input_index, 501u);  // frames 501..1500 are the longest run
  EXPECT_EQ(out.last_input_index, 1500u);
  EXPECT_EQ(out.size(), 1000u);
  EXPECT_DOUBLE_EQ(out.channels[0].front(), 501.0);
  EXPECT_NEAR(out.channels[0].back(), 1500.0, 1e-9);
}

TEST(Resample, BadStreamsAreRefusedWithAMessage) {
  std::string error;
  UniformSignal out;
  auto stamps = JitteredStamps(100, 3);
  std::vector<double> x(100, 1.0), short_x(99, 1.0);
  EXPECT_FALSE(ResampleUniform(stamps, {&short_x}, ResampleOptions(), &out, &error));
  EXPECT_NE(error.find("99 values for 100 stamps"), std::string::npos) << error;
  auto bad = stamps;
  bad[40] = bad[39];
  EXPECT_FALSE(ResampleUniform(bad, {&x}, ResampleOptions(), &out, &error));
  EXPECT_NE(error.find("not strictly increasing at sample 40"), std::string::npos)
      << error;
  // Gaps every 20 frames: no segment reaches min_samples = 32.
  auto holey = stamps;
  for (size_t k = 0; k < holey.size(); ++k)
    holey[k] += static_cast<int64_t>(k / 20) * 1'000'000'000;
  EXPECT_FALSE(ResampleUniform(holey, {&x}, ResampleOptions(), &out, &error));
  EXPECT_NE(error.find("longest gap-free segment has 20 samples"), std::string::npos)
      << error;
  EXPECT_EQ(out.gaps.size(), 4u);  // reported even on failure
  x[3] = NAN;
  EXPECT_FALSE(ResampleUniform(stamps, {&x}, ResampleOptions(), &out, &error));
  EXPECT_NE(error.find("not finite at sample 3"), std::string::npos) << error;
}

TEST(Resample, InterpolateAtHoldsOrInterpolates) {
  const std::vector<int64_t> s = {0, 10, 20};
  const std::vector<double> v = {0.0, 1.0, 3.0};
  const std::vector<int64_t> q = {-5, 0, 5, 10, 15, 25};
  EXPECT_EQ(InterpolateAt(s, v, q, Interpolation::kZeroOrderHold),
            (std::vector<double>{0.0, 0.0, 0.0, 1.0, 1.0, 3.0}));
  EXPECT_EQ(InterpolateAt(s, v, q, Interpolation::kLinear),
            (std::vector<double>{0.0, 0.0, 0.5, 1.0, 2.0, 3.0}));
  EXPECT_TRUE(InterpolateAt({}, {}, q, Interpolation::kLinear).empty());
}

}  // namespace
}  // namespace feeler::ident
