#include "feeler/sensors/haptic_frame.h"

#include <gtest/gtest.h>

#include "feeler/sensors/encoder.h"

namespace feeler::sensors {
namespace {

// CH1 = 1 V, CH2 = −2 V, CH3 = 0.5 V, CH4..6 = 0 V; both motors at 2048 ticks.
constexpr char kFrame[] = "260000230000255000250000250000250000304830480";

TEST(HapticFrame, ParsesFieldsToVoltsAndTicks) {
  RawHapticFrame f;
  ASSERT_EQ(ParseHapticFrame(kFrame, FrameLimits(), &f), FrameError::kNone);
  EXPECT_DOUBLE_EQ(f.volts(0), 1.0);
  EXPECT_DOUBLE_EQ(f.volts(1), -2.0);
  EXPECT_DOUBLE_EQ(f.volts(2), 0.5);
  EXPECT_DOUBLE_EQ(f.volts(5), 0.0);
  EXPECT_EQ(f.ticks1, 2048);
  EXPECT_EQ(f.ticks2, 2048);
  EXPECT_FALSE(f.reset);
}

TEST(HapticFrame, AcceptsTrailingCarriageReturn) {
  RawHapticFrame f;
  EXPECT_EQ(ParseHapticFrame(std::string(kFrame) + "\r", FrameLimits(), &f),
            FrameError::kNone);
}

TEST(HapticFrame, RejectsWrongLength) {
  RawHapticFrame f;
  int bad = -1;
  std::string s(kFrame);
  EXPECT_EQ(ParseHapticFrame(s.substr(0, 44), FrameLimits(), &f, &bad),
            FrameError::kLength);
  EXPECT_EQ(bad, 44);
  EXPECT_EQ(ParseHapticFrame(s + "0", FrameLimits(), &f), FrameError::kLength);
  EXPECT_EQ(ParseHapticFrame("", FrameLimits(), &f), FrameError::kLength);
  EXPECT_EQ(DescribeFrameError(s.substr(0, 44), FrameLimits(), FrameError::kLength, 44),
            "frame has 44 characters, expected 45");
}

TEST(HapticFrame, RejectsNonDigitAnywhere) {
  RawHapticFrame f;
  for (int i : {0, 17, 35, 36, 43}) {
    std::string s(kFrame);
    s[i] = 'x';
    int bad = -1;
    EXPECT_EQ(ParseHapticFrame(s, FrameLimits(), &f, &bad), FrameError::kNonDigit) << i;
    EXPECT_EQ(bad, i);
  }
  std::string s(kFrame);
  s[10] = '\0';
  int bad = -1;
  EXPECT_EQ(ParseHapticFrame(s, FrameLimits(), &f, &bad), FrameError::kNonDigit);
  EXPECT_EQ(DescribeFrameError(s, FrameLimits(), FrameError::kNonDigit, bad),
            "character 10 is byte 0x0, expected a digit");
  s = kFrame;
  s[44] = '-';
  EXPECT_EQ(ParseHapticFrame(s, FrameLimits(), &f), FrameError::kNonDigit);
}

TEST(HapticFrame, RejectsResetFlagOtherThanZeroOrOne) {
  RawHapticFrame f;
  std::string s(kFrame);
  s[44] = '2';
  EXPECT_EQ(ParseHapticFrame(s, FrameLimits(), &f), FrameError::kResetFlag);
  s[44] = '1';
  ASSERT_EQ(ParseHapticFrame(s, FrameLimits(), &f), FrameError::kNone);
  EXPECT_TRUE(f.reset);
}

TEST(HapticFrame, RejectsChannelOutsideAdcRange) {
  RawHapticFrame f;
  int bad = -1;
  std::string s(kFrame);
  s.replace(12, 6, "371000");  // CH3 = 12.1 V > 10.24 V.
  EXPECT_EQ(ParseHapticFrame(s, FrameLimits(), &f, &bad), FrameError::kChannelRange);
  EXPECT_EQ(bad, 2);
  EXPECT_EQ(DescribeFrameError(s, FrameLimits(), FrameError::kChannelRange, bad),
            "CH3 = 12.1 V is outside +-10.24 V");
  s = kFrame;
  s.replace(0, 6, "147600");  // CH1 = −10.24 V: on the limit, accepted.
  EXPECT_EQ(ParseHapticFrame(s, FrameLimits(), &f), FrameError::kNone);
  s.replace(0, 6, "147599");
  EXPECT_EQ(ParseHapticFrame(s, FrameLimits(), &f), FrameError::kChannelRange);
}

TEST(HapticFrame, RejectsTicksOutsideRange) {
  RawHapticFrame f;
  int bad = -1;
  std::string s(kFrame);
  s.replace(36, 4, "5096");  // 4096 ticks > 4095.
  EXPECT_EQ(ParseHapticFrame(s, FrameLimits(), &f, &bad), FrameError::kTicksRange);
  EXPECT_EQ(bad, 1);
  s = kFrame;
  s.replace(40, 4, "0999");  // −1 tick on motor 2.
  EXPECT_EQ(ParseHapticFrame(s, FrameLimits(), &f, &bad), FrameError::kTicksRange);
  EXPECT_EQ(bad, 2);
}

TEST(HapticFrame, EncodeRoundTripsWithinQuantisation) {
  const std::array<double, 6> volts{1.23456, -2.5, 0.00004, 9.99994, -10.0, 0.0};
  const std::string s = EncodeHapticFrame(volts, 1234, 3000, true, FrameLimits());
  ASSERT_EQ(s.size(), 45u);
  RawHapticFrame f;
  ASSERT_EQ(ParseHapticFrame(s, FrameLimits(), &f), FrameError::kNone);
  for (int c = 0; c < 6; ++c) EXPECT_NEAR(f.volts(c), volts[c], 0.5e-4 + 1e-12) << c;
  EXPECT_EQ(f.ticks1, 1234);
  EXPECT_EQ(f.ticks2, 3000);
  EXPECT_TRUE(f.reset);
}

TEST(HapticFrame, EncodeSaturatesAtTheAdcRange) {
  const std::array<double, 6> volts{50.0, -50.0, NAN, 0, 0, 0};
  const std::string s = EncodeHapticFrame(volts, 9000, -5, false, FrameLimits());
  RawHapticFrame f;
  ASSERT_EQ(ParseHapticFrame(s, FrameLimits(), &f), FrameError::kNone);
  EXPECT_NEAR(f.volts(0), 10.24, 1e-12);
  EXPECT_NEAR(f.volts(1), -10.24, 1e-12);
  EXPECT_DOUBLE_EQ(f.volts(2), 0.0);
  EXPECT_EQ(f.ticks1, 4095);
  EXPECT_EQ(f.ticks2, 0);
}

TEST(Encoder, TicksToAngleUsesZeroTicksAndWraps) {
  EXPECT_DOUBLE_EQ(TicksToAngle(2048, 2048), 0.0);
  EXPECT_NEAR(TicksToAngle(3072, 2048), M_PI / 2, 1e-15);
  EXPECT_NEAR(TicksToAngle(1024, 2048), -M_PI / 2, 1e-15);
  // Half a turn away is +π, never −π: the interval is (−π, π].
  EXPECT_NEAR(TicksToAngle(0, 2048), M_PI, 1e-15);
  EXPECT_NEAR(TicksToAngle(4096, 2048), M_PI, 1e-15);
  EXPECT_NEAR(TicksToAngle(4095, 2048), M_PI - 2 * M_PI / 4096, 1e-12);
  EXPECT_NEAR(TicksToAngle(100, 0), 100 * 2 * M_PI / 4096, 1e-15);
  EXPECT_EQ(AngleToTicks(TicksToAngle(1500, 2048), 2048), 1500);
  EXPECT_EQ(AngleToTicks(0.4 * 2 * M_PI / 4096, 2048), 2048);  // Rounds to nearest.
  EXPECT_EQ(AngleToTicks(0.6 * 2 * M_PI / 4096, 2048), 2049);
  for (int t = 0; t < 4096; ++t)
    ASSERT_EQ(AngleToTicks(TicksToAngle(t, 2048), 2048) & 4095, t);
}

TEST(Encoder, WrapAndQuantise) {
  EXPECT_DOUBLE_EQ(WrapAngle(3 * M_PI), M_PI);
  EXPECT_DOUBLE_EQ(WrapAngle(-M_PI), M_PI);
  EXPECT_NEAR(WrapAngle(-3 * M_PI / 2), M_PI / 2, 1e-15);
  // Quantisation: within half a tick (π/4096 rad) of the wrapped angle.
  for (double a = -9.0; a < 9.0; a += 0.0123)
    ASSERT_LE(std::abs(WrapAngle(QuantizeAngle(a, 2048) - a)), M_PI / 4096 + 1e-12) << a;
  EXPECT_DOUBLE_EQ(QuantizeAngle(-M_PI, 2048), M_PI);
  EXPECT_TRUE(std::isnan(QuantizeAngle(NAN, 2048)));
}

}  // namespace
}  // namespace feeler::sensors
