// The batch smoother's cost with the self-calibration states: the 40 s
// calib_wall log (IMU, motion capture, depth and its tip contacts on wall
// patches), with the heap as the CLI runs it (feeler_main.cc: no mmap, trim
// threshold 1 GiB; with glibc's defaults every large buffer the solver frees
// and allocates again comes back as fresh pages, faulted in and zeroed: the
// calibration covariance 99 -> 34 ms and the none solve 140 -> 107 ms with
// the CLI's heap, the old bench loaded, medians of 9). Every Arg runs
// estimation::SolveCalibrating, what `reconstruct --poses batch
// --calibrate X` runs (pipeline/reconstruct.cc):
//   BM_BatchSmootherCalibration/0   no calibration state (one solve);
//   BM_BatchSmootherCalibration/1   all five in one solve (the line
//       patches' turn about their line held, ApplyCalibrationSolveSettings);
//       total_solve_s its solve time. Without the re-localised passes.
//   BM_BatchSmootherCalibration/2   /1 with the solve stopped in σ units
//       (Options::calibration_stop_sigma 0.1) in place of the tolerance.
//   BM_BatchSmootherCalibration/3   /1 with the re-localised passes (the
//       contacts localised again with the observed stiffness and solved
//       again, as reconstruct does; the localisation is timed in the
//       benchmark's time, not in total_solve_s; solve_s the last pass's).
//   BM_BatchSmootherCalibrationJoint/1   all five in one solve without
//       ApplyCalibrationSolveSettings (the line patches' normals free; the
//       figures' history).
// Counters: the build, the solve, the poses' covariance and the calibration's
// (CalibrationProblem::Finish: the Jacobian, Σ by the Schur complement along
// the keyframe chain, the tap-clustered sandwich) in s; per iteration (the
// iteration counts differ, so the solve's total compares badly): iter_s the
// minimiser's time per linear solve, jac_per_eval_s the Jacobian's
// evaluation, linear_per_iter_s the linear solve (Ceres' own timers);
// minor_faults in the solve and the calibration covariance; last_step_sigma,
// step_contraction, rest_sigma: the solve's last step and predicted rest in
// σ (Summary::last_step_sigma); total_with_cov_s the solve and the
// calibration covariance.
//   ./build/bench/feeler_bench --benchmark_filter='BatchSmootherCalibration' \
//       --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <algorithm>
#include <string>
#include <vector>

#include "bench_logs.h"
#include "feeler/estimation/batch_calibration.h"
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

long MinorFaults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

void Counters(const estimation::BatchSmoother::Summary& summary, long faults,
              benchmark::State& state) {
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
  state.counters["minor_faults"] = static_cast<double>(faults);
}

estimation::BatchSmoother::Options BaseOptions() {
  estimation::BatchSmoother::Options o =
      estimation::BatchSmoother::Options::FromConfig(DefaultConfig());
  o.covariance_method =
      estimation::BatchSmoother::Options::CovarianceMethod::kBlockTridiagonal;
  return o;
}

// The contacts of the calibration bench's log localised again with
// `config` (the re-localised passes of estimation::SolveCalibrating).
bool RelocaliseCalibWall(const config::SystemConfig& config,
                         std::vector<estimation::ContactMeasurement>* contacts,
                         std::string* error) {
  pipeline::LocaliseLogOptions lo;
  lo.log_dir = SimulatedLog("calib_wall");
  lo.config = config;
  lo.on_frame = [contacts](const contact::FrameResult& f) {
    estimation::ContactMeasurement c;
    if (estimation::ContactFromFrame(f, &c)) contacts->push_back(c);
  };
  pipeline::LocaliseLogSummary ls;
  if (!pipeline::LocaliseLog(lo, &ls)) {
    *error = ls.error;
    return false;
  }
  return true;
}

void BM_BatchSmootherCalibration(benchmark::State& state) {
  const estimation::SmootherInput* in = CalibWallInput();
  if (in == nullptr) {
    state.SkipWithError("no log");
    return;
  }
  const bench::CliHeap heap(/*trim_at_end=*/true);
  estimation::BatchSmoother::Options o = BaseOptions();
  const bool all = state.range(0) != 0;
  o.calibration.SetStates(all ? "all" : "none", nullptr);
  // Arg 2: the same with the stop in σ units (Options::calibration_stop_sigma).
  if (state.range(0) == 2) o.calibration_stop_sigma = 0.1;
  // Arg 3: with the re-localised passes, as reconstruct runs them.
  estimation::RelocaliseContacts relocalise;
  if (state.range(0) == 3) relocalise = RelocaliseCalibWall;
  const config::SystemConfig system = DefaultConfig();
  estimation::CalibratingSolve cs;
  long faults = 0;
  for (auto _ : state) {
    const long f0 = MinorFaults();
    std::string error;
    if (!estimation::SolveCalibrating(o, system, *in, relocalise, &cs, &error) ||
        !cs.solved) {
      state.SkipWithError(error.empty() ? cs.summary.message.c_str() : error.c_str());
      return;
    }
    faults = MinorFaults() - f0;
  }
  Counters(cs.summary, faults, state);
  state.counters["total_solve_s"] = cs.solve_seconds;
  state.counters["passes"] = cs.passes;
  state.counters["total_with_cov_s"] =
      cs.solve_seconds + cs.summary.calibration.covariance_time_s;
  state.counters["patch_turns_held"] = cs.summary.patch_turns_held;
  state.counters["last_step_sigma"] = cs.summary.last_step_sigma;
  state.counters["step_contraction"] = cs.summary.step_contraction;
  state.counters["rest_sigma"] = cs.summary.rest_sigma;
  state.counters["final_cost"] = cs.summary.final_cost;
}
BENCHMARK(BM_BatchSmootherCalibration)
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Arg(3)
    ->Unit(benchmark::kMillisecond);

// All five states in one solve with the contacts, at the default function
// tolerance: what this bench's Arg 1 timed before (the history's figures).
void BM_BatchSmootherCalibrationJoint(benchmark::State& state) {
  const estimation::SmootherInput* in = CalibWallInput();
  if (in == nullptr) {
    state.SkipWithError("no log");
    return;
  }
  const bench::CliHeap heap(/*trim_at_end=*/true);
  estimation::BatchSmoother::Options o = BaseOptions();
  o.calibration.SetStates(state.range(0) ? "all" : "none", nullptr);
  estimation::BatchSmoother smoother(o);
  estimation::BatchSmoother::Summary summary;
  long faults = 0;
  for (auto _ : state) {
    const long f0 = MinorFaults();
    if (!smoother.Solve(*in, &summary)) {
      state.SkipWithError(summary.message.c_str());
      return;
    }
    faults = MinorFaults() - f0;
  }
  Counters(summary, faults, state);
  state.counters["final_cost"] = summary.final_cost;
}
BENCHMARK(BM_BatchSmootherCalibrationJoint)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace feeler::bench
