// Haptic frames decoded per second on one core: parse + validate the 45-char
// frame, volts → wrench (6×6 calibration and mounting), zeroing, ticks → angles.
//
//   ./build/bench/feeler_bench --benchmark_filter=Decode \
//       --benchmark_out=bench_decode.json --benchmark_out_format=json
#include <benchmark/benchmark.h>

#include <random>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/sensors/haptic_decoder.h"

namespace {

using feeler::sensors::FrameLimits;

std::vector<std::string> MakeFrames(size_t n) {
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> v(-5.0, 5.0);
  std::uniform_int_distribution<int> t(0, 4095);
  std::vector<std::string> frames;
  frames.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    std::array<double, 6> volts;
    for (double& x : volts) x = v(rng);
    frames.push_back(
        feeler::sensors::EncodeHapticFrame(volts, t(rng), t(rng), false, FrameLimits()));
  }
  return frames;
}

void BM_DecodeFrames(benchmark::State& state) {
  const std::vector<std::string> frames = MakeFrames(1 << 16);
  auto options =
      feeler::sensors::HapticDecoder::Options::FromConfig(feeler::config::SystemConfig());
  feeler::sensors::HapticDecoder decoder(options);
  feeler::sensors::HapticSample s;
  double sink = 0.0;
  int64_t stamp = 0;
  for (auto _ : state) {
    for (const std::string& f : frames) {
      decoder.Push(++stamp, f);
      while (decoder.Pop(&s)) sink += s.wrench_A[5];
    }
  }
  benchmark::DoNotOptimize(sink);
  state.SetItemsProcessed(state.iterations() * frames.size());
  state.counters["frames_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations() * frames.size()),
                         benchmark::Counter::kIsRate);
}
BENCHMARK(BM_DecodeFrames)->Unit(benchmark::kMillisecond);

void BM_ParseFrameOnly(benchmark::State& state) {
  const std::vector<std::string> frames = MakeFrames(1 << 16);
  feeler::sensors::RawHapticFrame raw;
  int64_t sink = 0;
  for (auto _ : state) {
    for (const std::string& f : frames) {
      feeler::sensors::ParseHapticFrame(f, FrameLimits(), &raw);
      sink += raw.ticks1;
    }
  }
  benchmark::DoNotOptimize(sink);
  state.SetItemsProcessed(state.iterations() * frames.size());
}
BENCHMARK(BM_ParseFrameOnly)->Unit(benchmark::kMillisecond);

}  // namespace
