// Inputs shared by the benchmarks: simulated logs (made once per process, in
// the temporary directory) and the default config.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <map>
#include <string>
#include <system_error>
#include <utility>

#include "feeler/config/yaml_config.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace feeler::bench {

/// The log of data/scenarios/SCENARIO.yaml (default seed; `duration_s` > 0
/// overrides the scenario's duration). Empty if the simulation failed.
inline const std::string& SimulatedLog(const std::string& scenario,
                                       double duration_s = 0.0) {
  // Removed when the process ends.
  struct Logs : std::map<std::pair<std::string, double>, std::string> {
    ~Logs() {
      std::error_code ec;
      for (const auto& entry : *this)
        if (!entry.second.empty()) std::filesystem::remove_all(entry.second, ec);
    }
  };
  static Logs logs;
  auto [it, inserted] = logs.try_emplace({scenario, duration_s});
  if (!inserted) return it->second;
  const std::string path =
      std::string(FEELER_SOURCE_DIR) + "/data/scenarios/" + scenario + ".yaml";
  sim::Scenario sc;
  config::SystemConfig sys;
  std::string error;
  if (!sim::LoadScenario(path, {}, &sc, &sys, &error)) return it->second;
  if (duration_s > 0) sc.duration_s = duration_s;
  sim::SimulationOptions o;
  o.output_dir = (std::filesystem::temp_directory_path() /
                  ("feeler_bench_" + scenario + "_" + std::to_string(int(duration_s)) +
                   "_" + std::to_string(::getpid())))
                     .string();
  o.scenario_dir = sim::ScenarioDirectory(path);
  sim::SimulationSummary s;
  if (sim::Simulate(sc, sys, o, &s)) it->second = o.output_dir;
  return it->second;
}

/// The shipped default system config (what a user runs with).
inline config::SystemConfig DefaultConfig() {
  config::SystemConfig c;
  std::string error;
  config::LoadSystemConfig(config::DefaultConfigPath(), &c, &error);
  return c;
}

}  // namespace feeler::bench
