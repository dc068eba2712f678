// Bench the gap diagnosis (tracker issue 15, speed goal: a 70 s mission log
// over every candidate effect in ≤ 60 s on one core, median): the shipped
// pool_wall scenario at its 70 s, read and decoded once, then
// diagnosis::Diagnose from the default model over the whole catalogue with
// the progress callback on (the CLI's progress bar is fed by it). Single
// threaded; three repetitions, the median is the figure.
//
//   ./build/bench/feeler_bench --benchmark_filter=Diagnose \
//       --benchmark_out=bench_diagnosis.json --benchmark_out_format=json
#include <benchmark/benchmark.h>

#include "bench_logs.h"
#include "feeler/diagnosis/diagnose.h"
#include "feeler/diagnosis/log_data.h"

namespace {

void BM_DiagnoseMissionLog(benchmark::State& state) {
  const std::string& dir = feeler::bench::SimulatedLog("pool_wall");
  if (dir.empty()) {
    state.SkipWithError("pool_wall did not simulate");
    return;
  }
  feeler::config::SystemConfig system = feeler::bench::DefaultConfig();
  feeler::diagnosis::LogData data;
  std::string error;
  if (!feeler::diagnosis::LoadLogData(dir, feeler::io::BagTopics(), system, &data,
                                      &error)) {
    state.SkipWithError(error.c_str());
    return;
  }
  system.medium = data.info.medium;  // As the verb takes it from the log.
  feeler::diagnosis::DiagnoseOptions o;
  o.replay = feeler::diagnosis::ReplayOptions::FromConfig(system);
  int64_t updates = 0;
  o.progress = [&updates](double) { ++updates; };
  feeler::diagnosis::DiagnosisResult r;
  for (auto _ : state) {
    if (!feeler::diagnosis::Diagnose(data, system, o, &r, &error)) {
      state.SkipWithError(error.c_str());
      break;
    }
  }
  const double duration_s =
      (data.haptic.back().stamp_ns - data.haptic.front().stamp_ns) * 1e-9;
  state.counters["log_s"] = duration_s;
  state.counters["candidates"] = static_cast<double>(r.ranking.size());
  state.counters["replays"] = r.replays;
  state.counters["progress_updates"] = static_cast<double>(updates) / state.iterations();
  state.counters["significant_gap"] = r.significant_gap ? 1.0 : 0.0;
}

}  // namespace

BENCHMARK(BM_DiagnoseMissionLog)
    ->Unit(benchmark::kSecond)
    ->Iterations(1)
    ->Repetitions(3)
    ->UseRealTime();
