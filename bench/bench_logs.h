// Inputs shared by the benchmarks: simulated logs (made once per process, in
// the temporary directory) and the default config.
#pragma once

#include <unistd.h>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <filesystem>
#include <map>
#include <string>
#include <system_error>
#include <utility>

#include "feeler/config/yaml_config.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace feeler::bench {

/// The CLI's heap policy (src/cli/feeler_main.cc: no mmap'd blocks, freed
/// memory kept) while a benchmark runs, glibc's defaults after; `trim_at_end`
/// returns the kept memory when it ends (else the next repetition starts on
/// the heap this one left, as the CLI's solve iterations do within one run).
class CliHeap {
 public:
  explicit CliHeap(bool trim_at_end) : trim_at_end_(trim_at_end) {
#if defined(__GLIBC__)
    mallopt(M_MMAP_MAX, 0);
    mallopt(M_TRIM_THRESHOLD, 1 << 30);
#endif
  }
  ~CliHeap() {
#if defined(__GLIBC__)
    mallopt(M_MMAP_MAX, 65536);             // DEFAULT_MMAP_MAX
    mallopt(M_TRIM_THRESHOLD, 128 * 1024);  // DEFAULT_TRIM_THRESHOLD
    if (trim_at_end_) malloc_trim(0);
#endif
  }
  CliHeap(const CliHeap&) = delete;
  CliHeap& operator=(const CliHeap&) = delete;

 private:
  bool trim_at_end_;
};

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
