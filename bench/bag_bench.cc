// Reading a log: events per second through LogSource from a ROS 1 bag and from
// the same log as a directory (k-way CSV merge), and writing the bag. The log
// is the simulated pool_wall scenario, made once in a scratch directory.
//
//   ./build/bench/feeler_bench --benchmark_filter='Log|Bag'
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <filesystem>

#include "feeler/io/log_convert.h"
#include "feeler/io/log_source.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace {
namespace fs = std::filesystem;

struct Fixture {
  std::string dir, bag, error;
  ~Fixture() {
    if (!dir.empty()) fs::remove_all(fs::path(dir).parent_path());
  }
};

// pool_wall simulated once, as a directory and as a bag.
const Fixture& PoolWall() {
  static Fixture f = [] {
    Fixture f;
    const fs::path root =
        fs::temp_directory_path() / ("feeler_bench_bag_" + std::to_string(::getpid()));
    const std::string path =
        std::string(FEELER_SOURCE_DIR) + "/data/scenarios/pool_wall.yaml";
    feeler::sim::Scenario scenario;
    feeler::config::SystemConfig system;
    if (!feeler::sim::LoadScenario(path, {}, &scenario, &system, &f.error)) return f;
    feeler::sim::SimulationOptions options;
    options.output_dir = (root / "log").string();
    options.scenario_dir = feeler::sim::ScenarioDirectory(path);
    feeler::sim::SimulationSummary summary;
    if (!feeler::sim::Simulate(scenario, system, options, &summary)) {
      f.error = summary.error;
      return f;
    }
    f.dir = options.output_dir;
    f.bag = (root / "log.bag").string();
    feeler::io::LogInfo info;
    info.directory = f.dir;
    feeler::io::ConvertSummary convert;
    if (!feeler::io::WriteBag(info, f.bag, feeler::io::BagTopics(), &convert, &f.error))
      f.bag.clear();
    return f;
  }();
  return f;
}

void ReadAll(benchmark::State& state, const std::string& path) {
  if (path.empty()) {
    state.SkipWithError(PoolWall().error.c_str());
    return;
  }
  int64_t events = 0;
  for (auto _ : state) {
    std::string error;
    auto source = feeler::io::OpenLog(path, feeler::io::BagTopics(), &error);
    if (!source) {
      state.SkipWithError(error.c_str());
      break;
    }
    feeler::io::LogEvent e;
    while (source->Next(&e)) ++events;
    benchmark::DoNotOptimize(e.stamp_ns);
  }
  state.counters["events_per_s"] =
      benchmark::Counter(events, benchmark::Counter::kIsRate);
  state.counters["events"] =
      benchmark::Counter(events, benchmark::Counter::kAvgIterations);
}

void BM_ReadLogBag(benchmark::State& state) { ReadAll(state, PoolWall().bag); }
void BM_ReadLogDirectory(benchmark::State& state) { ReadAll(state, PoolWall().dir); }

void BM_WriteBag(benchmark::State& state) {
  const Fixture& f = PoolWall();
  if (f.dir.empty()) {
    state.SkipWithError(f.error.c_str());
    return;
  }
  feeler::io::LogInfo info;
  info.directory = f.dir;
  const std::string out = f.bag + ".out.bag";
  int64_t events = 0;
  for (auto _ : state) {
    feeler::io::ConvertSummary summary;
    std::string error;
    if (!feeler::io::WriteBag(info, out, feeler::io::BagTopics(), &summary, &error)) {
      state.SkipWithError(error.c_str());
      break;
    }
    events += summary.total_written();
  }
  fs::remove(out);
  state.counters["events_per_s"] =
      benchmark::Counter(events, benchmark::Counter::kIsRate);
}

BENCHMARK(BM_ReadLogBag)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ReadLogDirectory)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_WriteBag)->Unit(benchmark::kMillisecond);

}  // namespace
