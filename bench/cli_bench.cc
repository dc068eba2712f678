// `feeler reconstruct LOG -o OUT --no-report` as a user runs it: a new
// process each time, so that the fixed costs a short log pays (loading the
// shared libraries, the config, the elastica tables, the surface, the exports,
// the evaluation against truth/) are all in the figure. Counters: `realtime`,
// simulated seconds of log per wall-clock second of the whole process, and
// `reported_realtime`, the factor the CLI prints (its processing time: from
// the start of the job to the outputs written, without the process start and
// the evaluation). On the 70 s pool_wall log and the same scenario run for
// 3600 s; both with truth/ (the evaluation on), as `feeler simulate` writes
// them, and the 70 s log without truth/ (a copy beside it: the evaluation
// off).
//
//   ./build/bench/feeler_bench --benchmark_filter=Cli \
//       --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
//       --benchmark_out=bench_cli.json --benchmark_out_format=json
#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <system_error>
#include <vector>

#include "bench_logs.h"

extern char** environ;

namespace {

using namespace feeler;

// Runs the CLI with `args`, its output to /dev/null; its exit status, or -1
// when it could not be started.
int RunCli(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(FEELER_CLI_PATH));
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  pid_t pid = 0;
  const int rc =
      posix_spawn(&pid, FEELER_CLI_PATH, &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) return -1;
  int status = 0;
  if (waitpid(pid, &status, 0) != pid) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// A copy of `log` without truth/ (the evaluation off), made once; empty when
// it cannot be made.
std::string WithoutTruth(const std::string& log) {
  namespace fs = std::filesystem;
  const std::string copy = log + "_no_truth";
  std::error_code ec;
  fs::remove_all(copy, ec);
  fs::create_directories(copy, ec);
  if (ec) return "";
  for (const fs::directory_entry& e : fs::directory_iterator(log, ec)) {
    if (!e.is_regular_file()) continue;
    fs::copy_file(e.path(), fs::path(copy) / e.path().filename(), ec);
    if (ec) return "";
  }
  return ec ? "" : copy;
}

void BM_ReconstructCli(benchmark::State& state, double duration_s, bool truth) {
  const std::string& simulated = bench::SimulatedLog("pool_wall", duration_s);
  const std::string log =
      truth || simulated.empty() ? simulated : WithoutTruth(simulated);
  if (log.empty()) {
    state.SkipWithError(truth ? "simulation failed" : "simulation or the copy failed");
    return;
  }
  const std::string out = log + "_cli";
  double log_seconds = 0.0, processing_seconds = 0.0;
  for (auto _ : state) {
    if (RunCli({"reconstruct", log, "-o", out, "--no-report"}) != 0) {
      state.SkipWithError("feeler reconstruct failed");
      return;
    }
    state.PauseTiming();
    std::ifstream f(out + "/summary.json");
    const nlohmann::json j = nlohmann::json::parse(f, nullptr, false);
    if (j.is_discarded() || !j.contains("log_seconds")) {
      state.SkipWithError("summary.json unreadable");
      return;
    }
    log_seconds = j["log_seconds"].get<double>();
    processing_seconds += j["processing_seconds"].get<double>();
    state.ResumeTiming();
  }
  std::error_code ec;
  std::filesystem::remove_all(out, ec);
  state.counters["realtime"] =
      benchmark::Counter(log_seconds * state.iterations(), benchmark::Counter::kIsRate);
  state.counters["reported_realtime"] =
      processing_seconds > 0 ? log_seconds * state.iterations() / processing_seconds : 0;
}
BENCHMARK_CAPTURE(BM_ReconstructCli, pool_wall_70s, 0.0, true)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_ReconstructCli, pool_wall_70s_no_truth, 0.0, false)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_ReconstructCli, pool_wall_3600s, 3600.0, true)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(3);

}  // namespace
