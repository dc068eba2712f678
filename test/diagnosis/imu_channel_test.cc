// The replay's IMU channels (motion capture against the IMU) and the lever
// arm they make observable when the ROV turns (tracker issue 15).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "common/scenario_run.h"
#include "feeler/diagnosis/diagnose.h"
#include "feeler/diagnosis/gap_grid.h"
#include "feeler/diagnosis/replay.h"

namespace feeler::diagnosis {
namespace {

struct Loaded {
  testing::ScenarioRun run;
  LogData data;
  config::SystemConfig model;
  bool ok = false;
  std::string error;
};

Loaded Load(const std::string& scenario, const std::vector<std::string>& overrides) {
  Loaded l;
  l.run = testing::RunScenario(scenario, overrides);
  if (!l.run.ok) {
    l.error = l.run.error;
    return l;
  }
  if (!LoadLogData(l.run.dir, io::BagTopics(), l.run.system, &l.data, &l.error)) return l;
  l.model = l.run.system;
  l.model.medium = l.run.scenario.medium;
  l.ok = true;
  return l;
}

double MeanZ2(const std::vector<ResidualRow>& rows) {
  double s = 0.0;
  for (const ResidualRow& r : rows) s += r.z * r.z;
  return rows.empty() ? 0.0 : s / rows.size();
}

// calib_yaw turns the ROV by ±0.17 rad every 0.1 m (rate steps up to ≈ 0.9 rad/s):
// the accelerometer sees the lever arm through ω̇×p + ω×(ω×p).
const std::vector<std::string> kLeverArm = {"duration_s=20", "seed=1",
                                            "effects.mocap_lever_arm.enabled=true",
                                            "effects.lever_arm_m=[0.05, 0.02, 0.03]"};

TEST(ReplayImu, CleanTurningLogHasImuResidualsWithinTheNoise) {
  const Loaded l = Load("calib_yaw", {"duration_s=20", "seed=1"});
  ASSERT_TRUE(l.ok) << l.error;
  ReplayOptions o = ReplayOptions::FromConfig(l.model);
  const ReplayResult r = Replay(l.data, l.model, ModelValues(l.model), o);
  const std::vector<ResidualRow>& gyro = r.channels[kImuGyro];
  const std::vector<ResidualRow>& accel = r.channels[kImuAccel];
  // 10 rows/s × 3 axes over the ≈ 19 s the smoother's margins leave.
  ASSERT_GT(gyro.size(), 450u);
  ASSERT_EQ(gyro.size(), accel.size());
  // Under the model mean z² is 1. At 10 rows/s consecutive rows are nearly
  // independent (lag-1 correlation ≈ 0.1, τ ≲ 1.5 rows), so ≈ 560 rows give
  // the mean of z² a σ of ≈ √(2 · 1.5 / 560) ≈ 0.075: ±0.3 is 4 σ. A σ off
  // by √2 (the mocap's or the IMU's noise left out) moves it by ≥ 0.3.
  EXPECT_NEAR(MeanZ2(gyro), 1.0, 0.3);
  EXPECT_NEAR(MeanZ2(accel), 1.0, 0.3);
  // The IMU is simulated without an initial bias; its walk over 20 s is
  // 1e-4 m/s²·√20 ≈ 4.5e-4 m/s² and 4.5e-5 rad/s; the profiled biases
  // also hold the mean of the residual's noise over ≈ 190 rows per axis
  // (σ ≈ 1 mm/s² and 0.3 mrad/s for a row σ of ≈ 15 mm/s², 4 mrad/s):
  // 0.01 m/s² and 0.002 rad/s are ≥ 6 σ of that.
  for (int axis = 0; axis < 3; ++axis) {
    EXPECT_LT(std::abs(r.imu_accel_bias[axis]), 0.01) << axis;
    EXPECT_LT(std::abs(r.imu_gyro_bias[axis]), 0.002) << axis;
  }
  // No IMU cell of the gap grid is significant.
  const GapGrid grid = ComputeGapGrid(r, GapOptions());
  for (const GapCell& c : grid.cells)
    if (c.channel == kImuGyro || c.channel == kImuAccel)
      EXPECT_FALSE(c.significant) << ChannelName(c.channel) << " " << RegimeName(c.regime)
                                  << " band " << c.band << " excess " << c.excess;
}

// The gyro rows' noise is coloured by the smoothing operator (lag-1
// correlation ≈ 0.1, more energy at 1.25–5 Hz): each band is tested against
// the energy the operator implies, not 1. Clean calib_yaw, seed 103 (20 s):
// the flat expectation put 2 gyro cells at 1.25–2.5 Hz over the threshold.
TEST(GapGridImu, GyroBandEnergiesMatchTheSmoothersColourOnACleanLog) {
  const Loaded l = Load("calib_yaw", {"duration_s=20", "seed=103"});
  ASSERT_TRUE(l.ok) << l.error;
  const ReplayResult r =
      Replay(l.data, l.model, ModelValues(l.model), ReplayOptions::FromConfig(l.model));
  ASSERT_GT(r.imu_row_acf[0].size(), 1u);
  const GapGrid grid = ComputeGapGrid(r, GapOptions());
  // The ROV's two regimes (still, moving) split the coefficients: pool them
  // per band. Bands with ≥ 60 coefficients (the three finest, 0.6–5 Hz,
  // ≈ 285, 142, 71): E/ν has σ ≈ √(2/ν) · 1.3 (the rows' correlation)
  // ≤ 0.22, so ±0.45 is ≥ 2 σ per band on the ratio to the expected
  // energy (fixed seed); the flat expectation is off by the operator's
  // colour, 1.49 at 1.25–2.5 Hz (measured excess 0.67 there with 1).
  double worst_model = 0.0, worst_flat = 0.0, all_expected = 0.0;
  int64_t all_dof = 0;
  int bands = 0;
  for (int band = 0; band < 8; ++band) {
    double e = 0.0, expected = 0.0;
    int64_t dof = 0;
    for (const GapCell& c : grid.cells)
      if (c.channel == kImuGyro && c.band == band && (c.regime == 4 || c.regime == 5)) {
        e += c.energy;
        dof += c.dof;
        expected = c.expected;
      }
    all_expected += expected * dof;
    all_dof += dof;
    if (dof < 60) continue;
    ++bands;
    const double ratio = e / dof;
    worst_model = std::max(worst_model, std::abs(ratio / expected - 1.0));
    worst_flat = std::max(worst_flat, std::abs(ratio - 1.0));
    if (band == 1) EXPECT_GT(expected, 1.3) << "1.25-2.5 Hz";  // The smoother's colour.
  }
  EXPECT_EQ(bands, 3);
  EXPECT_LT(worst_model, 0.45);
  EXPECT_GT(worst_flat, 0.45);
  // The Haar transform is orthonormal: Σ over the bands of the expected
  // energy is the rows' count (ρ(0) = 1, the operator's total gain OperatorGain
  // normalises): within 3 % (the odd rows each level drops).
  ASSERT_GT(all_dof, 0);
  EXPECT_NEAR(all_expected / all_dof, 1.0, 0.03);
}

// The turning log's contact points and free rod (clean calib_yaw, seeds
// 101 and 102, 20 s: 4 and 11 significant cells before).
int SignificantCells(const ReplayResult& r, int channel) {
  int n = 0;
  for (const GapCell& c : ComputeGapGrid(r, GapOptions()).cells)
    n += c.channel == channel && c.significant;
  return n;
}

// Satterthwaite's effective dof (gap_grid.h): an AR(1)-coloured unit residual
// x_i = φ x_{i−1} + √(1 − φ²) e_i on the gyro channel, with its exact acf
// φ^lag as imu_row_acf, 2048 rows per draw (8 bands), 400 draws (fixed seed).
// Per band the cells' z must have mean 0 and sd 1: the standard errors over
// 400 draws are 0.05 (mean) and 0.035 (sd), and the tolerances 0.2 and 0.15
// are 4 of them (Wilson–Hilferty and the two-moment match are approximations
// too, at ν ≥ 6 in the lowest band). φ = −0.8 puts the noise near Nyquist,
// where neighbouring finest-level coefficients correlate by 0.72: with
// z from the coefficient count n instead of ν its sd there is ≈ 1.7, and
// the test asserts it is above 1.4 (the ν-based sd's tolerance is 1.15).
TEST(GapGridImu, EffectiveDofGivesUnitNormalScoresUnderAr1Noise) {
  for (const double phi : {-0.8, 0.8}) {
    std::mt19937_64 rng(20261217);
    std::normal_distribution<double> normal(0.0, 1.0);
    constexpr int kDraws = 400;
    constexpr size_t kRows = 2048;
    ReplayResult r;
    r.imu_row_rate_hz = 10.0;
    r.frame_rate_hz = 10.0;
    std::vector<double>& acf = r.imu_row_acf[0];
    for (double p = 1.0; std::abs(p) > 1e-9; p *= phi) acf.push_back(p);
    GapOptions o;
    std::vector<std::vector<double>> z_nu(8), z_n(8);
    for (int d = 0; d < kDraws; ++d) {
      std::vector<ResidualRow>& rows = r.channels[kImuGyro];
      rows.assign(kRows, ResidualRow{});
      double x = normal(rng);
      for (size_t i = 0; i < kRows; ++i) {
        if (i > 0) x = phi * x + std::sqrt(1.0 - phi * phi) * normal(rng);
        rows[i].t_s = i / r.imu_row_rate_hz;
        rows[i].z = x;
        rows[i].regimes = kFreeSweep | kRovStill;
      }
      const GapGrid g = ComputeGapGrid(r, o);
      for (const GapCell& c : g.cells) {
        if (c.channel != kImuGyro || c.regime != 0) continue;
        ASSERT_GE(c.band, 0);
        ASSERT_LT(c.band, 8);
        ASSERT_LE(c.dof_effective, c.dof + 1e-9);
        z_nu[c.band].push_back(c.z);
        // The score with ν = n (the coefficient count), as before.
        const double n = static_cast<double>(c.dof), v = 2.0 / (9.0 * n);
        z_n[c.band].push_back((std::cbrt(c.energy / c.expected / n) - (1.0 - v)) /
                              std::sqrt(v));
      }
    }
    auto mean_sd = [](const std::vector<double>& z) {
      double m = 0.0, s = 0.0;
      for (double v : z) m += v;
      m /= z.size();
      for (double v : z) s += (v - m) * (v - m);
      return std::pair<double, double>(m, std::sqrt(s / (z.size() - 1)));
    };
    for (int b = 0; b < 8; ++b) {
      ASSERT_EQ(z_nu[b].size(), static_cast<size_t>(kDraws)) << "band " << b;
      const auto [m, sd] = mean_sd(z_nu[b]);
      EXPECT_NEAR(m, 0.0, 0.2) << "phi " << phi << " band " << b;
      EXPECT_NEAR(sd, 1.0, 0.15) << "phi " << phi << " band " << b;
    }
    if (phi < 0) {
      const auto [m, sd] = mean_sd(z_n[0]);
      (void)m;
      EXPECT_GT(sd, 1.4) << "the coefficient count understates the finest band's spread";
    }
  }
}

TEST(ReplayContacts, GyroAidedPosesFollowTheYawStepsOfATurningLog) {
  const Loaded l = Load("calib_yaw", {"duration_s=20", "seed=101"});
  ASSERT_TRUE(l.ok) << l.error;
  ReplayOptions o = ReplayOptions::FromConfig(l.model);
  const EffectValues v = ModelValues(l.model);
  const ReplayResult aided = Replay(l.data, l.model, v, o);
  o.gyro_aided_poses = false;
  const ReplayResult plain = Replay(l.data, l.model, v, o);
  // The mocap's quadratic fit over ±0.15 s rounds the yaw steps off by up
  // to 11 mrad (0.6 m from the contact: millimetres against σ ≈ 1 mm):
  // measured mean z² 1.91 over 99 scored points and 4 significant cells.
  // With the gyro between the mocap samples the yaw error is 0.6 mrad RMS
  // (the fit's noise) and the points pass the straightness test: 368
  // points, mean z² 0.56. Bounds: the χ² mean of ≥ 300 points whose frames
  // share a tap's pose (≈ 40 taps, so ≈ 40 independent values: σ of the
  // mean ≈ 0.2) below 1 + 2 σ; the plain fit above 1.5.
  EXPECT_GT(MeanZ2(plain.channels[kContactNormal]), 1.5);
  EXPECT_GT(SignificantCells(plain, kContactNormal), 0);
  ASSERT_GE(aided.channels[kContactNormal].size(), 300u);
  EXPECT_LT(MeanZ2(aided.channels[kContactNormal]), 1.0);
  EXPECT_EQ(SignificantCells(aided, kContactNormal), 0);
}

// Drops the imu.csv rows stamped in [from_ns, to_ns) and reloads the log.
bool DropImuRows(Loaded* l, int64_t from_ns, int64_t to_ns) {
  const std::string path = l->run.dir + "/imu.csv";
  std::ifstream in(path);
  std::vector<std::string> kept;
  std::string line;
  while (std::getline(in, line)) {
    long long stamp = 0;
    if (std::sscanf(line.c_str(), "%lld", &stamp) == 1 && stamp >= from_ns &&
        stamp < to_ns)
      continue;  // a data row in the window (the header does not parse)
    kept.push_back(line);
  }
  in.close();
  std::ofstream out(path, std::ios::trunc);
  for (const std::string& k : kept) out << k << "\n";
  out.close();
  l->data = LogData();
  return LoadLogData(l->run.dir, io::BagTopics(), l->run.system, &l->data, &l->error);
}

TEST(ReplayContacts, GyroAidedPosesBridgeAnImuGapAndReportIt) {
  Loaded l = Load("calib_yaw", {"duration_s=20", "seed=101"});
  ASSERT_TRUE(l.ok) << l.error;
  const ReplayOptions o = ReplayOptions::FromConfig(l.model);
  const EffectValues v = ModelValues(l.model);
  const ReplayResult full = Replay(l.data, l.model, v, o);
  EXPECT_TRUE(full.imu_gaps.empty());
  EXPECT_TRUE(full.warnings.empty());
  const int64_t t_first = l.data.haptic.front().stamp_ns;
  const double h = (l.data.imu.back().stamp_ns - l.data.imu.front().stamp_ns) * 1e-9 /
                   (l.data.imu.size() - 1);  // the IMU's period
  ASSERT_TRUE(DropImuRows(&l, t_first + 10'000'000'000, t_first + 10'500'000'000))
      << l.error;
  const ReplayResult gapped = Replay(l.data, l.model, v, o);
  // The gap runs from the last sample before 10 s (within one period of it)
  // to the first at or after 10.5 s: 0.5 s plus between 0 and 2 periods.
  ASSERT_EQ(gapped.imu_gaps.size(), 1u);
  const ReplayResult::ImuGap& g = gapped.imu_gaps.front();
  EXPECT_NEAR(g.start_s, 10.0 - 0.5 * h, 0.5 * h + 1e-9);
  EXPECT_NEAR(g.length_s, 0.5 + h, h + 1e-9);
  ASSERT_EQ(gapped.warnings.size(), 1u);
  char start[32];
  std::snprintf(start, sizeof start, "t = %.3f s", g.start_s);
  EXPECT_NE(gapped.warnings.front().find("IMU gap"), std::string::npos);
  EXPECT_NE(gapped.warnings.front().find(start), std::string::npos) << gapped.warnings[0];
  // Its contact frames: the replay's own contact decisions in the window.
  int64_t in_gap = 0;
  for (size_t i = 0; i < gapped.contact.size(); ++i) {
    const double t = (l.data.haptic[i].stamp_ns - t_first) * 1e-9;
    if (gapped.contact[i] && t > g.start_s + 0.05 && t < g.start_s + g.length_s - 0.05)
      ++in_gap;
  }
  EXPECT_GE(g.contact_frames, in_gap);
  EXPECT_LE(g.contact_frames, in_gap + 0.1 * full.frame_rate_hz + 1);
  // Only the gap's frames lose the gyro: ≈ 0.5 s of frames at the frame
  // rate (the frames' true instants sit within the latency of their
  // stamps, so ± 2 frames at either end).
  const double gap_frames = g.length_s * full.frame_rate_hz;
  EXPECT_NEAR(gapped.plain_pose_frames - full.plain_pose_frames, gap_frames, 4.0);
  EXPECT_NEAR(full.aided_pose_frames - gapped.aided_pose_frames, gap_frames, 4.0);
  // The rest keep the aided poses: the contact channel is the aided one's
  // (GyroAidedPosesFollowTheYawStepsOfATurningLog: ≥ 300 points, mean z²
  // < 1; the plain smoother throughout, as the whole log fell back before:
  // 99 points, 1.91). 0.5 s of 20 s is 2.5 % of the taps (≈ 1 of ≈ 40):
  // the points and mean z² of the ungapped log within 10 % and ± 0.2 (the
  // σ of the mean of ≈ 40 independent values, one tap's share at most).
  const std::vector<ResidualRow>& a = full.channels[kContactNormal];
  const std::vector<ResidualRow>& b = gapped.channels[kContactNormal];
  ASSERT_GE(b.size(), 300u);
  EXPECT_NEAR(static_cast<double>(b.size()), static_cast<double>(a.size()),
              0.1 * a.size());
  EXPECT_NEAR(MeanZ2(b), MeanZ2(a), 0.2);
  EXPECT_LT(MeanZ2(b), 1.0);
}

TEST(ReplayContacts, AnImuGapAtEitherEndOfTheLogIsReportedAndBridged) {
  for (const bool at_start : {true, false}) {
    Loaded l = Load("calib_yaw", {"duration_s=20", "seed=101"});
    ASSERT_TRUE(l.ok) << l.error;
    const int64_t t_first = l.data.haptic.front().stamp_ns;
    const int64_t t_last = l.data.haptic.back().stamp_ns;
    const int64_t half = 500'000'000;
    ASSERT_TRUE(at_start ? DropImuRows(&l, t_first - 2 * half, t_first + half)
                         : DropImuRows(&l, t_last - half, t_last + 2 * half))
        << l.error;
    const ReplayOptions o = ReplayOptions::FromConfig(l.model);
    const ReplayResult r = Replay(l.data, l.model, ModelValues(l.model), o);
    // One gap from the frames' first true instant (or the last IMU sample)
    // of ≈ 0.5 s: the frames' true instants sit a latency (< 0.1 s) before
    // their stamps.
    ASSERT_EQ(r.imu_gaps.size(), 1u) << at_start;
    const ReplayResult::ImuGap& g = r.imu_gaps.front();
    EXPECT_NEAR(g.start_s, at_start ? 0.0 : r.duration_s - 0.5, 0.1) << at_start;
    EXPECT_NEAR(g.length_s, 0.5, 0.1) << at_start;
    ASSERT_EQ(r.warnings.size(), 1u) << at_start;
    EXPECT_GT(r.plain_pose_frames, 0) << at_start;
    EXPECT_GE(r.channels[kContactNormal].size(), 300u) << at_start;
  }
}

TEST(ReplayFreeRod, FollowsTheYawRateWithinAFrameAtTheTurns) {
  const Loaded l = Load("calib_yaw", {"duration_s=20", "seed=102"});
  ASSERT_TRUE(l.ok) << l.error;
  const ReplayOptions o = ReplayOptions::FromConfig(l.model);
  const ReplayResult r = Replay(l.data, l.model, ModelValues(l.model), o);
  // The yaw rate steps from 0 to 0.9 rad/s within ≈ 35 ms; held at the last
  // frame's value over each 13 ms interval, the rod's drag and inertia saw
  // it up to 0.36 rad/s late and the free rod's Γ left the model by up to
  // 4 σ after every step (10 significant moment cells at 0–4.8 Hz). With
  // the rate linear across the interval none is left (the grid's own
  // Bonferroni level, 1 %).
  EXPECT_EQ(SignificantCells(r, kMoment), 0);
  EXPECT_LT(MeanZ2(r.channels[kMoment]), 1.1);
}

TEST(ReplayImu, TheTrueLeverArmClosesTheAccelerometerResidual) {
  const Loaded l = Load("calib_yaw", kLeverArm);
  ASSERT_TRUE(l.ok) << l.error;
  const ReplayOptions o = ReplayOptions::FromConfig(l.model);
  EffectValues v = ModelValues(l.model);
  const double without = MeanZ2(Replay(l.data, l.model, v, o).channels[kImuAccel]);
  v.lever_arm_x_m = 0.05;
  v.lever_arm_y_m = 0.02;
  v.lever_arm_z_m = 0.03;
  const double with = MeanZ2(Replay(l.data, l.model, v, o).channels[kImuAccel]);
  // Without the lever arm the turns leave ṙ p (≈ 1 rad/s² × 5 cm) in the
  // accelerometer, several σ (measured 3.6 on the 40 s log); with it the
  // residual is back at the noise (the clean test's ±0.3). The gyro does
  // not see the lever arm.
  EXPECT_GT(without, 2.0);
  EXPECT_NEAR(with, 1.0, 0.3);
}

TEST(DiagnoseImu, NamesTheLeverArmFirstWhenTheRovTurns) {
  const Loaded l = Load("calib_yaw", kLeverArm);
  ASSERT_TRUE(l.ok) << l.error;
  DiagnoseOptions o;
  o.folds = 4;
  o.coarse_points = 9;
  o.fine_points = 5;
  const ReplayOptions from_config = ReplayOptions::FromConfig(l.model);
  o.replay.moment_model_std_N_m = from_config.moment_model_std_N_m;
  o.replay.moment_model_rel_std = from_config.moment_model_rel_std;
  DiagnosisResult d;
  std::string error;
  ASSERT_TRUE(Diagnose(l.data, l.model, o, &d, &error)) << error;
  ASSERT_FALSE(d.ranking.empty());
  const EffectFit& top = d.ranking.front();
  EXPECT_EQ(top.effect, "mocap_lever_arm");
  EXPECT_TRUE(top.significant);
  ASSERT_EQ(top.component_values.size(), 3u);
  // x and y: the 10 % (5 mm and 2 mm; the jackknife σ on the 40 s
  // log is 0.9 mm for both, so 2 mm is ≈ 2 σ on this 20 s log's ≈ 1.3 mm).
  EXPECT_TRUE(top.component_observable[0]);
  EXPECT_TRUE(top.component_observable[1]);
  EXPECT_NEAR(top.component_values[0], 0.05, 0.005);
  EXPECT_NEAR(top.component_values[1], 0.02, 0.002);
  // z: the ROV is planar (no roll or pitch), so p_z enters no channel (the
  // accelerometer sees ω̇×p + ω×(ω×p), blind to p_z for ω along z; the
  // positions shift by the constant p_z): it is reported as not observed
  // and kept at the model's 0, not fitted to the attitude noise.
  EXPECT_FALSE(top.component_observable[2]);
  EXPECT_EQ(top.component_values[2], 0.0);
  EXPECT_GE(top.closure, 0.25);
}

}  // namespace
}  // namespace feeler::diagnosis
