// Estimation benchmarks: IMU preintegration per sample, the batch smoother
// over the 70 s pool_wall log and the sliding window replaying it, each
// without and with the tip contacts on wall patches (localised first with the
// motion capture, as `reconstruct` does; not timed), and the window's own
// heap over a 70 s and a 1 h replay (BM_WindowReplayMemory; run it with
// --benchmark_repetitions=1: the 1 h log takes ~1 min to make).
//   ./build/bench/feeler_bench --benchmark_filter='Preintegration|BatchSmoother|Window' \
//       --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
//       --benchmark_format=json
#include <benchmark/benchmark.h>
#include <malloc.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "bench_logs.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/estimation/imu_preintegration.h"
#include "feeler/estimation/window_estimator.h"
#include "feeler/pipeline/localise_log.h"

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

// The streams of the 70 s pool_wall log, with its tip contacts localised on
// the motion capture when `contacts`. False when the log is missing.
bool PoolWallInput(bool contacts, estimation::SmootherInput* in,
                   double duration_s = 0.0) {
  const std::string& dir = SimulatedLog("pool_wall", duration_s);
  std::string error;
  if (dir.empty() || !estimation::ReadSmootherInput(dir, in, &error) || in->imu.empty())
    return false;
  if (!contacts) return true;
  pipeline::LocaliseLogOptions lo;
  lo.log_dir = dir;
  lo.config = DefaultConfig();
  lo.on_frame = [in](const contact::FrameResult& f) {
    estimation::ContactMeasurement c;
    if (estimation::ContactFromFrame(f, &c)) in->contacts.push_back(c);
  };
  pipeline::LocaliseLogSummary ls;
  return pipeline::LocaliseLog(lo, &ls);
}

// Read the log once, then solve it per iteration (arguments: marginal
// covariances, contacts).
void BM_BatchSmootherPoolWall(benchmark::State& state) {
  estimation::SmootherInput in;
  if (!PoolWallInput(state.range(1) != 0, &in)) {
    state.SkipWithError("no log");
    return;
  }
  estimation::BatchSmoother::Options o =
      estimation::BatchSmoother::Options::FromConfig(DefaultConfig());
  o.compute_covariance = state.range(0) != 0;
  // As `reconstruct`.
  o.covariance_method =
      estimation::BatchSmoother::Options::CovarianceMethod::kBlockTridiagonal;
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
  state.counters["contacts"] = summary.contact_factors;
}
BENCHMARK(BM_BatchSmootherPoolWall)
    ->Args({0, 0})
    ->Args({1, 0})
    ->Args({1, 1})
    ->Unit(benchmark::kMillisecond);

// Replays `in` through `estimator` as it would arrive (streams merged by
// stamp), solving at every keyframe; `on_solve(summary, cpu_s)` after each
// Solve, with the thread's CPU time of the call. False
// with `*error` when a Solve fails.
// The calling thread's CPU time (s): solve times that a loaded machine's
// preemption does not inflate.
double ThreadCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

template <typename OnSolve>
bool Replay(const estimation::SmootherInput& in, estimation::WindowEstimator* estimator,
            OnSolve on_solve, std::string* error) {
  estimation::WindowEstimator::Summary summary;
  size_t i = 0, m = 0, d = 0, c = 0;
  while (i < in.imu.size() || m < in.mocap.size() || d < in.depth.size()) {
    // The contacts at their instant (before the IMU sample that covers it).
    while (c < in.contacts.size() && i < in.imu.size() &&
           in.contacts[c].t_ns <= in.imu[i].stamp_ns)
      estimator->Push(in.contacts[c++]);
    const int64_t ti = i < in.imu.size() ? in.imu[i].stamp_ns : INT64_MAX;
    const int64_t tm = m < in.mocap.size() ? in.mocap[m].stamp_ns : INT64_MAX;
    const int64_t td = d < in.depth.size() ? in.depth[d].stamp_ns : INT64_MAX;
    if (ti <= tm && ti <= td) {
      estimator->Push(in.imu[i++]);
    } else if (tm <= td) {
      estimator->Push(in.mocap[m++]);
    } else {
      estimator->Push(in.depth[d++]);
    }
    if (estimator->SolveDue()) {
      const double cpu0_s = ThreadCpuSeconds();
      if (!estimator->Solve(&summary)) {
        *error = summary.message;
        return false;
      }
      on_solve(summary, ThreadCpuSeconds() - cpu0_s);
    }
  }
  return true;
}

// The window estimator replaying the 70 s pool_wall log as it would arrive
// (streams merged by stamp), solving at every keyframe (10 Hz, 10-keyframe
// window, caps 10 iterations and 4 ms; arguments: window length, contacts).
// Counters: the time of each Solve call (median, p99, max, ms; Ceres, the
// covariances and the marginalization included), in wall-clock time and in
// the thread's CPU time (solve_cpu_*: not inflated by preemption on a loaded
// machine), its parts (median, ms: Ceres, covariances, marginalization), the
// mean number of Ceres iterations per solve, the solves that converged and
// those stopped by a cap, and the replay speed in × real time.
void BM_WindowReplayPoolWall(benchmark::State& state) {
  estimation::SmootherInput in;
  if (!PoolWallInput(state.range(1) != 0, &in)) {
    state.SkipWithError("no log");
    return;
  }
  estimation::WindowEstimator::Options o =
      estimation::WindowEstimator::Options::FromConfig(DefaultConfig());
  o.keyframe_interval_s = 0.1;
  o.window_keyframes = static_cast<int>(state.range(0));
  const double log_s =
      1e-9 * static_cast<double>(in.imu.back().stamp_ns - in.imu.front().stamp_ns);
  std::vector<double> solve_ms, solve_cpu_ms, ceres_ms, covariance_ms, marginalization_ms;
  double replay_s = 0;
  int capped = 0, converged = 0;
  double iterations = 0;
  for (auto _ : state) {
    iterations = 0;
    converged = 0;
    solve_ms.clear();
    solve_cpu_ms.clear();
    ceres_ms.clear();
    covariance_ms.clear();
    marginalization_ms.clear();
    capped = 0;
    const auto t0 = std::chrono::steady_clock::now();
    estimation::WindowEstimator estimator(o);
    std::string error;
    if (!Replay(
            in, &estimator,
            [&](const estimation::WindowEstimator::Summary& s, double cpu_s) {
              solve_ms.push_back(1e3 * s.total_time_s);
              solve_cpu_ms.push_back(1e3 * cpu_s);
              ceres_ms.push_back(1e3 * s.solve_time_s);
              covariance_ms.push_back(1e3 * s.covariance_time_s);
              marginalization_ms.push_back(1e3 * s.marginalization_time_s);
              if (s.hit_cap) ++capped;
              if (s.converged) ++converged;
              iterations += s.iterations;
            },
            &error)) {
      state.SkipWithError(error.c_str());
      return;
    }
    replay_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    benchmark::DoNotOptimize(estimator.num_keyframes());
  }
  auto median = [](std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  state.counters["ceres_median_ms"] = median(ceres_ms);
  state.counters["covariance_median_ms"] = median(covariance_ms);
  state.counters["marginalization_median_ms"] = median(marginalization_ms);
  std::sort(solve_ms.begin(), solve_ms.end());
  const size_t n = solve_ms.size();
  state.counters["solves"] = static_cast<double>(n);
  state.counters["capped"] = capped;
  state.counters["converged"] = converged;
  state.counters["iterations_mean"] = n ? iterations / static_cast<double>(n) : 0.0;
  state.counters["solve_median_ms"] = n ? solve_ms[n / 2] : 0.0;
  state.counters["solve_p99_ms"] =
      n ? solve_ms[std::min(n - 1, static_cast<size_t>(std::ceil(0.99 * n)) - 1)] : 0.0;
  state.counters["solve_max_ms"] = n ? solve_ms.back() : 0.0;
  std::sort(solve_cpu_ms.begin(), solve_cpu_ms.end());
  state.counters["solve_cpu_median_ms"] = n ? solve_cpu_ms[n / 2] : 0.0;
  state.counters["solve_cpu_p99_ms"] =
      n ? solve_cpu_ms[std::min(n - 1, static_cast<size_t>(std::ceil(0.99 * n)) - 1)]
        : 0.0;
  state.counters["solve_cpu_max_ms"] = n ? solve_cpu_ms.back() : 0.0;
  state.counters["x_real_time"] = replay_s > 0 ? log_s / replay_s : 0.0;
  state.counters["contacts"] = static_cast<double>(in.contacts.size());
}
BENCHMARK(BM_WindowReplayPoolWall)
    ->Args({10, 0})
    ->Args({10, 1})
    ->Unit(benchmark::kMillisecond);

// The window estimator's own heap over a replay of pool_wall with its
// contacts, 70 s and 1 h long (the simulated log's duration is the argument,
// s): the heap in use (glibc mallinfo2: arena and mmapped blocks) after each
// Solve less the heap before the estimator was made, its maximum and its
// value at the end (MB), and the replay speed. The inputs (read before) are
// not counted. One replay (the 1 h log takes ~1 min to simulate and localise).
void BM_WindowReplayMemory(benchmark::State& state) {
  estimation::SmootherInput in;
  if (!PoolWallInput(true, &in, static_cast<double>(state.range(0)))) {
    state.SkipWithError("no log");
    return;
  }
  estimation::WindowEstimator::Options o =
      estimation::WindowEstimator::Options::FromConfig(DefaultConfig());
  o.keyframe_interval_s = 0.1;
  const double log_s =
      1e-9 * static_cast<double>(in.imu.back().stamp_ns - in.imu.front().stamp_ns);
  auto heap_bytes = [] {
    const struct mallinfo2 mi = mallinfo2();
    return static_cast<double>(mi.uordblks + mi.hblkhd);
  };
  double peak = 0, end = 0, replay_s = 0;
  for (auto _ : state) {
    const double base = heap_bytes();
    peak = 0;
    const auto t0 = std::chrono::steady_clock::now();
    {
      estimation::WindowEstimator estimator(o);
      std::string error;
      if (!Replay(
              in, &estimator,
              [&](const estimation::WindowEstimator::Summary&, double) {
                peak = std::max(peak, heap_bytes() - base);
              },
              &error)) {
        state.SkipWithError(error.c_str());
        return;
      }
      end = heap_bytes() - base;
    }
    replay_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  state.counters["heap_peak_MB"] = peak * 1e-6;
  state.counters["heap_end_MB"] = end * 1e-6;
  state.counters["x_real_time"] = replay_s > 0 ? log_s / replay_s : 0.0;
  state.counters["contacts"] = static_cast<double>(in.contacts.size());
}
BENCHMARK(BM_WindowReplayMemory)
    ->Arg(70)
    ->Arg(3600)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace feeler::bench
