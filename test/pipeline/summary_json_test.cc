// summary.json of `reconstruct` and `identify` is valid JSON whatever the log
// path: quotes, backslashes and non-ASCII characters are escaped or written
// as UTF-8, and the path reads back exactly.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "common/reconstruct_run.h"
#include "feeler/evaluation/reconstruction_evaluation.h"
#include "feeler/io/log_directory.h"
#include "feeler/pipeline/decode_log.h"
#include "feeler/pipeline/identify_log.h"
#include "feeler/pipeline/reconstruct.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace feeler::pipeline {
namespace {
namespace fs = std::filesystem;

// A directory name with a double quote, a backslash, a single quote, a tab
// and non-ASCII letters (UTF-8: ü, 東京, the minus sign).
const char kAwkwardName[] = "log \"quoted\" back\\slash it's\tü 東京 −1";

std::string ScenarioPath(const std::string& name) {
  return std::string(FEELER_SOURCE_DIR) + "/data/scenarios/" + name + ".yaml";
}

// A scratch directory removed at the end of the test.
struct ScratchDir {
  explicit ScratchDir(const std::string& tag)
      : path((fs::temp_directory_path() /
              ("feeler_json_" + tag + "_" + std::to_string(::getpid())))
                 .string()) {
    fs::remove_all(path);
  }
  ~ScratchDir() { fs::remove_all(path); }
  std::string path;
};

// Simulates `scenario` (with `overrides`) into `dir`; the system config used.
config::SystemConfig SimulateInto(const std::string& scenario,
                                  const std::vector<std::string>& overrides,
                                  const std::string& dir) {
  sim::Scenario s;
  config::SystemConfig system;
  std::string error;
  EXPECT_TRUE(sim::LoadScenario(ScenarioPath(scenario), overrides, &s, &system, &error))
      << error;
  sim::SimulationOptions o;
  o.output_dir = dir;
  o.scenario_dir = sim::ScenarioDirectory(ScenarioPath(scenario));
  sim::SimulationSummary summary;
  EXPECT_TRUE(sim::Simulate(s, system, o, &summary)) << summary.error;
  system.medium = s.medium;
  return system;
}

// Parses the file; a parse error fails the test with nlohmann's message.
nlohmann::json ReadJson(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f.good()) << path;
  try {
    return nlohmann::json::parse(f);
  } catch (const nlohmann::json::parse_error& e) {
    ADD_FAILURE() << path << ": " << e.what();
    return nullptr;
  }
}

TEST(ReconstructSummaryJson, AwkwardLogPathIsValidJsonAndReadsBackExactly) {
  ScratchDir scratch("reconstruct");
  const std::string log = (fs::path(scratch.path) / kAwkwardName).string();
  const std::string out = (fs::path(scratch.path) / "out").string();
  SimulateInto("pool_wall", {"duration_s=12"}, log);

  // With the evaluation, so that the nested accuracy block is written too.
  const testing::ReconstructRun r = testing::ReconstructEvaluated(log, out);
  ASSERT_TRUE(r.ok) << r.error;
  const ReconstructSummary& summary = r.summary;

  nlohmann::json j = ReadJson(out + "/summary.json");
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j["log"].get<std::string>(), log);
  EXPECT_EQ(j["contacts"].get<int64_t>(), summary.contacts);
  EXPECT_EQ(j["frames"]["decoded"].get<int64_t>(), summary.localise.decoded);
  ASSERT_TRUE(j.contains("accuracy"));
  EXPECT_EQ(j["accuracy"]["contact_error_by"].size(), 3u);
}

TEST(IdentifySummaryJson, AwkwardLogPathIsValidJsonAndReadsBackExactly) {
  ScratchDir scratch("identify");
  const std::string log = (fs::path(scratch.path) / kAwkwardName).string();
  const std::string out = (fs::path(scratch.path) / "out").string();
  const config::SystemConfig system =
      SimulateInto("bench_air_chirp", {"duration_s=10"}, log);

  IdentifyLogOptions o;
  o.log_dir = log;
  o.output_dir = out;
  o.config = system;
  o.identify.band_min_rad_s = 3.0;  // 0.5 Hz, the chirp's start
  IdentifyLogSummary summary;
  ASSERT_TRUE(IdentifyLog(o, &summary)) << summary.error;

  nlohmann::json j = ReadJson(out + "/summary.json");
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j["log"].get<std::string>(), log);
  EXPECT_EQ(j["system"].get<std::string>(), "rod");
  EXPECT_EQ(j["warnings"].size(), summary.result.warnings.size());
}

}  // namespace
}  // namespace feeler::pipeline
