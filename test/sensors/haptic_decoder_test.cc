#include "feeler/sensors/haptic_decoder.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace feeler::sensors {
namespace {

// Volts (1, −2, 0.5, 0, 0, 0); motor 1 at 3072 ticks (θ = π/2), motor 2 at 2048.
constexpr char kLoaded[] = "260000230000255000250000250000250000407230480";
// All channels 0 V, both motors at 2048.
constexpr char kZero[] = "250000250000250000250000250000250000304830480";

HapticDecoder::Options DefaultOptions(int bias_samples = 2) {
  HapticDecoder::Options o = HapticDecoder::Options::FromConfig(config::SystemConfig());
  o.bias_samples = bias_samples;
  return o;
}

std::vector<HapticSample> Drain(HapticDecoder* d) {
  std::vector<HapticSample> out;
  HapticSample s;
  while (d->Pop(&s)) out.push_back(s);
  return out;
}

TEST(HapticDecoder, WrenchMatchesHandComputedCalibration) {
  HapticDecoder d(DefaultOptions());
  RawHapticFrame f;
  ASSERT_EQ(ParseHapticFrame(kLoaded, FrameLimits(), &f), FrameError::kNone);
  const Wrench w = d.RawWrench(f);
  // C · (1, −2, 0.5, 0, 0, 0) by hand from SYSTEM.md §4:
  //   Fx = −0.1·1                      = −0.1
  //   Fy = −3.7·(−2) − 0.2·0.5         =  7.3
  //   Fz = 5.667·1 + 6·0.5             =  8.667
  //   Mx = 0.073·0.5                   =  0.0365
  //   My = −0.080·1 + 0.0436·0.5       = −0.0582
  //   Mz = −0.04367·(−2)               =  0.08734
  const double tol = 1e-12;
  EXPECT_NEAR(w[0], -0.1, tol);
  EXPECT_NEAR(w[1], 7.3, tol);
  EXPECT_NEAR(w[2], 8.667, tol);
  EXPECT_NEAR(w[3], 0.0365, tol);
  EXPECT_NEAR(w[4], -0.0582, tol);
  EXPECT_NEAR(w[5], 0.08734, tol);
}

TEST(HapticDecoder, MountingRotatesForceAndMomentIntoA) {
  HapticDecoder::Options o = DefaultOptions();
  // Sensor mounted upside down about x_A: y and z flip.
  o.mounting = Eigen::Vector3d(1, -1, -1).asDiagonal();
  HapticDecoder d(o);
  RawHapticFrame f;
  ASSERT_EQ(ParseHapticFrame(kLoaded, FrameLimits(), &f), FrameError::kNone);
  const Wrench w = d.RawWrench(f);
  EXPECT_NEAR(w[1], -7.3, 1e-12);
  EXPECT_NEAR(w[2], -8.667, 1e-12);
  EXPECT_NEAR(w[5], -0.08734, 1e-12);
}

TEST(HapticDecoder, ZeroesWithMeanOfFirstFramesAndHoldsThemUntilKnown) {
  HapticDecoder d(DefaultOptions(2));
  EXPECT_EQ(d.Push(1, kZero), FrameError::kNone);
  EXPECT_TRUE(Drain(&d).empty());  // Zero not known yet.
  EXPECT_EQ(d.Push(2, kLoaded), FrameError::kNone);
  const std::vector<HapticSample> first = Drain(&d);
  ASSERT_EQ(first.size(), 2u);
  // Bias = (0 + w_loaded)/2, so the frames come out at ∓w_loaded/2.
  EXPECT_EQ(first[0].stamp_ns, 1);
  EXPECT_NEAR(first[0].gamma(), -0.08734 / 2, 1e-12);
  EXPECT_NEAR(first[1].gamma(), 0.08734 / 2, 1e-12);
  EXPECT_NEAR(first[1].theta1, M_PI / 2, 1e-12);
  EXPECT_NEAR(first[1].theta2, 0.0, 1e-12);
  EXPECT_EQ(d.Push(3, kLoaded), FrameError::kNone);
  const std::vector<HapticSample> next = Drain(&d);
  ASSERT_EQ(next.size(), 1u);  // Released at once now.
  EXPECT_NEAR(next[0].wrench_A[1], 7.3 / 2, 1e-12);
  std::string error;
  EXPECT_TRUE(d.Finish(&error));
  EXPECT_EQ(d.stats().decoded, 3);
}

TEST(HapticDecoder, InvalidFramesDoNotCountTowardsTheZero) {
  HapticDecoder d(DefaultOptions(2));
  EXPECT_EQ(d.Push(1, kZero), FrameError::kNone);
  EXPECT_EQ(d.Push(2, "garbage"), FrameError::kLength);
  EXPECT_TRUE(Drain(&d).empty());
  EXPECT_EQ(d.Push(3, kZero), FrameError::kNone);
  EXPECT_EQ(Drain(&d).size(), 2u);
  EXPECT_EQ(d.stats().rejected, 1);
  EXPECT_EQ(d.stats().by_error[static_cast<int>(FrameError::kLength)], 1);
}

TEST(HapticDecoder, FinishFailsWithFewerValidFramesThanBiasSamples) {
  HapticDecoder d(DefaultOptions(50));
  for (int i = 0; i < 49; ++i) d.Push(i + 1, kZero);
  std::string error;
  EXPECT_FALSE(d.Finish(&error));
  EXPECT_EQ(error,
            "only 49 valid haptic frames, 50 are needed to zero the wrench "
            "(decoder.bias_samples)");
  EXPECT_TRUE(Drain(&d).empty());
}

TEST(HapticDecoder, ResetKeepsTheZeroByDefault) {
  HapticDecoder d(DefaultOptions(2));
  d.Push(1, kZero);
  d.Push(2, kZero);
  Drain(&d);
  std::string reset(kLoaded);
  reset[44] = '1';
  EXPECT_EQ(d.Push(3, reset), FrameError::kNone);
  const std::vector<HapticSample> out = Drain(&d);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_TRUE(out[0].reset);
  EXPECT_NEAR(out[0].gamma(), 0.08734, 1e-12);  // Same zero as before.
  EXPECT_EQ(d.stats().resets, 1);
  EXPECT_EQ(d.stats().rezeroes, 0);
}

TEST(HapticDecoder, ResetRezeroesWhenConfigured) {
  HapticDecoder::Options o = DefaultOptions(2);
  o.rezero_on_reset = true;
  HapticDecoder d(o);
  d.Push(1, kZero);
  d.Push(2, kZero);
  EXPECT_EQ(Drain(&d).size(), 2u);
  std::string reset(kLoaded);
  reset[44] = '1';
  d.Push(3, reset);
  EXPECT_TRUE(Drain(&d).empty());  // Held for the new zero.
  d.Push(4, kLoaded);
  const std::vector<HapticSample> out = Drain(&d);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_NEAR(out[0].gamma(), 0.0, 1e-12);  // New zero = the loaded offset.
  EXPECT_NEAR(out[1].gamma(), 0.0, 1e-12);
  EXPECT_EQ(d.stats().rezeroes, 1);
}

TEST(HapticDecoder, ResetAtEndReleasesHeldFramesWithOldZero) {
  HapticDecoder::Options o = DefaultOptions(2);
  o.rezero_on_reset = true;
  HapticDecoder d(o);
  d.Push(1, kZero);
  d.Push(2, kZero);
  Drain(&d);
  std::string reset(kLoaded);
  reset[44] = '1';
  d.Push(3, reset);
  std::string error;
  EXPECT_TRUE(d.Finish(&error));
  const std::vector<HapticSample> out = Drain(&d);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_NEAR(out[0].gamma(), 0.08734, 1e-12);
}

// Each released frame says which zero it formed (HapticSample::zero_window):
// the first bias_samples valid frames the first, the rezero window after a
// reset the second, every other frame none; a window cut short by the end of
// the log (released with the old zero) forms none.
TEST(HapticDecoder, SamplesNameTheZeroWindowTheyFormed) {
  HapticDecoder::Options o = DefaultOptions(2);
  o.rezero_on_reset = true;
  HapticDecoder d(o);
  std::string reset(kLoaded);
  reset[44] = '1';
  // The last reset starts a rezero that the log's end cuts short.
  const std::string frames[] = {kZero, kZero, kZero, reset, kLoaded, kLoaded, reset};
  std::vector<HapticSample> out;
  int64_t stamp = 0;
  for (const std::string& f : frames) {
    EXPECT_EQ(d.Push(++stamp, f), FrameError::kNone);
    for (const HapticSample& s : Drain(&d)) out.push_back(s);
  }
  std::string error;
  EXPECT_TRUE(d.Finish(&error));
  for (const HapticSample& s : Drain(&d)) out.push_back(s);
  ASSERT_EQ(out.size(), 7u);
  const int expected[] = {1, 1, 0, 2, 2, 0, 0};
  for (size_t k = 0; k < out.size(); ++k)
    EXPECT_EQ(out[k].zero_window, expected[k]) << "frame " << k;
}

TEST(HapticDecoder, FirstOrderFilterFollowsExactExponential) {
  HapticDecoder::Options o = DefaultOptions(1);
  o.filter = true;
  o.cutoff_hz = 5.0;
  HapticDecoder d(o);
  d.Push(0, kZero);  // Zero and filter start at 0.
  Drain(&d);
  const int64_t dt_ns = 13'000'000;  // 13 ms, one 77 Hz frame.
  d.Push(dt_ns, kLoaded);
  std::vector<HapticSample> out = Drain(&d);
  ASSERT_EQ(out.size(), 1u);
  const double alpha = 1.0 - std::exp(-2 * M_PI * 5.0 * 0.013);
  EXPECT_NEAR(out[0].gamma(), alpha * 0.08734, 1e-12);
  // A long gap lets the output reach the input.
  d.Push(dt_ns + 10'000'000'000, kLoaded);
  out = Drain(&d);
  EXPECT_NEAR(out[0].gamma(), 0.08734, 1e-9);
}

TEST(HapticDecoder, OptionsRejectNonRotationMounting) {
  HapticDecoder::Options o = DefaultOptions();
  o.mounting = Eigen::Matrix3d::Zero();
  std::string error;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("mounting"), std::string::npos);
}

}  // namespace
}  // namespace feeler::sensors
