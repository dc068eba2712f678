// Contact detection and localisation:
//  - BM_ContactEstimatorUpdate: the online path, one decoded haptic sample and
//    its pose per call (free-rod filter, detection, localisation with
//    covariance, wall estimate), on the samples of a simulated pool_wall log;
//  - BM_LocaliseLog: the offline chain over that log (decode, mocap smoother,
//    estimator, tap refinement), as simulated seconds per wall-clock second.
//
//   ./build/bench/feeler_bench --benchmark_filter=Contact\|Localise \
//       --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
//       --benchmark_out=bench_contact.json --benchmark_out_format=json
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <filesystem>
#include <vector>

#include "bench_logs.h"
#include "feeler/config/yaml_config.h"
#include "feeler/contact/contact_estimator.h"
#include "feeler/contact/log_localiser.h"
#include "feeler/pipeline/localise_log.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace {

using namespace feeler;

const std::string& PoolWallLog() { return bench::SimulatedLog("pool_wall"); }

using bench::DefaultConfig;

void BM_ContactEstimatorUpdate(benchmark::State& state) {
  const config::SystemConfig config = DefaultConfig();
  // Decoded samples with their smoothed poses, recorded from the offline chain.
  struct Input {
    sensors::HapticSample sample;
    contact::PoseEstimate pose;
  };
  std::vector<Input> inputs;
  {
    contact::PoseBuffer poses(contact::PoseBuffer::Options::FromConfig(config));
    pipeline::LocaliseLogOptions o;
    o.log_dir = PoolWallLog();
    o.config = config;
    pipeline::LocaliseLogSummary s;
    std::vector<contact::FrameResult> frames;
    o.on_frame = [&](const contact::FrameResult& f) { frames.push_back(f); };
    if (!pipeline::LocaliseLog(o, &s)) {
      state.SkipWithError(s.error.c_str());
      return;
    }
    for (const auto& f : frames) {
      if (!f.pose_valid) continue;
      Input in;
      in.sample.stamp_ns = f.stamp_ns;
      in.sample.theta1 = f.theta;
      in.sample.wrench_A[5] = f.gamma;
      in.pose.p_WB = f.rod.p_WA;  // any consistent pose: the cost does not depend on it
      inputs.push_back(in);
    }
  }
  contact::ContactEstimator estimator(config);
  size_t i = 0;
  for (auto _ : state) {
    const contact::ContactState& s = estimator.Update(inputs[i].sample, inputs[i].pose);
    benchmark::DoNotOptimize(s.point.p_WC);
    if (++i == inputs.size()) {
      i = 0;
      estimator.Reset();
    }
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ContactEstimatorUpdate);

void BM_LocaliseLog(benchmark::State& state) {
  pipeline::LocaliseLogOptions o;
  o.log_dir = PoolWallLog();
  o.config = DefaultConfig();
  int64_t contacts = 0;
  o.on_frame = [&](const contact::FrameResult& f) { contacts += f.in_contact; };
  double log_s = 0;
  for (auto _ : state) {
    pipeline::LocaliseLogSummary s;
    if (!pipeline::LocaliseLog(o, &s)) {
      state.SkipWithError(s.error.c_str());
      break;
    }
    log_s += s.log_seconds;
  }
  state.counters["realtime_factor"] =
      benchmark::Counter(log_s, benchmark::Counter::kIsRate);
  benchmark::DoNotOptimize(contacts);
}
BENCHMARK(BM_LocaliseLog)->Unit(benchmark::kMillisecond);

}  // namespace
