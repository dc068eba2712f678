// Wall::SignedDistance per query (closest point and normal included) for the
// analytic plane and cylinder, the corrugated wall (numerical closest point) and
// the shipped 9 900-triangle rough quay wall (BVH). Query points are uniform
// within 0.3 m of the surface, where the contact simulator asks.
//
//   ./build/bench/feeler_bench --benchmark_filter=Wall
#include <benchmark/benchmark.h>

#include <random>
#include <string>
#include <vector>

#include "feeler/geometry/ply_io.h"
#include "feeler/geometry/wall.h"

namespace {

using feeler::geometry::Wall;
using feeler::geometry::WallConfig;

std::vector<Eigen::Vector3d> Queries(const Eigen::Vector3d& lo,
                                     const Eigen::Vector3d& hi) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Eigen::Vector3d> q(4096);
  for (auto& p : q)
    p = lo + (hi - lo).cwiseProduct(Eigen::Vector3d(u(rng), u(rng), u(rng)));
  return q;
}

void Run(benchmark::State& state, const Wall& wall,
         const std::vector<Eigen::Vector3d>& q) {
  Eigen::Vector3d c, n;
  double sink = 0.0;
  size_t i = 0;
  for (auto _ : state) {
    sink += wall.SignedDistance(q[i], &c, &n);
    i = (i + 1) & (q.size() - 1);
  }
  benchmark::DoNotOptimize(sink);
  state.SetItemsProcessed(state.iterations());
}

std::unique_ptr<Wall> Make(const WallConfig& c) {
  std::string error;
  auto wall = feeler::geometry::MakeWall(
      c, std::string(FEELER_SOURCE_DIR) + "/data/walls", &error);
  if (!wall) std::abort();
  return wall;
}

void BM_WallSignedDistancePlane(benchmark::State& state) {
  WallConfig c;  // x = 0, facing −x.
  auto wall = Make(c);
  Run(state, *wall, Queries({-0.3, -1.5, -2.0}, {0.0, 1.5, 0.0}));
}
BENCHMARK(BM_WallSignedDistancePlane);

void BM_WallSignedDistanceCylinder(benchmark::State& state) {
  WallConfig c;
  c.type = "cylinder";
  c.cylinder.center_m = Eigen::Vector2d(0.5, 0.0);
  c.cylinder.radius_m = 0.25;
  auto wall = Make(c);
  Run(state, *wall, Queries({-0.05, -0.55, -2.0}, {1.05, 0.55, 0.0}));
}
BENCHMARK(BM_WallSignedDistanceCylinder);

void BM_WallSignedDistanceCorrugated(benchmark::State& state) {
  WallConfig c;
  c.type = "corrugated";
  auto wall = Make(c);
  Run(state, *wall, Queries({-0.3, -1.5, -2.0}, {0.0, 1.5, 0.0}));
}
BENCHMARK(BM_WallSignedDistanceCorrugated);

void BM_WallSignedDistanceShippedMesh(benchmark::State& state) {
  WallConfig c;
  c.type = "mesh";
  c.mesh.file = "rough_quay_wall.ply";  // 9 900 triangles, face at x ~ 0.
  auto wall = Make(c);
  Run(state, *wall, Queries({-0.3, -1.5, -2.0}, {0.0, 1.5, 0.0}));
}
BENCHMARK(BM_WallSignedDistanceShippedMesh);

// Near contact: within 3 cm in front of the mean face (the roughness is ±2.5 cm).
void BM_WallSignedDistanceShippedMeshNearSurface(benchmark::State& state) {
  WallConfig c;
  c.type = "mesh";
  c.mesh.file = "rough_quay_wall.ply";
  auto wall = Make(c);
  Run(state, *wall, Queries({-0.06, -1.5, -2.0}, {-0.03, 1.5, 0.0}));
}
BENCHMARK(BM_WallSignedDistanceShippedMeshNearSurface);

// The same mesh scanned triangle by triangle: what the BVH saves.
void BM_WallBruteForceShippedMesh(benchmark::State& state) {
  feeler::geometry::TriangleMesh mesh;
  std::string error;
  if (!feeler::geometry::ReadPly(
          std::string(FEELER_SOURCE_DIR) + "/data/walls/rough_quay_wall.ply", &mesh,
          &error))
    std::abort();
  const feeler::geometry::TriangleMeshBvh bvh(mesh);
  const auto q = Queries({-0.3, -1.5, -2.0}, {0.0, 1.5, 0.0});
  double sink = 0.0;
  size_t i = 0;
  for (auto _ : state) {
    sink += bvh.ClosestPointBruteForce(q[i]).squared_distance;
    i = (i + 1) & (q.size() - 1);
  }
  benchmark::DoNotOptimize(sink);
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_WallBruteForceShippedMesh);

}  // namespace
