// The simulator stepped in process (sim::Simulator): the same samples as the
// written log, the end of a scenario, errors at creation.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include "common/numeric_csv.h"
#include "common/scenario_run.h"
#include "feeler/sim/simulator.h"

namespace feeler::sim {
namespace {

// Collects what the simulator produces, in process.
struct Collector : SimulationListener {
  std::vector<std::pair<int64_t, std::string>> haptic;
  std::vector<AntennaTruth> truth;
  int64_t commands = 0, mocap = 0, imu = 0, depth = 0, true_poses = 0;
  void OnHaptic(int64_t stamp_ns, const char* frame, const AntennaTruth& t) override {
    haptic.emplace_back(stamp_ns, frame);
    truth.push_back(t);
  }
  void OnMotorCommand(int64_t, int, int) override { ++commands; }
  void OnMocap(int64_t, const Eigen::Vector3d&, const Eigen::Quaterniond&) override {
    ++mocap;
  }
  void OnImu(int64_t, const Eigen::Vector3d&, const Eigen::Vector3d&) override { ++imu; }
  void OnDepth(int64_t, double) override { ++depth; }
  void OnTruePose(int64_t, const Eigen::Isometry3d&) override { ++true_poses; }
};

TEST(Simulator, SteppingInProcessGivesExactlyTheWrittenLog) {
  const testing::ScenarioRun r =
      testing::RunScenario("pool_wall", {"duration_s=4", "seed=9"});
  ASSERT_TRUE(r.ok);
  std::string error;
  auto sim =
      Simulator::Create(r.scenario, r.system,
                        ScenarioDirectory(testing::ScenarioPath("pool_wall")), &error);
  ASSERT_NE(sim, nullptr) << error;
  Collector c;
  sim->AddListener(&c);
  int64_t steps = 0;
  while (sim->Step()) ++steps;
  EXPECT_TRUE(sim->error().empty()) << sim->error();
  EXPECT_EQ(steps, sim->steps_total());
  EXPECT_FALSE(sim->Step());  // the scenario has ended
  EXPECT_NEAR(sim->time_s(), 4.0, 1e-9);
  // Same seed, same samples: every haptic row of the file, byte for byte.
  std::ifstream f(r.dir + "/haptic.csv");
  std::string line;
  std::getline(f, line);
  size_t k = 0;
  for (; std::getline(f, line); ++k) {
    ASSERT_LT(k, c.haptic.size());
    EXPECT_EQ(line, std::to_string(c.haptic[k].first) + "," + c.haptic[k].second);
  }
  EXPECT_EQ(k, c.haptic.size());
  EXPECT_EQ(static_cast<int64_t>(c.haptic.size()), r.summary.haptic_frames);
  EXPECT_EQ(c.mocap, r.summary.mocap_samples);
  EXPECT_EQ(c.imu, r.summary.imu_samples);
  EXPECT_EQ(c.depth, r.summary.depth_samples);
  EXPECT_GT(c.commands, 0);
  EXPECT_GE(c.true_poses, c.mocap);
  // The truth handed to the listener is the truth written.
  const auto rows = testing::ReadNumericCsv(r.dir + "/truth/antenna.csv");
  ASSERT_EQ(rows.size(), c.truth.size());
  for (size_t i = 0; i < rows.size(); i += 37) {
    EXPECT_NEAR(rows[i][2], c.truth[i].psi_rad, 1e-9 * (1 + std::abs(rows[i][2])));
    EXPECT_EQ(rows[i][4] == 1.0, c.truth[i].contact);
  }
}

TEST(Simulator, OpenLoopSimulateRefusesAClosedLoopScenario) {
  Scenario s;
  config::SystemConfig c;
  std::string error;
  ASSERT_TRUE(LoadScenario(testing::ScenarioPath("wall_follow"), {"duration_s=1"}, &s, &c,
                           &error))
      << error;
  testing::TempDir dir("sim_refuse");
  SimulationOptions o;
  o.output_dir = dir.str();
  SimulationSummary summary;
  EXPECT_FALSE(Simulate(s, c, o, &summary));
  EXPECT_NE(summary.error.find("pipeline::SimulateScenario"), std::string::npos)
      << summary.error;
}

TEST(Simulator, InvalidWallIsRefusedByCreate) {
  Scenario s;
  config::SystemConfig c;
  std::string error;
  ASSERT_TRUE(LoadScenario(testing::ScenarioPath("mesh_wall"),
                           {"wall.mesh.file=no_such_wall.ply"}, &s, &c, &error))
      << error;
  EXPECT_EQ(Simulator::Create(s, c, ScenarioDirectory(testing::ScenarioPath("mesh_wall")),
                              &error),
            nullptr);
  EXPECT_NE(error.find("wall: mesh.file: cannot find 'no_such_wall.ply'"),
            std::string::npos)
      << error;
}

}  // namespace
}  // namespace feeler::sim
