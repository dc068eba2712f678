// Test helper: a shipped scenario simulated into a temporary log directory
// (removed with the run), through pipeline::SimulateScenario so that the
// closed-loop scenarios run too.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "common/temp_dir.h"
#include "feeler/config/system_config.h"
#include "feeler/pipeline/simulate_scenario.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace feeler::testing {

/// data/scenarios/`name`.yaml of the source tree.
inline std::string ScenarioPath(const std::string& name) {
  return std::string(FEELER_SOURCE_DIR) + "/data/scenarios/" + name + ".yaml";
}

struct ScenarioRun {
  sim::Scenario scenario;
  config::SystemConfig
      system;  ///< As loaded (the scenario's config.* overrides applied).
  sim::SimulationSummary summary;
  std::shared_ptr<TempDir> log;  ///< The log directory; removed with the last copy.
  std::string dir;               ///< log->str().
  bool ok = false;
  std::string error;
};

/// Loads and simulates `name` with `overrides` (scenario keys, `config.KEY`);
/// ok = false with `error` on any error (the caller asserts: no gtest here, so
/// that the benchmarks can use it too).
inline ScenarioRun RunScenario(const std::string& name,
                               const std::vector<std::string>& overrides = {}) {
  ScenarioRun r;
  if (!sim::LoadScenario(ScenarioPath(name), overrides, &r.scenario, &r.system,
                         &r.error)) {
    r.error = name + ": " + r.error;
    return r;
  }
  r.log = std::make_shared<TempDir>("sim_" + name);
  r.dir = r.log->str();
  sim::SimulationOptions o;
  o.output_dir = r.dir;
  o.scenario_dir = sim::ScenarioDirectory(ScenarioPath(name));
  r.ok = pipeline::SimulateScenario(r.scenario, r.system, o, &r.summary);
  if (!r.ok) r.error = name + ": " + r.summary.error;
  return r;
}

/// RunScenario once per scenario and overrides for the whole test executable:
/// the run is kept (its log directory too) until the executable exits. Tests
/// must not change the log; copy it first.
inline const ScenarioRun& Simulated(const std::string& name,
                                    const std::vector<std::string>& overrides = {}) {
  static std::map<std::string, ScenarioRun> runs;
  std::string key = name;
  for (const std::string& s : overrides) key += "|" + s;
  auto it = runs.find(key);
  if (it == runs.end()) it = runs.emplace(key, RunScenario(name, overrides)).first;
  return it->second;
}

}  // namespace feeler::testing
