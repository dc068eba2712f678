// Physics checks of the simulator against its own ground truth and the model.
#include "feeler/sim/simulator.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "feeler/io/log_directory.h"
#include "feeler/model/rod_dynamics.h"
#include "feeler/sensors/haptic_decoder.h"
#include "feeler/sim/scenario.h"

namespace feeler::sim {
namespace {
namespace fs = std::filesystem;

std::string ScenarioPath(const std::string& name) {
  return std::string(FEELER_SOURCE_DIR) + "/data/scenarios/" + name + ".yaml";
}

// Rows of a numeric CSV with a header (NaN allowed).
std::vector<std::vector<double>> ReadCsv(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::vector<double> r;
    std::stringstream ss(line);
    std::string f;
    while (std::getline(ss, f, ',')) r.push_back(f == "nan" ? NAN : std::stod(f));
    rows.push_back(r);
  }
  return rows;
}

struct SimRun {
  Scenario scenario;
  config::SystemConfig system;
  std::string dir;
  SimulationSummary summary;
};

SimRun RunScenario(const std::string& name,
                   const std::vector<std::string>& overrides = {}) {
  SimRun r;
  std::string error;
  EXPECT_TRUE(LoadScenario(ScenarioPath(name), overrides, &r.scenario, &r.system, &error))
      << error;
  r.dir = (fs::temp_directory_path() /
           ("feeler_sim_" + name + "_" + std::to_string(::getpid())))
              .string();
  fs::remove_all(r.dir);
  SimulationOptions o;
  o.output_dir = r.dir;
  o.scenario_dir = ScenarioDirectory(ScenarioPath(name));
  EXPECT_TRUE(Simulate(r.scenario, r.system, o, &r.summary)) << r.summary.error;
  return r;
}

// Decoded Γ per haptic stamp, with the config's decoder.
std::vector<std::pair<int64_t, double>> DecodedGamma(const SimRun& r) {
  io::LogInfo info;
  info.directory = r.dir;
  io::HapticStream s;
  std::string error;
  EXPECT_TRUE(s.Open(info, &error)) << error;
  sensors::HapticDecoder d(sensors::HapticDecoder::Options::FromConfig(r.system));
  io::RejectionLog rej;
  io::HapticRow row;
  std::vector<std::pair<int64_t, double>> out;
  sensors::HapticSample hs;
  while (s.Next(&row, &rej)) {
    EXPECT_EQ(d.Push(row.stamp_ns, row.data), sensors::FrameError::kNone);
    while (d.Pop(&hs)) out.emplace_back(hs.stamp_ns, hs.gamma());
  }
  EXPECT_TRUE(d.Finish(&error)) << error;
  while (d.Pop(&hs)) out.emplace_back(hs.stamp_ns, hs.gamma());
  EXPECT_EQ(rej.total(), 0);
  return out;
}

TEST(Simulator, PoolWallContactsLieOnTheWallAndNeverBehindIt) {
  const SimRun r = RunScenario("pool_wall");
  const auto rows = ReadCsv(r.dir + "/truth/antenna.csv");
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
  const auto truth = ReadCsv(r.dir + "/truth/antenna.csv");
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
  const auto truth = ReadCsv(r.dir + "/truth/pose.csv");
  const auto mocap = ReadCsv(r.dir + "/mocap.csv");
  const double latency = r.system.sensors.mocap.latency_s;
  // Truth is written at the mocap instants, so stamps match exactly.
  std::map<int64_t, const std::vector<double>*> by_stamp;
  for (const auto& t : truth) by_stamp[static_cast<int64_t>(t[0])] = &t;
  double sum2 = 0;
  int n = 0;
  for (const auto& m : mocap) {
    const int64_t t_true = static_cast<int64_t>(m[0]) - std::llround(latency * 1e9);
    auto it = by_stamp.lower_bound(t_true - 1000);
    ASSERT_NE(it, by_stamp.end());
    ASSERT_LE(std::abs(it->first - t_true), 1000);
    for (int a = 1; a <= 3; ++a) sum2 += std::pow(m[a] - (*it->second)[a], 2);
    n += 3;
    EXPECT_FALSE(m[0] * 1e-9 - latency >= 10.0 && m[0] * 1e-9 - latency < 12.0);
  }
  const double sd = std::sqrt(sum2 / n);
  // ~20000 samples: the sample std is within ±3 % of σ = 1 mm at 99.9 %.
  EXPECT_NEAR(sd, r.system.sensors.mocap.noise_std_m,
              0.03 * r.system.sensors.mocap.noise_std_m);
  EXPECT_EQ(r.summary.mocap_dropped, 200);  // 2 s at 100 Hz.
}

TEST(Simulator, FreeRodRingsDownAtTheModelsFirstNaturalFrequency) {
  const SimRun r = RunScenario("bench_air_chirp", {"duration_s=6"});
  const auto gamma = DecodedGamma(r);
  model::RodDynamics rod(r.system.rod, r.system.tip, r.scenario.effects.model,
                         r.system.fluid_density());
  // Released at t = 2 s; zero crossings of Γ from 2.1 s to 5 s.
  const double latency = r.system.sensors.ft.latency_s;
  std::vector<double> crossings;
  for (size_t i = 1; i < gamma.size(); ++i) {
    const double t0 = gamma[i - 1].first * 1e-9 - latency,
                 t1 = gamma[i].first * 1e-9 - latency;
    if (t0 < 2.1 || t1 > 5.0) continue;
    const double g0 = gamma[i - 1].second, g1 = gamma[i].second;
    if ((g0 < 0) != (g1 < 0)) crossings.push_back(t0 + (t1 - t0) * g0 / (g0 - g1));
  }
  ASSERT_GT(crossings.size(), 20u);
  const double period =
      2.0 * (crossings.back() - crossings.front()) / (crossings.size() - 1);
  const double omega = 2 * M_PI / period;
  // Damped frequency ω_n √(1 − ζ²) with ζ = 0.01 differs from ω_n by 5e-5;
  // zero crossings interpolated at 77 Hz over ~17 periods: ±1 %.
  EXPECT_NEAR(omega, rod.natural_frequency_rad_s(), 0.01 * rod.natural_frequency_rad_s());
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
