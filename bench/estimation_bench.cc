// Estimation benchmarks: IMU preintegration per sample and the batch smoother
// over the 70 s pool_wall log.
//   ./build/bench/feeler_bench --benchmark_filter='Preintegration|BatchSmoother' \
//       --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
//       --benchmark_format=json
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "bench_logs.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/estimation/imu_preintegration.h"

namespace feeler::bench {
namespace {

// One Integrate step (covariance and bias Jacobians included).
void BM_PreintegrationPerSample(benchmark::State& state) {
  estimation::ImuPreintegration pre;
  const Eigen::Vector3d w(0.01, -0.02, 0.3), f(0.1, 0.05, 9.81);
  int n = 0;
  for (auto _ : state) {
    pre.Integrate(w, f, 0.01);
    if (++n == 1000) {  // keep the interval keyframe-sized
      pre.Reset(estimation::ImuBias());
      n = 0;
    }
    benchmark::DoNotOptimize(pre.delta_p());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_PreintegrationPerSample);

// Read the log once, then solve it per iteration (with or without the
// marginal covariances).
void BM_BatchSmootherPoolWall(benchmark::State& state) {
  const std::string& dir = SimulatedLog("pool_wall");
  estimation::SmootherInput in;
  std::string error;
  if (dir.empty() || !estimation::ReadSmootherInput(dir, &in, &error)) {
    state.SkipWithError("no log");
    return;
  }
  estimation::BatchSmoother::Options o =
      estimation::BatchSmoother::Options::FromConfig(DefaultConfig());
  o.compute_covariance = state.range(0) != 0;
  estimation::BatchSmoother smoother(o);
  estimation::BatchSmoother::Summary summary;
  for (auto _ : state) {
    if (!smoother.Solve(in, &summary)) {
      state.SkipWithError(summary.message.c_str());
      return;
    }
  }
  state.counters["keyframes"] = summary.keyframes;
  state.counters["iterations"] = summary.iterations;
  state.counters["solve_s"] = summary.solve_time_s;
  state.counters["covariance_s"] = summary.covariance_time_s;
}
BENCHMARK(BM_BatchSmootherPoolWall)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace feeler::bench
