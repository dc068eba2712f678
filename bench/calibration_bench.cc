// The batch smoother's cost with the self-calibration states: the 40 s
// calib_wall log (IMU, motion capture, depth and its tip contacts on wall
// patches) solved with no calibration state (Arg 0) and with all five (Arg 1),
// in one solve (reconstruct solves the lever arm first without the contacts).
// Counters: the build, the solve, the poses' covariance and the calibration's
// (CalibrationProblem::Finish: the Jacobian, Σ by the Schur complement along
// the keyframe chain, the tap-clustered sandwich) in s; per iteration (the
// iteration counts differ, so the solve's total compares badly): iter_s the
// minimiser's time per linear solve, jac_per_eval_s the Jacobian's
// evaluation, linear_per_iter_s the linear solve (Ceres' own timers).
//   ./build/bench/feeler_bench --benchmark_filter='BatchSmootherCalibration' \
//       --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <string>

#include "bench_logs.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/pipeline/localise_log.h"

namespace feeler::bench {
namespace {

// The smoother's input with the contacts localised on the motion capture, as
// `reconstruct --poses batch` gives it (pipeline/reconstruct.cc).
const estimation::SmootherInput* CalibWallInput() {
  static estimation::SmootherInput in;
  static bool ok = [] {
    const std::string& dir = SimulatedLog("calib_wall");
    std::string error;
    if (dir.empty() || !estimation::ReadSmootherInput(dir, &in, &error)) return false;
    pipeline::LocaliseLogOptions lo;
    lo.log_dir = dir;
    lo.config = DefaultConfig();
    lo.on_frame = [](const contact::FrameResult& f) {
      estimation::ContactMeasurement c;
      if (estimation::ContactFromFrame(f, &c)) in.contacts.push_back(c);
    };
    pipeline::LocaliseLogSummary ls;
    return pipeline::LocaliseLog(lo, &ls);
  }();
  return ok ? &in : nullptr;
}

void BM_BatchSmootherCalibration(benchmark::State& state) {
  const estimation::SmootherInput* in = CalibWallInput();
  if (in == nullptr) {
    state.SkipWithError("no log");
    return;
  }
  estimation::BatchSmoother::Options o =
      estimation::BatchSmoother::Options::FromConfig(DefaultConfig());
  o.covariance_method =
      estimation::BatchSmoother::Options::CovarianceMethod::kBlockTridiagonal;
  o.calibration.SetStates(state.range(0) ? "all" : "none", nullptr);
  estimation::BatchSmoother smoother(o);
  estimation::BatchSmoother::Summary summary;
  for (auto _ : state) {
    if (!smoother.Solve(*in, &summary)) {
      state.SkipWithError(summary.message.c_str());
      return;
    }
  }
  state.counters["contacts"] = summary.contact_factors;
  state.counters["iterations"] = summary.iterations;
  state.counters["build_s"] = summary.build_time_s;
  state.counters["solve_s"] = summary.solve_time_s;
  state.counters["pose_cov_s"] = summary.covariance_time_s;
  state.counters["calib_cov_s"] = summary.calibration.covariance_time_s;
  // Per iteration, so that solves of different iteration counts compare:
  // the minimiser's time (the solve less Ceres' pre- and postprocessing) per
  // linear solve (one per iteration, successful or not), the Jacobian's
  // evaluation per evaluation and the linear solve per solve.
  const double minimiser_s = summary.solve_time_s - summary.preprocess_time_s;
  if (summary.linear_solves > 0) {
    state.counters["iter_s"] = minimiser_s / summary.linear_solves;
    state.counters["linear_per_iter_s"] =
        summary.linear_solver_time_s / summary.linear_solves;
  }
  if (summary.jacobian_evaluations > 0)
    state.counters["jac_per_eval_s"] =
        summary.jacobian_time_s / summary.jacobian_evaluations;
  state.counters["preprocess_s"] = summary.preprocess_time_s;
  state.counters["linear_solves"] = summary.linear_solves;
}
BENCHMARK(BM_BatchSmootherCalibration)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace feeler::bench
