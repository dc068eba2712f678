// Bench identification speed: `feeler identify`'s job (read + decode the log,
// resample, FFT and Welch FRFs, two transfer-function fits, ARX, write the
// results) on the simulated bench logs, and ident::Identify alone on the
// streams already in memory. Peak memory: run under /usr/bin/time -v.
//
//   ./build/bench/feeler_bench --benchmark_filter=Identify \
//       --benchmark_out=bench_ident.json --benchmark_out_format=json
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <filesystem>

#include "feeler/pipeline/identify_log.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace {
namespace fs = std::filesystem;

// Simulates the scenario once into a scratch directory.
bool MakeLog(const char* name, std::string* dir, feeler::config::SystemConfig* system,
             std::string* error) {
  const std::string path =
      std::string(FEELER_SOURCE_DIR) + "/data/scenarios/" + name + ".yaml";
  feeler::sim::Scenario scenario;
  if (!feeler::sim::LoadScenario(path, {}, &scenario, system, error)) return false;
  system->medium = scenario.medium;
  *dir = (fs::temp_directory_path() /
          ("feeler_bench_ident_" + std::string(name) + "_" + std::to_string(::getpid())))
             .string();
  feeler::sim::SimulationOptions options;
  options.output_dir = *dir;
  options.scenario_dir = feeler::sim::ScenarioDirectory(path);
  feeler::sim::SimulationSummary summary;
  if (!feeler::sim::Simulate(scenario, *system, options, &summary)) {
    *error = summary.error;
    return false;
  }
  return true;
}

void BM_IdentifyLog(benchmark::State& state, const char* name) {
  std::string dir, error;
  feeler::config::SystemConfig system;
  if (!MakeLog(name, &dir, &system, &error)) {
    state.SkipWithError(error.c_str());
    return;
  }
  feeler::pipeline::IdentifyLogOptions o;
  o.log_dir = dir;
  o.output_dir = dir + "/ident";
  o.config = system;
  int64_t frames = 0;
  for (auto _ : state) {
    feeler::pipeline::IdentifyLogSummary s;
    if (!feeler::pipeline::IdentifyLog(o, &s)) {
      state.SkipWithError(s.error.c_str());
      break;
    }
    frames += s.decode.decoded;
  }
  fs::remove_all(dir);
  state.counters["frames_per_s"] =
      benchmark::Counter(frames, benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_IdentifyLog, bench_air_chirp, "bench_air_chirp")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_IdentifyLog, bench_motor_aprbs, "bench_motor_aprbs")
    ->Unit(benchmark::kMillisecond);

// Identify() alone (no file I/O) on the streams of bench_motor_aprbs (120 s).
void BM_IdentifyStreams(benchmark::State& state) {
  std::string dir, error;
  feeler::config::SystemConfig system;
  if (!MakeLog("bench_motor_aprbs", &dir, &system, &error)) {
    state.SkipWithError(error.c_str());
    return;
  }
  feeler::io::LogInfo info;
  info.directory = dir;
  feeler::ident::BenchStreams streams;
  feeler::pipeline::DecodeLogSummary decode;
  feeler::pipeline::MotorCmdSummary commands;
  if (!feeler::pipeline::ReadBenchStreams(info, system, &streams, &decode, &commands,
                                          &error)) {
    state.SkipWithError(error.c_str());
    return;
  }
  fs::remove_all(dir);
  const feeler::ident::IdentifyOptions options;
  for (auto _ : state) {
    feeler::ident::IdentifyResult r;
    if (!feeler::ident::Identify(streams, options, &r, &error)) {
      state.SkipWithError(error.c_str());
      break;
    }
    benchmark::DoNotOptimize(r.arx.fit_validation_percent);
  }
  state.counters["frames"] = static_cast<double>(streams.stamp_ns.size());
}
BENCHMARK(BM_IdentifyStreams)->Unit(benchmark::kMillisecond);

}  // namespace
