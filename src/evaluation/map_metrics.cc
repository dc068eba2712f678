#include "feeler/evaluation/map_metrics.h"

#include <Eigen/Geometry>  // cross(): without it the call links to another library's copy.
#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <exception>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>
#include <unordered_set>
#include <utility>
#include <vector>

#include "evaluation/random_stream.h"
#include "feeler/geometry/ply_io.h"
#include "feeler/geometry/triangle_mesh.h"
#include "feeler/geometry/wall.h"

namespace feeler::evaluation {
namespace {

// Points hashed on a grid of cell `radius`: "is any point within radius of q"
// visits the 27 cells around q.
class PointGrid {
 public:
  PointGrid(std::vector<Eigen::Vector3d> points, double radius)
      : radius_(radius), points_(std::move(points)) {
    // The points by cell (in index order within one), and each cell's range
    // of them in an open-addressing table: a query looks up 27
    // cells, and a look-up here is a multiply and a probe or two (a
    // std::unordered_map's was a division by a prime and a node's pointer).
    std::vector<std::pair<int64_t, int>> keyed(points_.size());
    for (int i = 0; i < static_cast<int>(points_.size()); ++i)
      keyed[i] = {Key(Cell(points_[i])), i};
    std::sort(keyed.begin(), keyed.end());
    sorted_.resize(keyed.size());
    for (size_t i = 0; i < keyed.size(); ++i) sorted_[i] = points_[keyed[i].second];
    size_t cells = 0;
    for (size_t i = 0; i < keyed.size(); ++i)
      cells += i == 0 || keyed[i].first != keyed[i - 1].first;
    bits_ = 1;
    while ((size_t{1} << bits_) < 4 * cells) ++bits_;  // A quarter full at most.
    table_.assign(size_t{1} << bits_, Slot());
    std::vector<int> firsts;  // Of each cell: its first point.
    firsts.reserve(cells);
    for (size_t i = 0; i < keyed.size();) {
      size_t j = i + 1;
      while (j < keyed.size() && keyed[j].first == keyed[i].first) ++j;
      Slot* slot = &table_[Home(keyed[i].first)];
      while (slot->begin >= 0)
        slot = &table_[(static_cast<size_t>(slot - table_.data()) + 1) & Mask()];
      *slot = {keyed[i].first, static_cast<int>(i), static_cast<int>(j)};
      firsts.push_back(keyed[i].second);
      i = j;
    }
    // The cells with a point in one of their 27: most queries (wall samples
    // far from the tip path) end at this one look-up, a bit of a dense box
    // around the points (a hash set when the box would be large).
    if (points_.empty()) return;
    Eigen::Vector3i lo = Cell(points_[0]), hi = lo;
    for (const int first : firsts) {
      const Eigen::Vector3i c = Cell(points_[first]);
      lo = lo.cwiseMin(c);
      hi = hi.cwiseMax(c);
    }
    // In double: the cell indices of far-apart points may span most of int.
    double box_cells = 1.0;
    for (int a = 0; a < 3; ++a) box_cells *= double(hi[a]) - double(lo[a]) + 3.0;
    dense_ = box_cells <= double(kMaxDenseCells);
    if (dense_) {
      box_lo_ = lo.array() - 1;
      box_size_ = (hi - lo).array() + 3;
      // The box in metres, half a cell wider: a point outside it is outside
      // the box of cells whatever the rounding of p / radius.
      box_lo_m_ = (box_lo_.cast<double>().array() - 0.5) * radius_;
      box_hi_m_ = ((box_lo_ + box_size_).cast<double>().array() + 0.5) * radius_;
      near_bits_.assign(static_cast<size_t>(box_cells), false);
    } else {
      near_.reserve(27 * firsts.size());
    }
    for (const int first : firsts) {
      const Eigen::Vector3i c = Cell(points_[first]);
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            const Eigen::Vector3i n = c + Eigen::Vector3i(dx, dy, dz);
            if (dense_)
              near_bits_[static_cast<size_t>(BoxIndex(n))] = true;
            else
              near_.insert(Key(n));
          }
    }
  }

  bool AnyWithin(const Eigen::Vector3d& q) const {
    if (points_.empty()) return false;
    if (dense_ &&
        ((q.array() < box_lo_m_.array()).any() || (q.array() > box_hi_m_.array()).any()))
      return false;  // Most wall samples: far from every point.
    const Eigen::Vector3i c = Cell(q);
    if (dense_) {
      const Eigen::Vector3i b = c - box_lo_;
      if ((b.array() < 0).any() || (b.array() >= box_size_.array()).any()) return false;
      if (!near_bits_[static_cast<size_t>(BoxIndex(c))]) return false;
    } else if (near_.find(Key(c)) == near_.end()) {
      return false;
    }
    // q's own cell first, then those sharing a face, an edge, a corner with
    // it: a point within the radius is found sooner (the answer is the same
    // in any order).
    static const std::vector<Eigen::Vector3i> kOffsets = [] {
      std::vector<Eigen::Vector3i> o;
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) o.emplace_back(dx, dy, dz);
      std::stable_sort(o.begin(), o.end(), [](const auto& a, const auto& b) {
        return a.cwiseAbs().sum() < b.cwiseAbs().sum();
      });
      return o;
    }();
    const double r2 = radius_ * radius_;
    for (const Eigen::Vector3i& d : kOffsets) {
      const Slot* cell = Find(Key(c + d));
      if (cell == nullptr) continue;
      for (int k = cell->begin; k < cell->end; ++k)
        if ((sorted_[k] - q).squaredNorm() <= r2) return true;
    }
    return false;
  }

 private:
  Eigen::Vector3i Cell(const Eigen::Vector3d& p) const {
    return (p / radius_).array().floor().cast<int>();
  }
  // Inside the box only.
  int64_t BoxIndex(const Eigen::Vector3i& c) const {
    const Eigen::Vector3i b = c - box_lo_;
    return (int64_t{b.z()} * box_size_.y() + b.y()) * box_size_.x() + b.x();
  }
  static int64_t Key(const Eigen::Vector3i& c) {
    return ((int64_t{c.x()} & 0x1FFFFF) << 42) | ((int64_t{c.y()} & 0x1FFFFF) << 21) |
           (int64_t{c.z()} & 0x1FFFFF);
  }

  // A cell: its key and its points, sorted_[begin, end); begin < 0: empty.
  struct Slot {
    int64_t key = 0;
    int begin = -1, end = -1;
  };
  size_t Mask() const { return (size_t{1} << bits_) - 1; }
  size_t Home(int64_t key) const {
    return static_cast<size_t>((static_cast<uint64_t>(key) * 0x9E3779B97F4A7C15ULL) >>
                               (64 - bits_));
  }
  const Slot* Find(int64_t key) const {
    for (size_t at = Home(key);; at = (at + 1) & Mask()) {
      const Slot& slot = table_[at];
      if (slot.begin < 0) return nullptr;  // Not full: an empty slot ends it.
      if (slot.key == key) return &slot;
    }
  }

  double radius_;
  std::vector<Eigen::Vector3d> points_;
  std::vector<Eigen::Vector3d> sorted_;  // points_ by cell, in index order within one
  std::vector<Slot> table_;
  int bits_ = 1;
  // 2 MB of bits at most: the tip path's box of 1 cm cells is ~10⁵.
  static constexpr int64_t kMaxDenseCells = int64_t{1} << 24;
  bool dense_ = false;
  Eigen::Vector3i box_lo_ = Eigen::Vector3i::Zero(), box_size_ = Eigen::Vector3i::Zero();
  Eigen::Vector3d box_lo_m_ = Eigen::Vector3d::Zero(),
                  box_hi_m_ = Eigen::Vector3d::Zero();
  std::vector<bool> near_bits_;
  std::unordered_set<int64_t> near_;
};

// The cells of a coarse grid that hold a point within reach of some tip or
// some touched point: a wall sample in no such cell counts nowhere, and is
// dropped after a look-up of one bit instead of the grids' exact queries.
// Conservative by construction: a point p marks the cells of the box
// p ± (1.001 r + 1 nm), and the cell index floor((x − lo) / h) never
// decreases with x, so a sample within r of p (in the grids' rounding) lies
// in a marked cell.
class NearMask {
 public:
  // `cell_m` > 0; at most kMaxCells cells, else everything is near.
  void Build(
      const std::vector<std::pair<const std::vector<Eigen::Vector3d>*, double>>& sets,
      double cell_m) {
    bool any = false;
    for (const auto& [points, r] : sets) {
      for (const Eigen::Vector3d& p : *points) {
        const Eigen::Vector3d m = Eigen::Vector3d::Constant(Margin(r));
        lo_ = any ? Eigen::Vector3d(lo_.cwiseMin(p - m)) : Eigen::Vector3d(p - m);
        hi_ = any ? Eigen::Vector3d(hi_.cwiseMax(p + m)) : Eigen::Vector3d(p + m);
        any = true;
      }
    }
    if (!any) {
      all_near_ = false;
      empty_ = true;
      return;
    }
    inv_cell_ = 1.0 / cell_m;
    double cells = 1.0;
    for (int a = 0; a < 3; ++a) {
      size_[a] = static_cast<int64_t>(std::floor((hi_[a] - lo_[a]) * inv_cell_)) + 1;
      cells *= double(size_[a]);
    }
    if (!(cells <= double(kMaxCells))) {
      all_near_ = true;
      return;
    }
    bits_.assign(static_cast<size_t>(cells), false);
    for (const auto& [points, r] : sets) {
      const double margin = Margin(r);
      for (const Eigen::Vector3d& p : *points) {
        int64_t from[3], to[3];
        for (int a = 0; a < 3; ++a) {
          from[a] = Index(p[a] - margin, a);
          to[a] = Index(p[a] + margin, a);
        }
        for (int64_t z = from[2]; z <= to[2]; ++z)
          for (int64_t y = from[1]; y <= to[1]; ++y)
            for (int64_t x = from[0]; x <= to[0]; ++x)
              bits_[static_cast<size_t>((z * size_[1] + y) * size_[0] + x)] = true;
      }
    }
  }

  // Whether some point of the box [blo, bhi] may be near (false: no point
  // of it is in a marked cell).
  bool MaybeNearBox(const Eigen::Vector3d& blo, const Eigen::Vector3d& bhi) const {
    if (all_near_) return true;
    if (empty_ || (bhi.array() < lo_.array()).any() || (blo.array() > hi_.array()).any())
      return false;
    int64_t from[3], to[3];
    for (int a = 0; a < 3; ++a) {
      from[a] = Index(std::max(blo[a], lo_[a]), a);
      to[a] = Index(std::min(bhi[a], hi_[a]), a);
    }
    for (int64_t z = from[2]; z <= to[2]; ++z)
      for (int64_t y = from[1]; y <= to[1]; ++y)
        for (int64_t x = from[0]; x <= to[0]; ++x)
          if (bits_[static_cast<size_t>((z * size_[1] + y) * size_[0] + x)]) return true;
    return false;
  }

  bool MaybeNear(const Eigen::Vector3d& q) const {
    if (all_near_) return true;
    if (empty_ || (q.array() < lo_.array()).any() || (q.array() > hi_.array()).any())
      return false;
    const int64_t x = Index(q[0], 0), y = Index(q[1], 1), z = Index(q[2], 2);
    return bits_[static_cast<size_t>((z * size_[1] + y) * size_[0] + x)];
  }

 private:
  static double Margin(double r) { return 1.001 * r + 1e-9; }
  // Within [lo, hi] only; clamped against the rounding at hi. The cast
  // truncates where floor would round down, which differs only below 0,
  // where the clamp gives 0 either way (and it is no call into libm).
  int64_t Index(double x, int a) const {
    const int64_t i = static_cast<int64_t>((x - lo_[a]) * inv_cell_);
    return std::clamp<int64_t>(i, 0, size_[a] - 1);
  }
  static constexpr int64_t kMaxCells = int64_t{1} << 24;  // 2 MB of bits.
  bool all_near_ = false, empty_ = false;
  Eigen::Vector3d lo_ = Eigen::Vector3d::Zero(), hi_ = Eigen::Vector3d::Zero();
  double inv_cell_ = 1.0;
  int64_t size_[3] = {1, 1, 1};
  std::vector<bool> bits_;
};

// The (s, r) grid of a triangle's near-mask prefilter (EvaluateMap), for
// triangles of 4 G² samples or more.
constexpr int kPatchGrid = 32;
// The wall samples of a triangle drawn at once before their tests.
constexpr int kBlock = 4096;

// Wall samples worth a second thread (its start and the skipped draws cost
// ~1 ms).
constexpr double kParallelSamples = 2e5;

// A second thread that keeps what it throws for the caller's thread: Join()
// waits for it and rethrows there. Joined on destruction too (an exception
// of the caller's thread must not meet a running thread).
class Worker {
 public:
  template <typename F>
  explicit Worker(F f)
      : thread_([this, f = std::move(f)] {
          try {
            f();
          } catch (...) {
            failure_ = std::current_exception();
          }
        }) {}
  ~Worker() {
    if (thread_.joinable()) thread_.join();
  }
  Worker(const Worker&) = delete;
  Worker& operator=(const Worker&) = delete;
  void Join() {
    if (thread_.joinable()) thread_.join();
    if (failure_) std::rethrow_exception(std::exchange(failure_, nullptr));
  }

 private:
  std::exception_ptr failure_;
  std::thread thread_;  // Last: started once failure_ exists.
};

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const std::size_t k =
      std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(q * v.size())) - 1);
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

}  // namespace

std::string MapMetrics::BriefReport() const {
  std::ostringstream s;
  s.precision(4);
  s << fused_points << " fused points: distance to the wall RMS " << rms_m * 1e3
    << " mm, p95 " << p95_m * 1e3 << " mm, max " << max_m * 1e3 << " mm, mean signed "
    << mean_signed_m * 1e3 << " mm; normals mean " << normal_mean_deg << " deg, p95 "
    << normal_p95_deg << " deg; touched " << touched_area_m2 << " m2 of " << swept_area_m2
    << " m2 swept, completeness " << completeness * 100 << " % of the touched (swept "
    << swept_completeness * 100 << " %; cloud " << cloud_completeness * 100
    << " %, surface " << surface_completeness * 100 << " %, surface area "
    << surface_area_m2 << " m2); octree occupied " << occupied_leaves << " ("
    << occupied_on_wall << " on the wall, " << occupied_off_wall << " off), free "
    << free_leaves << " (" << free_inside_wall << " inside the wall, "
    << free_touching_wall << " touching it)";
  return s.str();
}

bool EvaluateMap(const mapping::WallMap& map, const std::string& wall_ply,
                 const MetricsOptions& options, MapMetrics* metrics, std::string* error) {
  return EvaluateMap(map, wall_ply, {}, options, metrics, error);
}

bool EvaluateMap(const mapping::WallMap& map, const std::string& wall_ply,
                 std::vector<Eigen::Vector3d> touched_W, const MetricsOptions& options,
                 MapMetrics* metrics, std::string* error) {
  return EvaluateMap(map, wall_ply, std::move(touched_W), options, metrics, error, {});
}

bool EvaluateMap(const mapping::WallMap& map, const std::string& wall_ply,
                 std::vector<Eigen::Vector3d> touched_W, const MetricsOptions& options,
                 MapMetrics* metrics, std::string* error,
                 const std::function<void()>& octree_ready) {
  *metrics = MapMetrics();
  geometry::TriangleMesh truth_mesh;
  if (!geometry::ReadPly(wall_ply, &truth_mesh, error)) return false;
  const auto wall = geometry::MeshWall::Create(truth_mesh, error);
  if (wall == nullptr) {
    *error = wall_ply + ": " + *error;
    return false;
  }

  // Octree classification, in two more threads while the wall is sampled
  // (every other leaf each: the wall's signed distance per leaf is the most
  // of the evaluation; each counts in its own VoxelCounts, summed into
  // *metrics after the joins). The leaves are visited in place (not copied
  // out: 29 000 leaves on pool_wall are 1.4 MB of fresh pages). The first
  // of the two waits for octree_ready, then Occupancy() applies pending free
  // space to the octree (as the visits would), once: the visits then only
  // read it, and beside them this thread reads only the cloud, the surface
  // and the tip path (the octree's and the cloud's sides of the map are
  // disjoint).
  struct VoxelCounts {
    int64_t occupied = 0, occupied_on_wall = 0, occupied_off_wall = 0, free = 0,
            free_inside_wall = 0, free_touching_wall = 0;
  };
  VoxelCounts voxel_counts[2];
  const auto classify_voxel = [&wall](const mapping::MapVoxel& v, VoxelCounts* c) {
    const double d = wall->SignedDistance(v.center_W);
    const double half_diagonal = 0.5 * std::sqrt(3.0) * v.size_m;
    if (v.occupied) {
      ++c->occupied;
      (std::abs(d) <= half_diagonal ? c->occupied_on_wall : c->occupied_off_wall)++;
    } else {
      ++c->free;
      if (d < 0.0) ++c->free_inside_wall;
      if (d < half_diagonal) ++c->free_touching_wall;
    }
  };
  std::optional<Worker> classifier;
  const auto classify_all = [&] {
    if (octree_ready) octree_ready();
    (void)map.Occupancy(Eigen::Vector3d::Zero());
    if (std::thread::hardware_concurrency() <= 1) {
      map.VisitVoxels(
          [&](const mapping::MapVoxel& v) { classify_voxel(v, &voxel_counts[0]); });
      return;
    }
    // One walk of the leaves (OctoMap's leaf iterator costs about what the
    // distance does): this thread classifies every other leaf and hands the
    // rest, 1024 at a time, to a second thread that classifies them as they
    // come.
    constexpr size_t kChunk = 1024;
    std::mutex mutex;
    std::condition_variable ready;
    std::deque<std::vector<mapping::MapVoxel>> chunks;
    bool walked = false;
    Worker other([&] {
      for (;;) {
        std::vector<mapping::MapVoxel> chunk;
        {
          std::unique_lock<std::mutex> lock(mutex);
          ready.wait(lock, [&] { return walked || !chunks.empty(); });
          if (chunks.empty()) return;
          chunk = std::move(chunks.front());
          chunks.pop_front();
        }
        for (const mapping::MapVoxel& v : chunk) classify_voxel(v, &voxel_counts[1]);
      }
    });
    const auto hand_over = [&](std::vector<mapping::MapVoxel>* chunk, bool last) {
      {
        const std::lock_guard<std::mutex> lock(mutex);
        if (!chunk->empty()) chunks.push_back(std::move(*chunk));
        walked = walked || last;
      }
      ready.notify_one();
      chunk->clear();
      chunk->reserve(kChunk);
    };
    std::vector<mapping::MapVoxel> chunk;
    chunk.reserve(kChunk);
    // Released on the way out whatever happens (a throw of the walk too).
    struct Release {
      const decltype(hand_over)& f;
      std::vector<mapping::MapVoxel>* chunk;
      ~Release() { f(chunk, true); }
    } release{hand_over, &chunk};
    int64_t i = 0;
    map.VisitVoxels([&](const mapping::MapVoxel& v) {
      if ((i++ & 1) == 0) {
        classify_voxel(v, &voxel_counts[0]);
        return;
      }
      chunk.push_back(v);
      if (chunk.size() == kChunk) hand_over(&chunk, false);
    });
    hand_over(&chunk, true);
    other.Join();
  };
  if (std::thread::hardware_concurrency() > 1)
    classifier.emplace(classify_all);
  else
    classify_all();

  // Cloud error and normals.
  const std::vector<mapping::FusedPoint> points = map.FusedPoints();
  std::vector<double> dist, angle_deg;
  std::vector<Eigen::Vector3d> cloud;
  double sum2 = 0.0, sum_signed = 0.0;
  for (const mapping::FusedPoint& p : points) {
    Eigen::Vector3d n_true;
    const double d = wall->SignedDistance(p.p_W, nullptr, &n_true);
    if (!std::isfinite(d)) continue;
    cloud.push_back(p.p_W);
    dist.push_back(std::abs(d));
    sum2 += d * d;
    sum_signed += d;
    if (p.normal_W.squaredNorm() > 0.5) {
      const double c = std::clamp(p.normal_W.normalized().dot(n_true), -1.0, 1.0);
      angle_deg.push_back(std::acos(c) * 180.0 / M_PI);
    }
  }
  metrics->fused_points = static_cast<int64_t>(dist.size());
  if (!dist.empty()) {
    metrics->rms_m = std::sqrt(sum2 / dist.size());
    metrics->mean_signed_m = sum_signed / dist.size();
    metrics->p95_m = Percentile(dist, 0.95);
    metrics->max_m = *std::max_element(dist.begin(), dist.end());
  }
  if (!angle_deg.empty()) {
    double s = 0.0;
    for (const double a : angle_deg) s += a;
    metrics->normal_mean_deg = s / angle_deg.size();
    metrics->normal_p95_deg = Percentile(angle_deg, 0.95);
  }

  // Completeness over the touched and the swept region.
  const geometry::TriangleMesh& surface = map.surface();
  for (const Eigen::Vector3i& t : surface.triangles)
    metrics->surface_area_m2 +=
        0.5 * (surface.vertices[t[1]] - surface.vertices[t[0]])
                  .cross(surface.vertices[t[2]] - surface.vertices[t[0]])
                  .norm();
  const std::vector<Eigen::Vector3d> tips = map.TipPath();
  if (!tips.empty()) {
    const double reach = map.tip_radius_m() + options.swept_reach_m;
    const PointGrid tip_grid(tips, reach);
    const bool has_touched = !touched_W.empty();
    // A sample in no cell of this mask is within reach of no tip and of no
    // touched point: it counts nowhere, and only its draws are made.
    NearMask near;
    {
      std::vector<std::pair<const std::vector<Eigen::Vector3d>*, double>> sets = {
          {&tips, reach}};
      if (has_touched) sets.push_back({&touched_W, options.swept_reach_m});
      near.Build(sets, 2.0 * reach);
    }
    const PointGrid touched_grid(std::move(touched_W), options.swept_reach_m);
    const PointGrid cloud_grid(std::move(cloud), options.coverage_tolerance_m);
    geometry::TriangleMeshBvh surface_bvh;
    const bool has_surface = !surface.triangles.empty();
    if (has_surface) surface_bvh = geometry::TriangleMeshBvh(surface);
    Eigen::Vector3d lo = tips[0], hi = tips[0];
    for (const auto& t : tips) {
      lo = lo.cwiseMin(t);
      hi = hi.cwiseMax(t);
    }
    lo.array() -= reach;
    hi.array() += reach;
    const double cell_area = options.sample_spacing_m * options.sample_spacing_m;
    const double tol2 = options.coverage_tolerance_m * options.coverage_tolerance_m;
    const std::vector<Eigen::Vector3i>& triangles = truth_mesh.triangles;
    const std::vector<Eigen::Vector3d>& vertices = truth_mesh.vertices;
    // Triangles outside the tip path's box draw no sample.
    const auto sampled = [&](const Eigen::Vector3i& t) {
      const Eigen::Vector3d& a = vertices[t[0]];
      const Eigen::Vector3d& b = vertices[t[1]];
      const Eigen::Vector3d& c = vertices[t[2]];
      const Eigen::Vector3d tlo = a.cwiseMin(b).cwiseMin(c),
                            thi = a.cwiseMax(b).cwiseMax(c);
      return !((tlo.array() > hi.array()).any() || (thi.array() < lo.array()).any());
    };
    const auto expected_samples = [&](const Eigen::Vector3i& t) {
      const Eigen::Vector3d& a = vertices[t[0]];
      return 0.5 * (vertices[t[1]] - a).cross(vertices[t[2]] - a).norm() / cell_area;
    };
    struct Counts {
      int64_t swept = 0, swept_by_map = 0, touched = 0, by_cloud = 0, by_surface = 0,
              by_map = 0;
    };
    // The samples of triangles [from, to), counted. One random stream over
    // all triangles in order: the draws of the triangles before `from` are
    // skipped, not made (each uniform double takes one number of the
    // engine), so two ranges in two threads count what one pass counts.
    // A triangle none of whose points is in a cell of the near mask (its
    // box, 1 nm wider than the rounding of a sample can take it, in no
    // marked cell) only makes its draws.
    const Eigen::Vector3d rounding = Eigen::Vector3d::Constant(1e-9);
    const auto sample = [&](size_t from, size_t to, Counts* out) {
      // std::mt19937_64(seed) and uniform_real_distribution(0, 1), the
      // skipped draws not tempered.
      internal::RandomStream rng(options.seed);
      std::vector<char> patch_near(kPatchGrid * kPatchGrid);
      std::vector<std::pair<double, double>> kept(kBlock);
      for (size_t k = 0; k < to; ++k) {
        const Eigen::Vector3i& t = triangles[k];
        if (!sampled(t)) continue;
        const double expected = expected_samples(t);
        int n = static_cast<int>(std::floor(expected));
        if (rng.Uniform01() < expected - n) ++n;  // Stochastic rounding: unbiased area.
        const Eigen::Vector3d& a = vertices[t[0]];
        const Eigen::Vector3d& b = vertices[t[1]];
        const Eigen::Vector3d& c = vertices[t[2]];
        if (k < from || !near.MaybeNearBox(a.cwiseMin(b).cwiseMin(c) - rounding,
                                           a.cwiseMax(b).cwiseMax(c) + rounding)) {
          rng.Discard(2 * static_cast<uint64_t>(n));
          continue;
        }
        // A triangle with many samples: the near mask on a grid of its
        // (s, r) parameters first. Cell (i, j) stands for the points
        // a + s (b − a) + r (c − a) with s in [(i − ½)/G, (i + 3/2)/G], r
        // likewise (wider than the rounding of s G can move a sample), whose
        // box (1 nm wider) is tested; a sample in a cell without a near
        // point is not near, and only its draws are made.
        const bool patches = n >= 4 * kPatchGrid * kPatchGrid;
        if (patches) {
          const Eigen::Vector3d ab = b - a, ac = c - a;
          bool any_near = false;
          for (int i = 0; i < kPatchGrid; ++i)
            for (int j = 0; j < kPatchGrid; ++j) {
              const double s0 = (i - 0.5) / kPatchGrid, s1 = (i + 1.5) / kPatchGrid;
              const double r0 = (j - 0.5) / kPatchGrid, r1 = (j + 1.5) / kPatchGrid;
              const Eigen::Vector3d p00 = a + s0 * ab + r0 * ac,
                                    p10 = a + s1 * ab + r0 * ac,
                                    p01 = a + s0 * ab + r1 * ac,
                                    p11 = a + s1 * ab + r1 * ac;
              patch_near[i * kPatchGrid + j] = near.MaybeNearBox(
                  p00.cwiseMin(p10).cwiseMin(p01).cwiseMin(p11) - rounding,
                  p00.cwiseMax(p10).cwiseMax(p01).cwiseMax(p11) + rounding);
              any_near = any_near || patch_near[i * kPatchGrid + j];
            }
          // No cell near: every sample would be passed over; only the draws.
          if (!any_near) {
            rng.Discard(2 * static_cast<uint64_t>(n));
            continue;
          }
        }
        // kBlock samples at a time: their parameters drawn, and those in a
        // near cell kept (without a branch per sample: a sample passed over
        // is overwritten by the next), then those tested, in the same order.
        for (int from_i = 0; from_i < n; from_i += kBlock) {
          const int block = std::min(n - from_i, kBlock);
          int kept_n = 0;
          for (int i = 0; i < block; ++i) {
            double s = rng.Uniform01(), r = rng.Uniform01();
            const bool fold = s + r > 1.0;
            s = fold ? 1.0 - s : s;
            r = fold ? 1.0 - r : r;
            kept[kept_n] = {s, r};
            kept_n +=
                !patches ||
                patch_near[std::min(static_cast<int>(s * kPatchGrid), kPatchGrid - 1) *
                               kPatchGrid +
                           std::min(static_cast<int>(r * kPatchGrid), kPatchGrid - 1)];
          }
          for (int i = 0; i < kept_n; ++i) {
            const auto [s, r] = kept[i];
            const Eigen::Vector3d q = a + s * (b - a) + r * (c - a);
            if (!near.MaybeNear(q)) continue;
            const bool in_swept = tip_grid.AnyWithin(q);
            const bool in_touched = has_touched ? touched_grid.AnyWithin(q) : in_swept;
            if (!in_swept && !in_touched) continue;
            const bool in_cloud = cloud_grid.AnyWithin(q);
            const bool in_surface =
                has_surface && surface_bvh.ClosestPoint(q).squared_distance <= tol2;
            if (in_swept) {
              ++out->swept;
              out->swept_by_map += in_cloud || in_surface;
            }
            if (in_touched) {
              ++out->touched;
              out->by_cloud += in_cloud;
              out->by_surface += in_surface;
              out->by_map += in_cloud || in_surface;
            }
          }
        }
      }
    };
    // Split at half the expected samples; the second half in a second thread.
    double total = 0.0;
    for (const Eigen::Vector3i& t : triangles)
      if (sampled(t)) total += expected_samples(t);
    size_t split = triangles.size();
    if (std::thread::hardware_concurrency() > 1 && total > kParallelSamples) {
      double sum = 0.0;
      for (split = 0; split < triangles.size() && sum < 0.5 * total; ++split)
        if (sampled(triangles[split])) sum += expected_samples(triangles[split]);
    }
    Counts first, second;
    std::optional<Worker> second_half;
    if (split < triangles.size())
      second_half.emplace([&] { sample(split, triangles.size(), &second); });
    sample(0, split, &first);
    if (second_half) second_half->Join();
    const int64_t swept = first.swept + second.swept;
    const int64_t swept_by_map = first.swept_by_map + second.swept_by_map;
    const int64_t touched = first.touched + second.touched;
    const int64_t by_cloud = first.by_cloud + second.by_cloud;
    const int64_t by_surface = first.by_surface + second.by_surface;
    const int64_t by_map = first.by_map + second.by_map;
    metrics->swept_area_m2 = swept * cell_area;
    metrics->touched_area_m2 = touched * cell_area;
    if (swept > 0)
      metrics->swept_completeness = static_cast<double>(swept_by_map) / swept;
    if (touched > 0) {
      metrics->completeness = static_cast<double>(by_map) / touched;
      metrics->cloud_completeness = static_cast<double>(by_cloud) / touched;
      metrics->surface_completeness = static_cast<double>(by_surface) / touched;
    }
  }

  if (classifier) classifier->Join();
  for (const VoxelCounts& c : voxel_counts) {
    metrics->occupied_leaves += c.occupied;
    metrics->occupied_on_wall += c.occupied_on_wall;
    metrics->occupied_off_wall += c.occupied_off_wall;
    metrics->free_leaves += c.free;
    metrics->free_inside_wall += c.free_inside_wall;
    metrics->free_touching_wall += c.free_touching_wall;
  }
  return true;
}

}  // namespace feeler::evaluation
