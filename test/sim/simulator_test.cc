// Physics checks of the simulator against its own ground truth and the model.
#include "feeler/sim/simulator.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <complex>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "common/numeric_csv.h"
#include "common/scenario_run.h"
#include "feeler/io/log_directory.h"
#include "feeler/model/modal.h"
#include "feeler/model/rod_dynamics.h"
#include "feeler/sensors/haptic_decoder.h"
#include "feeler/sim/rod_contact.h"
#include "feeler/sim/scenario.h"

namespace feeler::sim {
namespace {
namespace fs = std::filesystem;

// Simulated time (s) of a log stamp.
double SimTime(double stamp_ns) { return (stamp_ns - kLogEpochNs) * 1e-9; }

using testing::ReadNumericCsv;

using SimRun = testing::ScenarioRun;
using testing::ScenarioPath;

SimRun RunScenario(const std::string& name,
                   const std::vector<std::string>& overrides = {}) {
  SimRun r = testing::RunScenario(name, overrides);
  EXPECT_TRUE(r.ok) << r.error;
  return r;
}

// Decoded wrench per haptic stamp (A frame).
std::vector<sensors::HapticSample> DecodedSamples(const SimRun& r) {
  io::LogInfo info;
  info.directory = r.dir;
  io::HapticStream s;
  std::string error;
  EXPECT_TRUE(s.Open(info, &error)) << error;
  sensors::HapticDecoder d(sensors::HapticDecoder::Options::FromConfig(r.system));
  io::RejectionLog rej;
  io::HapticRow row;
  std::vector<sensors::HapticSample> out;
  sensors::HapticSample hs;
  while (s.Next(&row, &rej)) {
    EXPECT_EQ(d.Push(row.stamp_ns, row.data), sensors::FrameError::kNone);
    while (d.Pop(&hs)) out.push_back(hs);
  }
  EXPECT_TRUE(d.Finish(&error)) << error;
  while (d.Pop(&hs)) out.push_back(hs);
  EXPECT_EQ(rej.total(), 0);
  return out;
}

// Decoded Γ per haptic stamp, with the config's decoder.
std::vector<std::pair<int64_t, double>> DecodedGamma(const SimRun& r) {
  std::vector<std::pair<int64_t, double>> out;
  for (const sensors::HapticSample& hs : DecodedSamples(r))
    out.emplace_back(hs.stamp_ns, hs.gamma());
  return out;
}

// Truth pose (x, y, yaw) at time t (s), linear between the 100 Hz rows.
Eigen::Vector3d PoseAt(const std::vector<std::vector<double>>& pose, double t) {
  size_t i = 1;
  while (i + 1 < pose.size() && pose[i][0] * 1e-9 < t) ++i;
  const auto& a = pose[i - 1];
  const auto& b = pose[i];
  const double s = std::clamp((t - a[0] * 1e-9) / ((b[0] - a[0]) * 1e-9), 0.0, 1.0);
  auto yaw = [](const std::vector<double>& r) {
    return 2.0 * std::atan2(r[6], r[7]);  // Rotation about z only.
  };
  return Eigen::Vector3d(a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2]),
                         yaw(a) + s * std::remainder(yaw(b) - yaw(a), 2 * M_PI));
}

TEST(Simulator, PoolWallContactsLieOnTheWallAndNeverBehindIt) {
  const SimRun r = RunScenario("pool_wall");
  const auto rows = ReadNumericCsv(r.dir + "/truth/antenna.csv");
  ASSERT_GT(r.summary.contact_frames, 200);
  const double radius = r.system.tip.radius_m;
  int contacts = 0;
  for (const auto& row : rows) {
    // The wall is the plane x = 1 facing −x: signed distance = 1 − x.
    const double tip_distance = 1.0 - row[8];
    // No tip-sphere centre ever closer than r (1e-6 m: the solver's residual
    // is 1e-10 m; the rest is interpolation between 1 ms steps).
    EXPECT_GE(tip_distance, radius - 1e-6) << row[0];
    if (row[4] == 1.0) {
      ++contacts;
      EXPECT_NEAR(row[5], 1.0, 1e-6);  // Contact point on the wall.
      const Eigen::Vector3d c(row[5], row[6], row[7]), t(row[8], row[9], row[10]);
      // Sampling between two in-contact steps keeps the centre at r within
      // the interpolation error of a 1 ms chord (< 1e-6 m at these speeds).
      EXPECT_NEAR((t - c).norm(), radius, 1e-6);
    } else {
      EXPECT_TRUE(std::isnan(row[5]));
    }
  }
  EXPECT_EQ(contacts, r.summary.contact_frames);
  // Both passes touch: contacts at both depths.
  int shallow = 0, deep = 0;
  for (const auto& row : rows)
    if (row[4] == 1.0) (row[7] > -0.7 ? shallow : deep)++;
  EXPECT_GT(shallow, 100);
  EXPECT_GT(deep, 100);
}

TEST(Simulator, DecodedGammaMatchesStiffnessTimesPsiWithinSensorNoise) {
  const SimRun r = RunScenario("pool_wall");
  const auto truth = ReadNumericCsv(r.dir + "/truth/antenna.csv");
  const auto gamma = DecodedGamma(r);
  ASSERT_EQ(gamma.size(), truth.size());
  model::RodDynamics rod(r.system.rod, r.system.tip, r.scenario.effects.model,
                         r.system.fluid_density());
  double sum = 0, sum2 = 0, max_psi = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    ASSERT_EQ(gamma[i].first, static_cast<int64_t>(truth[i][0]));
    const double psi = truth[i][2];
    max_psi = std::max(max_psi, std::abs(psi));
    // The truth Γ is the model's moment for ψ (c ψ in the linear range).
    EXPECT_NEAR(truth[i][3], rod.statics().MomentFromDeflection(psi), 1e-9);
    const double e = gamma[i].second - truth[i][3];
    sum += e;
    sum2 += e * e;
  }
  const double n = static_cast<double>(truth.size());
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  const double sigma = r.system.sensors.ft.noise_std[5];  // 0.001 N·m.
  EXPECT_GT(max_psi, 0.05);                               // The taps bend the rod.
  // The zero is the mean of 50 noisy frames: its error is sigma/√50 (3σ bound).
  EXPECT_LT(std::abs(mean), 3 * sigma / std::sqrt(50.0));
  // The residual is the sensor noise (quantisation adds ~4e-6 N·m): ±10 %.
  EXPECT_NEAR(sd, sigma, 0.1 * sigma);
}

TEST(Simulator, MocapErrorsMatchTheConfiguredNoiseAndLatency) {
  const SimRun r = RunScenario("pool_wall", {"sensors.mocap_dropouts=[[10, 12]]"});
  const auto truth = ReadNumericCsv(r.dir + "/truth/pose.csv");
  const auto mocap = ReadNumericCsv(r.dir + "/mocap.csv");
  const double latency = r.system.sensors.mocap.latency_s;
  // Truth is written at the mocap instants, so stamps match exactly.
  std::map<int64_t, const std::vector<double>*> by_stamp;
  for (const auto& t : truth) by_stamp[static_cast<int64_t>(t[0])] = &t;
  double sum2 = 0, sum2_rad = 0;
  int n = 0, n_rad = 0;
  for (const auto& m : mocap) {
    const int64_t t_true = static_cast<int64_t>(m[0]) - std::llround(latency * 1e9);
    auto it = by_stamp.lower_bound(t_true - 1000);
    ASSERT_NE(it, by_stamp.end());
    ASSERT_LE(std::abs(it->first - t_true), 1000);
    for (int a = 1; a <= 3; ++a) sum2 += std::pow(m[a] - (*it->second)[a], 2);
    n += 3;
    // Attitude error q_true⁻¹ q_measured as a rotation vector (small angles).
    const auto& tr = *it->second;
    const Eigen::Quaterniond q_true(tr[7], tr[4], tr[5], tr[6]),
        q_meas(m[7], m[4], m[5], m[6]);
    const Eigen::AngleAxisd e(q_true.inverse() * q_meas);
    const Eigen::Vector3d v = e.angle() * e.axis();
    sum2_rad += v.squaredNorm();
    n_rad += 3;
    EXPECT_FALSE(SimTime(m[0]) - latency >= 10.0 && SimTime(m[0]) - latency < 12.0);
  }
  const double sd = std::sqrt(sum2 / n);
  // ~20000 samples: the sample std is within ±3 % of σ = 1 mm at 99.9 %.
  EXPECT_NEAR(sd, r.system.sensors.mocap.noise_std_m,
              0.03 * r.system.sensors.mocap.noise_std_m);
  const double sd_rad = std::sqrt(sum2_rad / n_rad);
  EXPECT_NEAR(sd_rad, r.system.sensors.mocap.noise_std_rad,
              0.03 * r.system.sensors.mocap.noise_std_rad);  // Same sample size.
  EXPECT_EQ(r.summary.mocap_dropped, 200);                   // 2 s at 100 Hz.
  // The dropout share: 200 of the 7001 instants in 70 s (100 Hz, both ends).
  EXPECT_NEAR(static_cast<double>(mocap.size()) / truth.size(), 1.0 - 200.0 / 7001.0,
              1e-12);
}

// The ring-down's angular frequency from the zero crossings of the decoded Γ.
double RingDownFrequency(const SimRun& r) {
  const auto gamma = DecodedGamma(r);
  // Released at t = 2 s; zero crossings of Γ from 2.1 s to 5 s.
  const double latency = r.system.sensors.ft.latency_s;
  std::vector<double> crossings;
  for (size_t i = 1; i < gamma.size(); ++i) {
    const double t0 = SimTime(gamma[i - 1].first) - latency,
                 t1 = SimTime(gamma[i].first) - latency;
    if (t0 < 2.1 || t1 > 5.0) continue;
    const double g0 = gamma[i - 1].second, g1 = gamma[i].second;
    if ((g0 < 0) != (g1 < 0)) crossings.push_back(t0 + (t1 - t0) * g0 / (g0 - g1));
  }
  EXPECT_GT(crossings.size(), 20u);
  if (crossings.size() < 2) return 0.0;
  const double period =
      2.0 * (crossings.back() - crossings.front()) / (crossings.size() - 1);
  return 2 * M_PI / period;
}

TEST(Simulator, FreeRodRingsDownAtTheModelsFirstNaturalFrequency) {
  const SimRun r = RunScenario("bench_air_chirp", {"duration_s=6"});
  model::RodDynamics rod(r.system.rod, r.system.tip, r.scenario.effects.model,
                         r.system.fluid_density());
  // Damped frequency ω_n √(1 − ζ²) with ζ = 0.01 differs from ω_n by 5e-5;
  // zero crossings interpolated at 77 Hz over ~17 periods: ±1 %.
  const double omega_n = rod.natural_frequency_rad_s();
  EXPECT_NEAR(RingDownFrequency(r), omega_n, 0.01 * omega_n);
  // With higher_modes the free rod is the modal model: the ring-down is at its
  // first mode (the second, ~1 % of Γ, shifts the crossings by < 0.1 %).
  const SimRun m = RunScenario("bench_air_chirp",
                               {"duration_s=6", "effects.higher_modes.enabled=true"});
  model::ModalRodDynamics modal(m.system.rod, m.system.tip, m.scenario.effects.model,
                                m.system.fluid_density());
  EXPECT_NEAR(RingDownFrequency(m), modal.omega(0), 0.01 * modal.omega(0));
}

TEST(Simulator, PillarContactsLieOnTheCurvedWallAtTheSphereRadius) {
  const SimRun r = RunScenario("pillar", {"duration_s=15"});
  const auto rows = ReadNumericCsv(r.dir + "/truth/antenna.csv");
  ASSERT_GT(r.summary.contact_frames, 30);
  const double radius = r.system.tip.radius_m;
  const Eigen::Vector2d centre(1.2, 0.0);
  const double R = 0.25;
  for (const auto& row : rows) {
    const Eigen::Vector2d t(row[8], row[9]);
    // No tip-sphere centre closer than r to the analytic cylinder (1e-6 m:
    // the solver's residual is 1e-10 m, the rest interpolation).
    EXPECT_GE((t - centre).norm() - R, radius - 1e-6) << row[0];
    if (row[4] != 1.0) continue;
    const Eigen::Vector3d c(row[5], row[6], row[7]), tc(row[8], row[9], row[10]);
    EXPECT_NEAR((c.head<2>() - centre).norm(), R, 1e-6);  // On the wall.
    EXPECT_NEAR((tc - c).norm(), radius, 1e-6);           // Centre at r from it.
  }
}

// Shaft contact on a thin pillar inside the rod's reach (shaft_edge).
TEST(Simulator, ShaftContactIsOnTheWallOnTheRodWithThePointLoadMoment) {
  const SimRun r = RunScenario("shaft_edge", {"duration_s=10"});
  const auto rows = ReadNumericCsv(r.dir + "/truth/antenna.csv");
  const auto pose = ReadNumericCsv(r.dir + "/truth/pose.csv");
  const Eigen::Vector2d centre(0.2009, 0.4951);
  const double R = 0.03, L = r.system.rod.length_m, radius = r.system.tip.radius_m;
  const double EI = model::EffectiveEI(r.system.rod, r.scenario.effects.model);
  const double latency = r.system.sensors.ft.latency_s;
  int shaft = 0;
  for (const auto& row : rows) {
    if (row[4] != 1.0) continue;
    const Eigen::Vector2d c(row[5], row[6]), tip(row[8], row[9]);
    // On the wall: the solver's residual is 1e-10 m.
    EXPECT_NEAR((c - centre).norm(), R, 1e-6) << row[0];
    // The tip sphere is clear of the pillar: the contact is on the shaft.
    EXPECT_GT((tip - centre).norm() - R, radius) << row[0];
    ++shaft;
    // The contact point in A, from the truth pose at the sampling instant.
    const Eigen::Vector3d X = PoseAt(pose, row[0] * 1e-9 - latency);
    const double angle = X[2] + row[1];
    const Eigen::Vector2d p_WA =
        X.head<2>() +
        r.system.joint.offset_m * Eigen::Vector2d(std::cos(X[2]), std::sin(X[2]));
    const Eigen::Vector2d d = c - p_WA;
    const double x = std::cos(angle) * d.x() + std::sin(angle) * d.y();
    const double y = -std::sin(angle) * d.x() + std::cos(angle) * d.y();
    // On the rod: between the base and the tip, bent the same way as the chord,
    // less than the tip (the shape is monotonic).
    EXPECT_GT(x, 0.05);
    EXPECT_LT(x, L - radius);
    EXPECT_GT(y * row[2], 0.0);
    EXPECT_LT(std::abs(y), L * std::abs(std::sin(row[2])));
    // SYSTEM.md §6: Γ = (3EI/a) Δθ with a = x and Δθ = atan2(y, x), the base's
    // turn past the touching straight rod. The truth uses the Euler–Bernoulli
    // point load (Δθ = y/a): the two differ by Δθ²/3 < 1.2 % for Δθ < 0.19;
    // the pose interpolation adds < 1e-5 relative.
    const double dtheta = std::atan2(y, x);
    EXPECT_NEAR(row[3], 3 * EI / x * dtheta, 0.012 * std::abs(row[3]) + 1e-6) << row[0];
  }
  EXPECT_GT(shaft, 80);  // About 0.3 s of each 1.6 s sweep period: ~115 frames.
  // Without the effect the rod passes through the pillar: no contact at all.
  const SimRun off =
      RunScenario("shaft_edge", {"duration_s=10", "effects.shaft_contact.enabled=false"});
  EXPECT_EQ(off.summary.contact_frames, 0);
}

// Coulomb friction at the tip on the pool wall (x = 1, normal −x).
TEST(Simulator, TipFrictionSticksWithinTheConeAndShortensTheSlide) {
  const double mu = 0.3;
  const SimRun free = RunScenario("pool_wall", {"duration_s=20"});
  const SimRun fric =
      RunScenario("pool_wall", {"duration_s=20", "effects.contact_friction.enabled=true",
                                "effects.contact_friction.value=" + std::to_string(mu)});
  auto slide = [](const SimRun& r) {
    const auto rows = ReadNumericCsv(r.dir + "/truth/antenna.csv");
    double s = 0;
    for (size_t i = 1; i < rows.size(); ++i)
      if (rows[i][4] == 1.0 && rows[i - 1][4] == 1.0)
        s += std::abs(rows[i][9] - rows[i - 1][9]);
    return s;
  };
  ASSERT_GT(free.summary.contact_frames, 100);
  ASSERT_GT(fric.summary.contact_frames, 100);
  // The tip slides along the wall less when it sticks and slips (the margin
  // is far above frame-to-frame differences).
  EXPECT_LT(slide(fric), 0.9 * slide(free));
  const double sigma_f = free.system.sensors.ft.noise_std[0];  // 0.005 N.
  for (const SimRun* r : {&free, &fric}) {
    const auto rows = ReadNumericCsv(r->dir + "/truth/antenna.csv");
    const auto pose = ReadNumericCsv(r->dir + "/truth/pose.csv");
    const auto w = DecodedSamples(*r);
    ASSERT_EQ(w.size(), rows.size());
    const double latency = r->system.sensors.ft.latency_s;
    double sum2_axial = 0, sum2_tangential = 0, max_cone = -1e9;
    int n = 0;
    for (size_t i = 0; i < rows.size(); ++i) {
      if (rows[i][4] != 1.0) continue;
      const double psi = rows[i][2];
      const Eigen::Vector2d f_A = w[i].wrench_A.head<2>();
      // The part along the chord that the rigid chord's normal force lacks.
      const double axial = f_A.dot(Eigen::Vector2d(std::cos(psi), std::sin(psi)));
      sum2_axial += axial * axial;
      // The wall's force on the tip in W: N = F·(−x), T = F·y.
      const double angle = PoseAt(pose, rows[i][0] * 1e-9 - latency)[2] + rows[i][1];
      const Eigen::Vector2d f_W(std::cos(angle) * f_A.x() - std::sin(angle) * f_A.y(),
                                std::sin(angle) * f_A.x() + std::cos(angle) * f_A.y());
      max_cone = std::max(max_cone, std::abs(f_W.y()) - mu * (-f_W.x()));
      sum2_tangential += f_W.y() * f_W.y();
      ++n;
    }
    const double rms_axial = std::sqrt(sum2_axial / n);
    const double rms_tangential = std::sqrt(sum2_tangential / n);
    if (r == &free) {
      // Frictionless: the wall pushes along its normal (−x here), so the
      // tangential part is the sensor noise (σ per axis, ±30 % for ~200
      // frames); the oblique rod carries an axial part in compression.
      EXPECT_LT(rms_tangential, 1.3 * sigma_f);
      EXPECT_GT(rms_axial, 2 * sigma_f);
    } else {
      // Friction adds a tangential force far above the noise...
      EXPECT_GT(rms_tangential, 2 * sigma_f);
      // ...and the wall force stays in the cone |T| <= μ N, up to the noise of
      // T − μN (σ √(1 + μ²) ≈ 0.0052 N, 5σ over ~200 frames).
      EXPECT_LT(max_cone, 5 * sigma_f * std::sqrt(1 + mu * mu));
    }
  }
  // Sticking: with μ = 1 the cone (45°) holds the wall force at the sweep's
  // angles and the tip stays put while the ROV and the motor move on; without
  // friction it never does (the base moves 1 mm per frame along the wall).
  auto still_share = [](const SimRun& r) {
    const auto rows = ReadNumericCsv(r.dir + "/truth/antenna.csv");
    int still = 0, pairs = 0;
    for (size_t i = 1; i < rows.size(); ++i) {
      if (rows[i][4] != 1.0 || rows[i - 1][4] != 1.0) continue;
      ++pairs;
      const Eigen::Vector3d a(rows[i][8], rows[i][9], rows[i][10]),
          b(rows[i - 1][8], rows[i - 1][9], rows[i - 1][10]);
      if ((a - b).norm() < 1e-9) ++still;
    }
    return pairs ? static_cast<double>(still) / pairs : 0.0;
  };
  const SimRun stick =
      RunScenario("pool_wall", {"duration_s=20", "effects.contact_friction.enabled=true",
                                "effects.contact_friction.value=1.0"});
  EXPECT_GT(still_share(stick), 0.5);
  EXPECT_EQ(still_share(free), 0.0);
  // Γ differs from the frictionless case (ψ points at the stuck anchor); with
  // the frictionless force already along the normal, μ = 0.3 changes Γ by
  // about 4σ of the moment noise at its largest on this run.
  const auto a = ReadNumericCsv(free.dir + "/truth/antenna.csv");
  const auto b = ReadNumericCsv(fric.dir + "/truth/antenna.csv");
  double max_diff = 0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i)
    if (a[i][4] == 1.0 && b[i][4] == 1.0)
      max_diff = std::max(max_diff, std::abs(a[i][3] - b[i][3]));
  EXPECT_GT(max_diff, 2.5 * free.system.sensors.ft.noise_std[5]);
}

TEST(Simulator, HigherModesRingDownShowsTheFirstAndSecondModes) {
  // The FT sensor read at 2 kHz so that the second mode (~50 Hz) is below the
  // Nyquist frequency; no frame jitter.
  const SimRun r =
      RunScenario("bench_air_chirp",
                  {"duration_s=3.5", "effects.higher_modes.enabled=true",
                   "effects.higher_modes.value=3", "config.sensors.ft.rate_hz=2000",
                   "sensors.haptic_jitter_std_s=0"});
  const auto rows = ReadNumericCsv(r.dir + "/truth/antenna.csv");
  model::ModalRodDynamics modal(r.system.rod, r.system.tip, r.scenario.effects.model,
                                r.system.fluid_density());
  const double latency = r.system.sensors.ft.latency_s;
  std::vector<double> t, g;
  for (const auto& row : rows) {
    const double ti = SimTime(row[0]) - latency;
    if (ti >= 2.02 && ti < 3.5) {
      t.push_back(ti);
      g.push_back(row[3]);
    }
  }
  ASSERT_GT(t.size(), 2000u);
  // Amplitude spectrum (Hann window) on a 0.05 Hz grid.
  auto peak = [&](double f_lo, double f_hi) {
    double best = 0, f_best = 0;
    const double T = t.back() - t.front();
    for (double f = f_lo; f <= f_hi; f += 0.05) {
      std::complex<double> sum = 0;
      for (size_t i = 0; i < t.size(); ++i) {
        const double w = 0.5 - 0.5 * std::cos(2 * M_PI * (t[i] - t.front()) / T);
        sum += w * g[i] * std::exp(std::complex<double>(0, -2 * M_PI * f * t[i]));
      }
      if (std::abs(sum) > best) {
        best = std::abs(sum);
        f_best = f;
      }
    }
    return f_best;
  };
  const double f1 = modal.omega(0) / (2 * M_PI), f2 = modal.omega(1) / (2 * M_PI);
  // Resolution 1/1.48 s ≈ 0.7 Hz; the Hann peak is found within a quarter bin:
  // ±0.2 Hz plus the damping's shift (ζ = 0.01, < 1e-4 relative).
  EXPECT_NEAR(peak(0.5 * f1, 1.5 * f1), f1, 0.2);
  EXPECT_NEAR(peak(0.6 * f2, 1.4 * f2), f2, 0.2);
}

TEST(Simulator, HoldContactRegulatesTheDeflectionNearTheTarget) {
  const double target = 0.05;
  // min_angle −1.5 rad: the shipped sweep limit (−1.11) stops the motor short of ψ*.
  const SimRun r = RunScenario(
      "pool_wall", {"duration_s=14", "motor.type=hold", "motor.min_angle_rad=-1.5",
                    "motor.psi_target_rad=" + std::to_string(target)});
  const auto rows = ReadNumericCsv(r.dir + "/truth/antenna.csv");
  const double latency = r.system.sensors.ft.latency_s;
  double sum = 0, sum2 = 0;
  int n = 0, in_contact = 0;
  for (const auto& row : rows) {
    if (SimTime(row[0]) - latency < 8.0) continue;  // Approach and settling.
    sum += std::abs(row[2]);
    sum2 += row[2] * row[2];
    ++n;
    if (row[4] == 1.0) ++in_contact;
  }
  ASSERT_GT(n, 300);
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_EQ(in_contact, n);  // It keeps touching while the ROV moves along.
  // The regulator sees Γ/c with the sensor noise (0.001 N·m ↔ 0.002 rad) and
  // the servo's lag: the mean within 10 % of ψ*, the spread below 0.005 rad.
  EXPECT_NEAR(mean, target, 0.1 * target);
  EXPECT_LT(sd, 0.005);
}

TEST(Simulator, SameSeedGivesIdenticalLogs) {
  const SimRun a = RunScenario("pool_wall", {"duration_s=5"});
  std::ifstream fa(a.dir + "/haptic.csv");
  std::stringstream sa;
  sa << fa.rdbuf();
  const SimRun b = RunScenario("pool_wall", {"duration_s=5"});
  std::ifstream fb(b.dir + "/haptic.csv");
  std::stringstream sb;
  sb << fb.rdbuf();
  EXPECT_EQ(sa.str(), sb.str());
  const SimRun c = RunScenario("pool_wall", {"duration_s=5", "seed=2"});
  std::ifstream fc(c.dir + "/haptic.csv");
  std::stringstream sc;
  sc << fc.rdbuf();
  EXPECT_NE(sa.str(), sc.str());
}

TEST(Scenario, InvalidScenarioIsRefusedWithKeyAndReason) {
  Scenario s;
  config::SystemConfig c;
  std::string error;
  EXPECT_FALSE(
      LoadScenario(ScenarioPath("pool_wall"), {"duration_s=-3"}, &s, &c, &error));
  EXPECT_EQ(error, "--set duration_s=-3: duration_s: must be in [0.01, 1e+06], got -3");
  EXPECT_FALSE(LoadScenario(ScenarioPath("pool_wall"), {"motor.kind=x"}, &s, &c, &error));
  EXPECT_EQ(error, "--set motor.kind=x: motor.kind: unknown key");
  EXPECT_FALSE(
      LoadScenario(ScenarioPath("pool_wall"), {"config.rod.length_m=0"}, &s, &c, &error));
  EXPECT_EQ(error, "--set rod.length_m=0: rod.length_m: must be > 0, got 0");
}

}  // namespace
}  // namespace feeler::sim

namespace feeler::sim {
namespace {

TEST(Simulator, WallFollowingClosesTheLoopOnTheDecodedFrames) {
  const SimRun r = RunScenario("wall_follow", {"duration_s=30"});
  const auto antenna = ReadNumericCsv(r.dir + "/truth/antenna.csv");
  const auto pose = ReadNumericCsv(r.dir + "/truth/pose.csv");
  ASSERT_GT(antenna.size(), 2000u);
  // After 15 s of settling: ψ held at ψ* = 0.05 (the decoded Γ/c the loop
  // sees has σ ≈ 1.8 mrad per frame, averaged by the loop's 3 /s gain), the
  // rod in contact, the body at d* = 0.45 m from the wall x = 1 (the estimate
  // comes from the contact plane, within a few mm), moving at V along it.
  double sum = 0, sum2 = 0;
  int n = 0, in_contact = 0;
  for (const auto& a : antenna) {
    if (SimTime(a[0]) < 15.0) continue;
    sum += a[2];
    sum2 += a[2] * a[2];
    in_contact += a[4] == 1.0;
    ++n;
  }
  const double mean = sum / n, std = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.05, 0.003);
  EXPECT_LT(std, 0.005);
  EXPECT_GT(static_cast<double>(in_contact) / n, 0.95);
  double y15 = NAN, y30 = NAN, max_d_err = 0;
  for (const auto& p : pose) {
    const double t = SimTime(p[0]);
    if (t < 15.0) continue;
    if (std::isnan(y15)) y15 = p[2];
    y30 = p[2];
    max_d_err = std::max(max_d_err, std::abs((1.0 - p[1]) - 0.45));
  }
  EXPECT_LT(max_d_err, 0.015);
  EXPECT_NEAR((y30 - y15) / 15.0, 0.08, 0.01);
}

}  // namespace
}  // namespace feeler::sim

namespace feeler::sim {
namespace {

TEST(Simulator, ImuSpecificForceHoldsTheHeaveAcceleration) {
  // pool_wall descends from 0.5 to 0.9 m between its passes. The IMU's
  // vertical specific force minus g, integrated, must follow the true heave
  // velocity (from truth/pose.csv). Noise: σ_a = 0.02 m/s² per 100 Hz sample
  // gives σ ≈ 0.02 · √(0.01 · 6 s) ≈ 5 mm/s after 6 s, plus the bias walk
  // (1e-4 m/s³ over 6 s, negligible): bound 0.02 m/s, while the descent
  // peaks near 0.4 · ω / e ≈ 0.29 m/s (ω = 2 /s).
  const SimRun r = RunScenario("pool_wall", {"seed=2"});
  const auto pose = ReadNumericCsv(r.dir + "/truth/pose.csv");
  const auto imu = ReadNumericCsv(r.dir + "/imu.csv");
  ASSERT_GT(pose.size(), 1000u);
  // True heave velocity at the pose instants (central differences).
  std::vector<double> t, vz;
  for (size_t i = 1; i + 1 < pose.size(); ++i) {
    t.push_back(SimTime(pose[i][0]));
    vz.push_back((pose[i + 1][3] - pose[i - 1][3]) /
                 (SimTime(pose[i + 1][0]) - SimTime(pose[i - 1][0])));
  }
  size_t peak = 0;
  for (size_t i = 0; i < vz.size(); ++i)
    if (std::abs(vz[i]) > std::abs(vz[peak])) peak = i;
  ASSERT_GT(std::abs(vz[peak]), 0.1);
  const double t0 = t[peak] - 2.0, t1 = t[peak] + 4.0;
  double v = NAN, max_err = 0;
  size_t k = 0;
  for (size_t j = 1; j < imu.size(); ++j) {
    const double ti = SimTime(imu[j][0]);
    if (ti < t0) continue;
    if (ti > t1) break;
    while (k + 2 < t.size() && t[k + 1] <= ti) ++k;
    const double w = (ti - t[k]) / (t[k + 1] - t[k]);
    const double v_true = (1 - w) * vz[k] + w * vz[k + 1];
    if (std::isnan(v)) v = v_true;  // start from the true velocity
    // Trapezoidal rule: its error over the descent is O(dt²) (the rectangle
    // rule's, dt/2 times the change of z̈, would be ≈ 8 mm/s).
    v += (0.5 * (imu[j][6] + imu[j - 1][6]) - 9.81) * (ti - SimTime(imu[j - 1][0]));
    max_err = std::max(max_err, std::abs(v - v_true));
  }
  EXPECT_LT(max_err, 0.02);
}

}  // namespace
}  // namespace feeler::sim
