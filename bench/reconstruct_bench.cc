// The offline job end to end (`feeler reconstruct` without the HTML report and
// without an evaluator): read the log, decode, smooth the motion capture,
// detect and localise, refine the taps, fuse the map, carve free space, build
// the surface and write every output. Reported as simulated seconds of log per
// wall-clock second (counter `realtime`), on the 70 s pool_wall log and on the
// same scenario run for 280 s (the fixed costs — tables, surface, exports —
// weigh less on longer logs). The `_batch` variants take the poses from the
// batch smoother (a first pass over the IMU, motion capture and depth), and
// run with the CLI's heap policy (src/cli/feeler_main.cc: no mmap'd blocks,
// freed memory kept): with glibc's defaults the solver's large buffers
// (above the mmap threshold) came back as fresh pages at every solve, faulted
// in and zeroed again, which `feeler reconstruct` does not do.
//
//   ./build/bench/feeler_bench --benchmark_filter=Reconstruct \
//       --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
//       --benchmark_out=bench_reconstruct.json --benchmark_out_format=json
#include <benchmark/benchmark.h>

#include <filesystem>
#include <memory>

#include "bench_logs.h"
#include "feeler/pipeline/reconstruct.h"

namespace {

using namespace feeler;

void BM_Reconstruct(benchmark::State& state, double duration_s,
                    pipeline::PoseMode poses) {
  std::unique_ptr<bench::CliHeap> heap;
  if (poses == pipeline::PoseMode::kBatch)
    heap = std::make_unique<bench::CliHeap>(/*trim_at_end=*/false);
  const std::string& log = bench::SimulatedLog("pool_wall", duration_s);
  if (log.empty()) {
    state.SkipWithError("simulation failed");
    return;
  }
  pipeline::ReconstructOptions o;
  o.log_dir = log;
  o.config = bench::DefaultConfig();
  o.output_dir = log + "_map";
  o.write_report = false;
  o.poses = poses;
  double log_seconds = 0.0;
  for (auto _ : state) {
    pipeline::ReconstructSummary s;
    if (!pipeline::Reconstruct(o, &s)) {
      state.SkipWithError(s.error.c_str());
      return;
    }
    log_seconds = s.log_seconds;
  }
  std::error_code ec;
  std::filesystem::remove_all(o.output_dir, ec);
  state.counters["realtime"] =
      benchmark::Counter(log_seconds * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_Reconstruct, pool_wall_70s, 0.0, pipeline::PoseMode::kMocap)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Reconstruct, pool_wall_280s, 280.0, pipeline::PoseMode::kMocap)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Reconstruct, pool_wall_70s_batch, 0.0, pipeline::PoseMode::kBatch)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Reconstruct, pool_wall_280s_batch, 280.0, pipeline::PoseMode::kBatch)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
