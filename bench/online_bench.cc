// The online object (pipeline::Online) on the streams of a simulated
// pool_wall run, recorded once in memory in arrival order (haptic frame
// strings, motor commands, mocap, IMU, depth):
//  - BM_OnlineFramePath: every Push, no deferred work: the cost per haptic
//    frame of decoding, detection, localisation, the pose interpolation and
//    the queue (items = haptic frames: items_per_second is frames per CPU
//    second);
//  - BM_OnlineAmortised: the same with Solve() whenever SolveDue() (the map
//    fusion and carving, the window solve at 10 Hz); counters: frame_path_us
//    and solve_us per haptic frame, deferred_ms_per_solve, pass_ms_max and
//    amortised_pct (wall) and amortised_cpu_pct (CPU), the whole per frame as
//    a share of the 13 ms frame period.
//
//   ./build/bench/feeler_bench --benchmark_filter=Online \
//       --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
//       --benchmark_out=bench_online.json --benchmark_out_format=json
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <memory>
#include <string>
#include <vector>

#include "feeler/pipeline/online.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace {

using namespace feeler;

struct Event {
  enum Kind { kHaptic, kMotor, kMocap, kImu, kDepth } kind;
  int64_t stamp_ns;
  std::string frame;
  int ticks1 = 0, ticks2 = 0;
  Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  double depth_m = 0.0;
};

struct Recorder : sim::SimulationListener {
  std::vector<Event> events;
  int frames = 0;
  void OnHaptic(int64_t t, const char* frame, const sim::AntennaTruth&) override {
    Event e{Event::kHaptic, t};
    e.frame = frame;
    events.push_back(e);
    ++frames;
  }
  void OnMotorCommand(int64_t t, int k1, int k2) override {
    Event e{Event::kMotor, t};
    e.ticks1 = k1;
    e.ticks2 = k2;
    events.push_back(e);
  }
  void OnMocap(int64_t t, const Eigen::Vector3d& p,
               const Eigen::Quaterniond& q) override {
    Event e{Event::kMocap, t};
    e.a = p;
    e.q = q;
    events.push_back(e);
  }
  void OnImu(int64_t t, const Eigen::Vector3d& w, const Eigen::Vector3d& f) override {
    Event e{Event::kImu, t};
    e.a = w;
    e.b = f;
    events.push_back(e);
  }
  void OnDepth(int64_t t, double d) override {
    Event e{Event::kDepth, t};
    e.depth_m = d;
    events.push_back(e);
  }
};

struct Streams {
  Recorder recorder;
  config::SystemConfig system;
  bool ok = false;
};

const Streams& PoolWallStreams() {
  static Streams s = [] {
    Streams r;
    sim::Scenario sc;
    std::string error;
    const std::string path =
        std::string(FEELER_SOURCE_DIR) + "/data/scenarios/pool_wall.yaml";
    if (!sim::LoadScenario(path, {"duration_s=30"}, &sc, &r.system, &error)) return r;
    auto simulator =
        sim::Simulator::Create(sc, r.system, sim::ScenarioDirectory(path), &error);
    if (!simulator) return r;
    simulator->AddListener(&r.recorder);
    while (simulator->Step()) {
    }
    r.ok = simulator->error().empty();
    return r;
  }();
  return s;
}

void Push(pipeline::Online* online, const Event& e) {
  switch (e.kind) {
    case Event::kHaptic:
      online->PushHaptic(e.stamp_ns, e.frame);
      break;
    case Event::kMotor:
      online->PushMotorCommand(e.stamp_ns, e.ticks1, e.ticks2);
      break;
    case Event::kMocap:
      online->PushMocap(e.stamp_ns, e.a, e.q);
      break;
    case Event::kImu: {
      estimation::ImuSample s;
      s.stamp_ns = e.stamp_ns;
      s.w_B_rad_s = e.a;
      s.f_B_m_s2 = e.b;
      online->PushImu(s);
      break;
    }
    case Event::kDepth:
      online->PushDepth(e.stamp_ns, e.depth_m);
      break;
  }
}

void BM_OnlineFramePath(benchmark::State& state) {
  const Streams& s = PoolWallStreams();
  if (!s.ok) return state.SkipWithError("pool_wall simulation failed");
  int64_t frames = 0;
  for (auto _ : state) {
    state.PauseTiming();
    auto online = std::make_unique<pipeline::Online>(
        pipeline::Online::Options::FromConfig(s.system));
    state.ResumeTiming();
    for (const Event& e : s.recorder.events) Push(online.get(), e);
    frames += s.recorder.frames;
    state.PauseTiming();  // construction and destruction are not the frame path
    online.reset();
    state.ResumeTiming();
  }
  // items_per_second: haptic frames per CPU second (with every other Push).
  state.SetItemsProcessed(frames);
}

void BM_OnlineAmortised(benchmark::State& state) {
  using Clock = std::chrono::steady_clock;
  const Streams& s = PoolWallStreams();
  if (!s.ok) return state.SkipWithError("pool_wall simulation failed");
  double push_s = 0, solve_s = 0, cpu_s = 0;
  int64_t frames = 0, solves = 0;
  double max_solve_s = 0;
  for (auto _ : state) {
    state.PauseTiming();
    auto holder = std::make_unique<pipeline::Online>(
        pipeline::Online::Options::FromConfig(s.system));
    pipeline::Online& online = *holder;
    state.ResumeTiming();
    const std::clock_t cpu0 = std::clock();
    for (const Event& e : s.recorder.events) {
      const Clock::time_point t0 = Clock::now();
      Push(&online, e);
      const Clock::time_point t1 = Clock::now();
      push_s += std::chrono::duration<double>(t1 - t0).count();
      if (online.SolveDue()) {
        online.Solve();
        solve_s += std::chrono::duration<double>(Clock::now() - t1).count();
      }
    }
    cpu_s += static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
    frames += s.recorder.frames;
    const pipeline::Online::Stats st = online.stats();
    solves += st.solves;
    max_solve_s = std::max(max_solve_s, st.max_solve_s);
    state.PauseTiming();
    holder.reset();
    state.ResumeTiming();
  }
  const double period_s = 1.0 / s.system.sensors.ft.rate_hz;
  state.SetItemsProcessed(frames);
  state.counters["frame_path_us"] = 1e6 * push_s / frames;
  state.counters["solve_us"] = 1e6 * solve_s / frames;
  // Deferred time (map and window) per window solve, and the longest pass.
  state.counters["deferred_ms_per_solve"] = solves ? 1e3 * solve_s / solves : 0.0;
  state.counters["pass_ms_max"] = 1e3 * max_solve_s;
  state.counters["amortised_pct"] = 100.0 * (push_s + solve_s) / frames / period_s;
  // The same in CPU time (the process's: Ceres runs on the calling thread),
  // which a loaded machine does not inflate.
  state.counters["amortised_cpu_pct"] = 100.0 * cpu_s / frames / period_s;
}

}  // namespace

BENCHMARK(BM_OnlineFramePath)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_OnlineAmortised)->Unit(benchmark::kMillisecond);
