// --poses window writes each solve's time to solve_ms.csv as the replay goes
// (not into summary.json), and the quantiles in summary.json are those of the
// file's times.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "../common/scenario_run.h"
#include "common/temp_dir.h"
#include "feeler/io/log_directory.h"
#include "feeler/pipeline/decode_log.h"
#include "feeler/pipeline/reconstruct.h"

namespace feeler::pipeline {
namespace {

TEST(ReconstructWindow, WritesEachSolveTimeToACsvBesideTheSummary) {
  const testing::ScenarioRun& run = testing::Simulated("pool_wall");
  ASSERT_TRUE(run.ok) << run.error;
  testing::TempDir out("window_solves");
  ReconstructOptions o;
  o.log_dir = run.dir;
  o.output_dir = out.str();
  o.write_report = false;
  o.poses = PoseMode::kWindow;
  io::LogInfo info;
  std::string error;
  ASSERT_TRUE(io::ReadLogInfo(run.dir, &info, &error)) << error;
  ASSERT_TRUE(ResolveConfig(info, "", {}, &o.config, &error)) << error;
  ReconstructSummary summary;
  ASSERT_TRUE(Reconstruct(o, &summary)) << summary.error;
  ASSERT_EQ(summary.estimator.used, PoseMode::kWindow) << summary.estimator.warning;

  std::ifstream csv(out.str() + "/solve_ms.csv");
  ASSERT_TRUE(csv) << "no solve_ms.csv";
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "keyframe_stamp_ns,solve_ms,iterations,capped");
  std::vector<double> ms;
  int64_t last_stamp = -1, capped = 0;
  while (std::getline(csv, line)) {
    std::istringstream row(line);
    std::string stamp, time, iterations, cap;
    ASSERT_TRUE(std::getline(row, stamp, ',') && std::getline(row, time, ',') &&
                std::getline(row, iterations, ',') && std::getline(row, cap))
        << line;
    EXPECT_GE(std::stoll(stamp), last_stamp) << "keyframes in replay order";
    last_stamp = std::stoll(stamp);
    ms.push_back(std::stod(time));
    capped += cap == "1";
  }
  ASSERT_EQ(static_cast<int>(ms.size()), summary.estimator.window_solves);
  EXPECT_GT(ms.size(), 600u);  // 10 Hz keyframes over 70 s.
  EXPECT_EQ(capped, summary.estimator.window_capped);

  std::ifstream js(out.str() + "/summary.json");
  const nlohmann::json j = nlohmann::json::parse(js, nullptr, false);
  ASSERT_TRUE(j.is_object());
  const nlohmann::json& e = j["estimator"];
  EXPECT_EQ(e["solve_ms_file"], "solve_ms.csv");
  EXPECT_FALSE(e.contains("solve_ms_each"));
  // The quantiles of the file's times (rank ⌊q n⌋); the file rounds to 1 µs.
  std::sort(ms.begin(), ms.end());
  const auto at = [&ms](double q) {
    return ms[std::min(ms.size() - 1, static_cast<size_t>(q * ms.size()))];
  };
  EXPECT_NEAR(e["solve_ms"]["median"].get<double>(), at(0.5), 5e-4);
  EXPECT_NEAR(e["solve_ms"]["p99"].get<double>(), at(0.99), 5e-4);
  EXPECT_NEAR(e["solve_ms"]["max"].get<double>(), ms.back(), 5e-4);
}

}  // namespace
}  // namespace feeler::pipeline
