#include "feeler/ident/excitation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

namespace feeler::ident {
namespace {

TEST(Chirp, LinearInstantaneousFrequencyIsTheDerivativeOfThePhase) {
  ChirpOptions o;
  o.sweep = ChirpOptions::Sweep::kLinear;
  o.start_hz = 0.5;
  o.end_hz = 10.0;
  o.duration_s = 40.0;
  std::string error;
  auto chirp = Chirp::Create(o, &error);
  ASSERT_TRUE(chirp) << error;
  EXPECT_DOUBLE_EQ(chirp->InstantaneousFrequencyHz(0.0), 0.5);
  EXPECT_DOUBLE_EQ(chirp->InstantaneousFrequencyHz(40.0), 10.0);
  EXPECT_NEAR(chirp->InstantaneousFrequencyHz(20.0), 5.25, 1e-12);
  // Central differences of φ: truncation error h²/6·φ''' = 0 for a quadratic
  // phase, so only rounding (~1e-9) remains.
  const double h = 1e-4;
  for (double t : {1.0, 7.3, 19.0, 33.3}) {
    const double f_num =
        (chirp->Phase(t + h) - chirp->Phase(t - h)) / (2 * h) / (2 * M_PI);
    EXPECT_NEAR(f_num, chirp->InstantaneousFrequencyHz(t), 1e-6) << "t = " << t;
  }
  // Number of cycles = mean frequency × duration.
  EXPECT_NEAR(chirp->Phase(40.0) / (2 * M_PI), 0.5 * (0.5 + 10.0) * 40.0, 1e-9);
}

TEST(Chirp, LogarithmicSweepSpendsEqualTimePerOctave) {
  ChirpOptions o;
  o.sweep = ChirpOptions::Sweep::kLogarithmic;
  o.start_hz = 0.25;
  o.end_hz = 16.0;  // 6 octaves
  o.duration_s = 60.0;
  o.amplitude_rad = 0.2;
  o.offset_rad = 0.1;
  std::string error;
  auto chirp = Chirp::Create(o, &error);
  ASSERT_TRUE(chirp) << error;
  for (int octave = 0; octave <= 6; ++octave)
    EXPECT_NEAR(chirp->InstantaneousFrequencyHz(10.0 * octave),
                0.25 * std::pow(2.0, octave), 1e-12);
  // dφ/dt/(2π) = f(t); the exponential phase has φ''' ≠ 0, truncation
  // h²/6·φ''' ≈ 1e-8·(2π·16·ln(64)²/60²) ≪ 1e-5.
  const double h = 1e-4;
  for (double t : {0.5, 12.0, 45.0, 59.0}) {
    const double f_num =
        (chirp->Phase(t + h) - chirp->Phase(t - h)) / (2 * h) / (2 * M_PI);
    EXPECT_NEAR(f_num, chirp->InstantaneousFrequencyHz(t), 1e-5) << "t = " << t;
  }
  EXPECT_DOUBLE_EQ(chirp->Value(0.0), 0.1);   // sin(0) = 0: starts at the offset
  EXPECT_DOUBLE_EQ(chirp->Value(-1.0), 0.1);  // outside: offset
  EXPECT_DOUBLE_EQ(chirp->Value(61.0), 0.1);
  double lo = 1e9, hi = -1e9;
  for (double t = 0; t <= 60.0; t += 1e-3) {
    lo = std::min(lo, chirp->Value(t));
    hi = std::max(hi, chirp->Value(t));
  }
  EXPECT_NEAR(hi, 0.3, 1e-4);
  EXPECT_NEAR(lo, -0.1, 1e-4);
}

TEST(Chirp, InvalidOptionsAreRefusedWithAMessage) {
  std::string error;
  ChirpOptions o;
  o.start_hz = 0.0;  // log sweep from 0 Hz
  EXPECT_FALSE(Chirp::Create(o, &error));
  EXPECT_NE(error.find("start_hz"), std::string::npos) << error;
  o = ChirpOptions();
  o.duration_s = -1;
  EXPECT_FALSE(Chirp::Create(o, &error));
  EXPECT_NE(error.find("duration_s"), std::string::npos) << error;
  o = ChirpOptions();
  o.amplitude_rad = 0;
  EXPECT_FALSE(o.IsValid(&error));
}

TEST(Aprbs, LevelsAndHoldTimesStayInTheirRanges) {
  AprbsOptions o;
  o.min_level_rad = -0.3;
  o.max_level_rad = 0.2;
  o.min_hold_s = 0.05;
  o.max_hold_s = 0.4;
  o.duration_s = 200.0;
  o.seed = 42;
  std::string error;
  auto a = Aprbs::Create(o, &error);
  ASSERT_TRUE(a) << error;
  const auto& t = a->switch_times_s();
  const auto& v = a->levels_rad();
  ASSERT_EQ(t.size(), v.size());
  ASSERT_GT(t.size(), 400u);  // 200 s / mean hold 0.225 s ≈ 890 steps
  EXPECT_EQ(t[0], 0.0);
  double lo = 1e9, hi = -1e9;
  for (size_t i = 0; i < t.size(); ++i) {
    EXPECT_GE(v[i], -0.3);
    EXPECT_LE(v[i], 0.2);
    lo = std::min(lo, v[i]);
    hi = std::max(hi, v[i]);
    if (i + 1 < t.size()) {
      EXPECT_GE(t[i + 1] - t[i], 0.05 - 1e-12);
      EXPECT_LE(t[i + 1] - t[i], 0.4 + 1e-12);
    }
    EXPECT_DOUBLE_EQ(a->Value(t[i] + 1e-6), v[i]);
  }
  // ~890 uniform levels cover the range: the extremes are within 2 % of it
  // (probability of failing ≈ 2·0.98^890 ≈ 3e-8).
  EXPECT_LT(lo, -0.3 + 0.01);
  EXPECT_GT(hi, 0.2 - 0.01);
  EXPECT_LT(t.back(), 200.0);
  EXPECT_DOUBLE_EQ(a->Value(1e6), v.back());
}

TEST(Aprbs, IsDeterministicForASeed) {
  AprbsOptions o;
  o.seed = 7;
  std::string error;
  auto a = Aprbs::Create(o, &error);
  auto b = Aprbs::Create(o, &error);
  o.seed = 8;
  auto c = Aprbs::Create(o, &error);
  ASSERT_TRUE(a && b && c);
  EXPECT_EQ(a->switch_times_s(), b->switch_times_s());
  EXPECT_EQ(a->levels_rad(), b->levels_rad());
  EXPECT_NE(a->levels_rad(), c->levels_rad());
}

TEST(Aprbs, InvalidRangesAreRefused) {
  std::string error;
  AprbsOptions o;
  o.min_level_rad = 0.5;
  o.max_level_rad = 0.1;
  EXPECT_FALSE(Aprbs::Create(o, &error));
  EXPECT_NE(error.find("min_level_rad"), std::string::npos) << error;
  o = AprbsOptions();
  o.min_hold_s = 0.0;
  EXPECT_FALSE(Aprbs::Create(o, &error));
  EXPECT_NE(error.find("min_hold_s"), std::string::npos) << error;
}

TEST(IdentExcitation, SamplingPutsTheSignalOnAUniformGrid) {
  ChirpOptions o;
  o.duration_s = 2.0;
  std::string error;
  auto chirp = Chirp::Create(o, &error);
  ASSERT_TRUE(chirp);
  SampledSignal s;
  ASSERT_TRUE(SampleExcitation(*chirp, 100.0, 5'000'000'000, &s, &error)) << error;
  ASSERT_EQ(s.stamp_ns.size(), 201u);
  EXPECT_EQ(s.stamp_ns[0], 5'000'000'000);
  EXPECT_EQ(s.stamp_ns[200], 7'000'000'000);
  EXPECT_EQ(s.stamp_ns[37], 5'370'000'000);
  EXPECT_DOUBLE_EQ(s.value[37], chirp->Value(0.37));
  EXPECT_FALSE(SampleExcitation(*chirp, 0.0, 0, &s, &error));
}

TEST(IdentMotorCommandCsv, WritesTicksAroundTheZero) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "feeler_ident_motor_cmd_test.csv")
          .string();
  std::string error;
  ASSERT_TRUE(WriteMotorCommandCsv(path, {0, 10'000'000, 20'000'000},
                                   {0.0, M_PI / 2, -M_PI / 4 - 0.0001}, &error))
      << error;
  std::ifstream f(path);
  std::string line;
  std::getline(f, line);
  EXPECT_EQ(line, "stamp_ns,ticks1,ticks2");
  std::getline(f, line);
  EXPECT_EQ(line, "0,2048,2048");
  std::getline(f, line);
  EXPECT_EQ(line, "10000000,3072,2048");
  std::getline(f, line);
  EXPECT_EQ(line, "20000000,1536,2048");  // −512.07 ticks rounds to −512
  EXPECT_FALSE(std::getline(f, line));
  std::filesystem::remove(path);
}

TEST(IdentMotorCommandCsv, BadInputIsRefusedWithAMessage) {
  std::string error;
  const std::string path =
      (std::filesystem::temp_directory_path() / "feeler_ident_motor_cmd_bad.csv")
          .string();
  EXPECT_FALSE(WriteMotorCommandCsv(path, {0, 1}, {0.0}, &error));
  EXPECT_NE(error.find("samples"), std::string::npos) << error;
  EXPECT_FALSE(WriteMotorCommandCsv(path, {0, 0}, {0.0, 0.1}, &error));
  EXPECT_NE(error.find("increasing"), std::string::npos) << error;
  EXPECT_FALSE(
      WriteMotorCommandCsv(path, {0, 1}, {0.0, 4.0}, &error));  // > π: 4655 ticks
  EXPECT_NE(error.find("0..4095"), std::string::npos) << error;
  EXPECT_FALSE(WriteMotorCommandCsv("/nonexistent_dir/x.csv", {0}, {0.0}, &error));
  EXPECT_NE(error.find("cannot open"), std::string::npos) << error;
}

}  // namespace
}  // namespace feeler::ident
