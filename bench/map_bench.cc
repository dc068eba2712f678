// Wall mapping throughput and memory, and the map's accuracy on the shipped
// scenarios. Inputs: a simulated log with the synthetic contact measurement
// model of test/mapping/sim_contacts.h (σ 1.0/0.7/0.5 mm).
//
//   ./build/bench/feeler_bench --benchmark_filter='Map(Fuse|Carve|Memory)'
//   ./build/bench/feeler_bench --benchmark_filter=MapScenario   # accuracy figures
//
// MapFuseContacts: contacts fused per second (information-form voxel fusion
// plus the occupied update of the octree). MapCarveRodSamples: rod samples
// carved into the octree per second (ray keys base → bend → tip). MapMemory:
// bytes per m² of swept wall after a whole pool_wall run (OcTree::memoryUsage
// and the fused cloud as stored, FusedPoint and PCD record).
#include <benchmark/benchmark.h>

#include <cstdio>
#include <filesystem>
#include <map>
#include <string>

#include "../test/mapping/sim_contacts.h"
#include "feeler/evaluation/map_metrics.h"
#include "feeler/mapping/wall_map.h"

namespace {

using feeler::evaluation::EvaluateMap;
using feeler::evaluation::MapMetrics;
using feeler::evaluation::MetricsOptions;
using feeler::mapping::WallMap;
using feeler::mapping::testing::MakeSimContacts;
using feeler::mapping::testing::SimContacts;

// Simulated once per (scenario, duration) and kept for the process.
const SimContacts& Inputs(const std::string& scenario, const std::string& duration) {
  // The simulated logs are removed when the process ends.
  struct Cache : std::map<std::string, SimContacts> {
    ~Cache() {
      for (const auto& [key, in] : *this)
        if (!in.dir.empty()) std::filesystem::remove_all(in.dir);
    }
  };
  static Cache cache;
  const std::string key = scenario + "/" + duration;
  auto it = cache.find(key);
  if (it == cache.end()) {
    std::vector<std::string> overrides;
    if (!duration.empty()) overrides.push_back("duration_s=" + duration);
    it = cache.emplace(key, MakeSimContacts(scenario, overrides, 7)).first;
    if (!it->second.error.empty())
      std::fprintf(stderr, "%s: %s\n", key.c_str(), it->second.error.c_str());
  }
  return it->second;
}

void BM_MapFuseContacts(benchmark::State& state) {
  const SimContacts& in = Inputs("pool_wall", "");
  for (auto _ : state) {
    WallMap map;
    for (const auto& c : in.contacts) map.AddContact(c);
    benchmark::DoNotOptimize(map.Summary().fused_points);
  }
  state.SetItemsProcessed(state.iterations() * in.contacts.size());
}
BENCHMARK(BM_MapFuseContacts)->Unit(benchmark::kMillisecond);

void BM_MapCarveRodSamples(benchmark::State& state) {
  const SimContacts& in = Inputs("pool_wall", "");
  for (auto _ : state) {
    WallMap map;
    for (const auto& s : in.samples) map.AddRodSample(s);
    benchmark::DoNotOptimize(map.octree_memory_bytes());
  }
  state.SetItemsProcessed(state.iterations() * in.samples.size());
}
BENCHMARK(BM_MapCarveRodSamples)->Unit(benchmark::kMillisecond);

WallMap BuildMap(const SimContacts& in, MapMetrics* metrics) {
  WallMap map;
  for (const auto& s : in.samples) map.AddRodSample(s);
  for (const auto& c : in.contacts) map.AddContact(c);
  std::string error;
  if (!map.BuildSurface(&error) ||
      !EvaluateMap(map, in.wall_ply(), MetricsOptions(), metrics, &error))
    std::fprintf(stderr, "%s\n", error.c_str());
  return map;
}

void BM_MapMemory(benchmark::State& state) {
  const SimContacts& in = Inputs("pool_wall", "");
  MapMetrics m;
  std::size_t octree = 0, points = 0;
  for (auto _ : state) {
    WallMap map = BuildMap(in, &m);
    octree = map.octree_memory_bytes();
    points = map.Summary().fused_points;
  }
  const double area = std::max(m.swept_area_m2, 1e-9);
  state.counters["swept_m2"] = m.swept_area_m2;
  state.counters["octree_B"] = octree;
  state.counters["octree_B_per_sample"] = static_cast<double>(octree) / in.samples.size();
  state.counters["octree_B_per_m2"] = octree / area;
  state.counters["cloud_pts_per_m2"] = points / area;
  state.counters["cloud_B_per_m2"] = points * sizeof(feeler::mapping::FusedPoint) / area;
  // map.pcd: 14 fields of 4 bytes per point.
  state.counters["pcd_B_per_m2"] = points * 56.0 / area;
}
BENCHMARK(BM_MapMemory)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_MapScenario(benchmark::State& state, const std::string& scenario) {
  const SimContacts& in = Inputs(scenario, "");
  MapMetrics m;
  for (auto _ : state) BuildMap(in, &m);
  std::printf("%s: %zu contacts; %s\n", scenario.c_str(), in.contacts.size(),
              m.BriefReport().c_str());
  state.counters["rms_mm"] = m.rms_m * 1e3;
  state.counters["p95_mm"] = m.p95_m * 1e3;
  state.counters["max_mm"] = m.max_m * 1e3;
  state.counters["complete_pct"] = m.completeness * 100;
  state.counters["occ_on"] = m.occupied_on_wall;
  state.counters["occ_off"] = m.occupied_off_wall;
  state.counters["free_inside"] = m.free_inside_wall;
  state.counters["free_touch"] = m.free_touching_wall;
}
BENCHMARK_CAPTURE(BM_MapScenario, pool_wall, std::string("pool_wall"))->Iterations(1);
BENCHMARK_CAPTURE(BM_MapScenario, corner, std::string("corner"))->Iterations(1);
BENCHMARK_CAPTURE(BM_MapScenario, pillar, std::string("pillar"))->Iterations(1);
BENCHMARK_CAPTURE(BM_MapScenario, corrugated, std::string("corrugated"))->Iterations(1);

}  // namespace
