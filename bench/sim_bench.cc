// Simulated seconds per wall-clock second for the shipped scenarios on one core
// (physics at 1 kHz, every sensor, the log and truth written to a scratch dir).
//
//   ./build/bench/feeler_bench --benchmark_filter=Simulate \
//       --benchmark_out=bench_sim.json --benchmark_out_format=json
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <filesystem>

#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace {

std::string ScenarioPath(const char* name) {
  return std::string(FEELER_SOURCE_DIR) + "/data/scenarios/" + name + ".yaml";
}

// The shipped scenario at `path`; false (the benchmark skipped with the
// loader's message) if it does not load.
bool Load(benchmark::State& state, const std::string& path,
          feeler::sim::Scenario* scenario, feeler::config::SystemConfig* system) {
  std::string error;
  if (feeler::sim::LoadScenario(path, {}, scenario, system, &error)) return true;
  state.SkipWithError(error.c_str());
  return false;
}

void BM_Simulate(benchmark::State& state, const char* name) {
  const std::string path = ScenarioPath(name);
  feeler::sim::Scenario scenario;
  feeler::config::SystemConfig system;
  if (!Load(state, path, &scenario, &system)) return;
  feeler::sim::SimulationOptions options;
  options.output_dir = (std::filesystem::temp_directory_path() /
                        ("feeler_bench_sim_" + std::to_string(::getpid())))
                           .string();
  options.scenario_dir = feeler::sim::ScenarioDirectory(path);
  double simulated = 0;
  for (auto _ : state) {
    feeler::sim::SimulationSummary summary;
    if (!feeler::sim::Simulate(scenario, system, options, &summary)) {
      state.SkipWithError(summary.error.c_str());
      break;
    }
    simulated += summary.simulated_s;
  }
  std::filesystem::remove_all(options.output_dir);
  state.counters["sim_s_per_s"] =
      benchmark::Counter(simulated, benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_Simulate, pool_wall, "pool_wall")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Simulate, bench_air_chirp, "bench_air_chirp")
    ->Unit(benchmark::kMillisecond);

// The physics and sensors alone: sim::Simulator stepped in process with no
// listener (nothing formatted or written).
void BM_SimulatorStep(benchmark::State& state, const char* name) {
  const std::string path = ScenarioPath(name);
  feeler::sim::Scenario scenario;
  feeler::config::SystemConfig system;
  std::string error;
  if (!Load(state, path, &scenario, &system)) return;
  double simulated = 0;
  for (auto _ : state) {
    auto sim = feeler::sim::Simulator::Create(
        scenario, system, feeler::sim::ScenarioDirectory(path), &error);
    if (!sim) {
      state.SkipWithError(error.c_str());
      break;
    }
    while (sim->Step()) {
    }
    simulated += sim->time_s();
  }
  state.counters["sim_s_per_s"] =
      benchmark::Counter(simulated, benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_SimulatorStep, pool_wall, "pool_wall")
    ->Unit(benchmark::kMillisecond);

}  // namespace
