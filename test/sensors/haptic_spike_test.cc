// The decoder's spike gate (haptic_decoder.h): a single-frame excursion that
// returns is dropped and counted; a step (a tap's onset) is kept.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "feeler/sensors/haptic_decoder.h"

namespace feeler::sensors {
namespace {

// All channels 0 V, both motors at 2048.
constexpr char kZero[] = "250000250000250000250000250000250000304830480";
// Channel 2 at −2 V: Fy = 7.4 N, Mz = 0.087 N·m (more than decoder.spike_fraction of the
// ±20 N and ±1 N·m ranges), within the ADC range.
constexpr char kSpike[] = "250000230000250000250000250000250000304830480";
// 0.02 V from kSpike: 0.074 N, 0.87 mN·m apart (below 5 % of the range).
constexpr char kNearSpike[] = "250000230200250000250000250000250000304830480";

HapticDecoder::Options GateOptions() {
  HapticDecoder::Options o = HapticDecoder::Options::FromConfig(config::SystemConfig());
  o.bias_samples = 2;
  const config::SystemConfig c;
  o.spike_threshold = c.decoder.spike_fraction * c.sensors.ft.range;
  return o;
}

std::vector<HapticSample> RunFrames(HapticDecoder* d,
                                    const std::vector<const char*>& frames) {
  std::vector<HapticSample> out;
  HapticSample s;
  int64_t t = 0;
  for (const char* f : frames) {
    EXPECT_EQ(d->Push(t += 13'000'000, f), FrameError::kNone);
    while (d->Pop(&s)) out.push_back(s);
  }
  std::string error;
  EXPECT_TRUE(d->Finish(&error)) << error;
  while (d->Pop(&s)) out.push_back(s);
  return out;
}

TEST(HapticSpikeGate, DropsASingleFrameExcursionThatReturns) {
  HapticDecoder d(GateOptions());
  const auto out = RunFrames(&d, {kZero, kZero, kZero, kSpike, kZero, kZero});
  EXPECT_EQ(d.stats().spikes, 1);
  ASSERT_EQ(out.size(), 5u);
  for (const HapticSample& s : out) EXPECT_NEAR(s.wrench_A.norm(), 0.0, 1e-12);
  EXPECT_EQ(out[3].stamp_ns, 5 * 13'000'000);  // The spike's frame (4th) is gone.
}

TEST(HapticSpikeGate, KeepsAStepAndSmallExcursions) {
  HapticDecoder d(GateOptions());
  // A step up that stays (a tap's onset), then a small one-frame wiggle.
  const auto out =
      RunFrames(&d, {kZero, kZero, kSpike, kSpike, kSpike, kNearSpike, kSpike});
  EXPECT_EQ(d.stats().spikes, 0);
  EXPECT_EQ(out.size(), 7u);
}

TEST(HapticSpikeGate, FramesWithTheResetFlagAreNotJudged) {
  HapticDecoder d(GateOptions());
  std::string reset = kSpike;
  reset.back() = '1';
  const auto out = RunFrames(&d, {kZero, kZero, kZero, reset.c_str(), kZero});
  EXPECT_EQ(d.stats().spikes, 0);
  EXPECT_EQ(d.stats().resets, 1);
  EXPECT_EQ(out.size(), 5u);
}

TEST(HapticSpikeGate, ZeroThresholdTurnsTheGateOff) {
  HapticDecoder::Options o = GateOptions();
  o.spike_threshold.setZero();
  HapticDecoder d(o);
  const auto out = RunFrames(&d, {kZero, kZero, kZero, kSpike, kZero});
  EXPECT_EQ(d.stats().spikes, 0);
  EXPECT_EQ(out.size(), 5u);
}

}  // namespace
}  // namespace feeler::sensors
