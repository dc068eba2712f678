#include "feeler/mapping/wall_map.h"

#include <octomap/OcTree.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unordered_map>
#include <utility>
#include <vector>

#include "feeler/common/check.h"
#include "feeler/geometry/ply_io.h"
#include "mapping/surface_module.h"

namespace feeler::mapping {
namespace {

bool Finite(const Eigen::Vector3d& v) { return v.allFinite(); }

constexpr double kTipPathCell_m = 0.002;  // Grid of WallMap::TipPath.

// A voxel index packed into 64 bits (21 bits per axis, ±1 M voxels: ±5 km at 5 mm).
int64_t VoxelKey(const Eigen::Vector3d& p, double voxel) {
  constexpr int64_t kHalf = int64_t{1} << 20;
  constexpr int64_t kMask = (int64_t{1} << 21) - 1;
  int64_t k = 0;
  for (int a = 0; a < 3; ++a) {
    const int64_t i = static_cast<int64_t>(std::floor(p(a) / voxel)) + kHalf;
    k = (k << 21) | (i & kMask);
  }
  return k;
}

octomap::point3d ToOcto(const Eigen::Vector3d& p) {
  return octomap::point3d(static_cast<float>(p.x()), static_cast<float>(p.y()),
                          static_cast<float>(p.z()));
}

}  // namespace

bool MapOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* field, const char* reason) {
    *error = std::string("MapOptions.") + field + ": " + reason;
    return false;
  };
  if (!(fusion_voxel_m > 1e-5 && fusion_voxel_m < 1.0))
    return fail("fusion_voxel_m", "must be in (1e-5, 1) m");
  if (!(octree_resolution_m > 1e-4 && octree_resolution_m < 1.0))
    return fail("octree_resolution_m", "must be in (1e-4, 1) m");
  if (!(free_stop_m >= 0.0 && std::isfinite(free_stop_m)))
    return fail("free_stop_m", "must be finite and >= 0");
  if (!(normal_radius_m > 0.0 && std::isfinite(normal_radius_m)))
    return fail("normal_radius_m", "must be finite and > 0");
  if (!(planar_extent_sigmas >= 0.0 && std::isfinite(planar_extent_sigmas)))
    return fail("planar_extent_sigmas", "must be finite and >= 0");
  if (!(surface_edge_factor > 0.0 && std::isfinite(surface_edge_factor)))
    return fail("surface_edge_factor", "must be finite and > 0");
  if (!(surface_max_edge_m > 0.0 && std::isfinite(surface_max_edge_m)))
    return fail("surface_max_edge_m", "must be finite and > 0");
  if (!(max_contact_std_m > 0.0)) return fail("max_contact_std_m", "must be > 0");
  return true;
}

std::string MapSummary::BriefReport() const {
  std::ostringstream s;
  s << "contacts " << contacts_added << " (+" << contacts_rejected << " rejected) -> "
    << fused_points << " fused points; rod samples " << rod_samples_added << " (+"
    << rod_samples_skipped << " skipped); surface " << surface_triangles
    << " triangles (edges <= " << surface_max_edge_m * 1e3 << " mm); octree "
    << occupied_leaves << " occupied / " << free_leaves << " free leaves, "
    << octree_bytes << " bytes";
  return s.str();
}

namespace {

// The voxels the map has updated, each in 64 bits: the packed octree key
// (48 bits) and its state (the top 16 bits), in one open-addressed array: a
// multiply, a shift and a probe or two per look-up. The carving asks it once
// per octree voxel crossed.
//
// A voxel's free-space history is the number of misses it took (OctoMap's
// log-odds after n misses from unknown is a fixed sequence of float sums,
// clamped), so the table holds the free voxels' log-odds exactly without the
// tree: they are written into the octree once, when it is read (Sync), not
// once per miss. The touched voxels (a contact's) are in the tree from the
// contact on and keep their value there.
class VoxelTable {
 public:
  static constexpr uint64_t kKeyMask = (uint64_t{1} << 48) - 1;
  static constexpr uint64_t kTouched = uint64_t{1} << 48;  // A contact's voxel.
  static constexpr uint64_t kPending = uint64_t{1} << 49;  // In the current batch.
  static constexpr uint64_t kDirty = uint64_t{1} << 50;    // Misses not in the tree.
  static constexpr int kMissShift = 56;                    // Misses taken (0…127).
  static constexpr uint64_t kMissMask = uint64_t{0x7F} << kMissShift;
  static constexpr uint64_t kEmpty = ~uint64_t{0};  // Bit 63 is never set otherwise.

  static uint64_t Misses(uint64_t e) { return (e & kMissMask) >> kMissShift; }

  // The slot of `key`, inserted (state zero) if absent.
  // Grown at 3/4 full: linear probing stays short for the look-ups that
  // find their key (most: the rays cross the same voxels again), and each
  // slot array is fresh memory (page faults).
  size_t FindOrInsert(uint64_t key) {
    if (4 * (size_ + 1) > 3 * slots_.size()) Grow();
    size_t i = Slot(key);
    while (slots_[i] != kEmpty) {
      if ((slots_[i] & kKeyMask) == key) return i;
      i = (i + 1) & mask_;
    }
    slots_[i] = key;
    ++size_;
    return i;
  }
  uint64_t& operator[](size_t slot) { return slots_[slot]; }
  const std::vector<uint64_t>& slots() const { return slots_; }
  std::vector<uint64_t>& slots() { return slots_; }
  size_t size() const { return size_; }
  // Called after Grow(): slot indices held outside are stale.
  bool grew() const { return grew_; }
  void clear_grew() { grew_ = false; }

 private:
  size_t Slot(uint64_t key) const {
    return static_cast<size_t>((key * 0x9E3779B97F4A7C15ull) >> shift_) & mask_;
  }
  void Grow() {
    std::vector<uint64_t> old = std::move(slots_);
    // First 2¹⁶ slots (512 KB): a swept wall's map holds ~3·10⁴ voxels
    // whatever the log's length (pool_wall 70 s and 1 h: 29 200), so that
    // it is never grown (each step a fresh array, page-faulted again, and a
    // rehash); a map that touches more grows as before.
    const size_t n = old.empty() ? kInitialSlots : 2 * old.size();
    slots_.assign(n, kEmpty);
    mask_ = n - 1;
    shift_ = 64;
    for (size_t k = n; k > 1; k >>= 1) --shift_;
    for (const uint64_t e : old) {
      if (e == kEmpty) continue;
      size_t i = Slot(e & kKeyMask);
      while (slots_[i] != kEmpty) i = (i + 1) & mask_;
      slots_[i] = e;
    }
    grew_ = true;
  }
  static constexpr size_t kInitialSlots = size_t{1} << 16;
  std::vector<uint64_t> slots_;
  size_t mask_ = 0, size_ = 0;
  int shift_ = 64;
  bool grew_ = false;
};

}  // namespace

struct WallMap::Impl {
  struct Cell {
    Eigen::Matrix3d information = Eigen::Matrix3d::Zero();   // Σ Σᵢ⁻¹.
    Eigen::Vector3d eta = Eigen::Vector3d::Zero();           // Σ Σᵢ⁻¹ pᵢ.
    Eigen::Vector3d toward_water = Eigen::Vector3d::Zero();  // Σ unit(p_WT − p_W).
    int count = 0;
  };

  explicit Impl(const MapOptions& o) : options(o), tree(o.octree_resolution_m) {
    // OctoMap's updateNode for a miss: no change at or below the lower clamp
    // (it returns early), else add the miss and clamp to the range.
    const float miss = tree.getProbMissLog();
    const float lo = tree.getClampingThresMinLog(), hi = tree.getClampingThresMaxLog();
    float v = 0.0f;
    miss_log_odds.push_back(v);
    while (!(v <= lo) && miss_log_odds.size() < kMaxMisses) {
      v += miss;
      if (v < lo)
        v = lo;
      else if (v > hi)
        v = hi;
      miss_log_odds.push_back(v);
    }
    saturated_misses = miss_log_odds.size() - 1;
    FEELER_CHECK(miss_log_odds.back() <= lo)
        << "feeler::mapping::WallMap: the octree's miss does not reach its lower clamp";
  }

  MapOptions options;
  std::vector<Cell> cells;
  std::unordered_map<int64_t, int> cell_of;
  // Normals and curvature of the last BuildSurface, per cell.
  std::vector<Eigen::Vector3d> normals;
  std::vector<float> curvature;
  bool surface_current = true;
  double surface_edge_m = 0.0;
  geometry::TriangleMesh surface;
  octomap::OcTree tree;
  octomap::KeyRay ray;
  // Every voxel a ray crossed or a contact touched (see VoxelTable).
  VoxelTable voxels;
  // The log-odds after n misses from unknown, up to the lower clamp
  // (saturated_misses: further misses change nothing).
  static constexpr size_t kMaxMisses = 127;
  std::vector<float> miss_log_odds;
  uint64_t saturated_misses = 0;
  // The slots of the voxels crossed by the last few rod samples, once each:
  // consecutive samples of a sweep cross mostly the same voxels (the tip
  // moves ≈ 3 mm per frame, the voxels are 1 cm), and one miss per batch
  // already makes an unknown voxel free. A touched voxel is skipped, also
  // when the contact comes later in the batch.
  std::vector<size_t> pending_free;
  int pending_samples = 0;
  static constexpr int kCarveBatch = 8;
  // Voxels with misses not yet written into the tree.
  bool tree_behind = false;
  // The slots of the voxels that became dirty since the last WriteDirty
  // (stale once the table grew: then the table is scanned for the flag).
  std::vector<size_t> dirty;
  bool dirty_stale = false;
  static constexpr size_t kSyncEvery = 2048;
  std::vector<uint64_t> order;  // WriteDirty's, kept for its capacity.
  // The inner nodes are up to date and the tree pruned (no update since).
  bool inner_current = false;

  static uint64_t Pack(const octomap::OcTreeKey& k) {
    return (uint64_t{k[0]} << 32) | (uint64_t{k[1]} << 16) | uint64_t{k[2]};
  }
  static octomap::OcTreeKey Unpack(uint64_t v) {
    return octomap::OcTreeKey(static_cast<octomap::key_type>(v >> 32),
                              static_cast<octomap::key_type>(v >> 16),
                              static_cast<octomap::key_type>(v));
  }

  // Applies the batch's misses to the table.
  void FlushFree() {
    if (voxels.grew()) {
      // The slots moved: the pending ones are found again by their flag.
      pending_free.clear();
      const std::vector<uint64_t>& s = voxels.slots();
      for (size_t i = 0; i < s.size(); ++i)
        if (s[i] != VoxelTable::kEmpty && (s[i] & VoxelTable::kPending))
          pending_free.push_back(i);
      voxels.clear_grew();
      dirty_stale = true;
    }
    for (const size_t i : pending_free) {
      uint64_t& e = voxels[i];
      e &= ~VoxelTable::kPending;
      if (e & VoxelTable::kTouched) continue;  // Touched: wall.
      const uint64_t n = VoxelTable::Misses(e) + 1;
      if (n > saturated_misses) continue;
      e = (e & ~VoxelTable::kMissMask) | (n << VoxelTable::kMissShift);
      inner_current = false;
      if (n == saturated_misses) {
        // Final (it changes no more unless touched): into the tree now, in
        // the thread that adds the samples, so that Sync (after the log, on
        // the critical path) has only the voxels that did not saturate left.
        e &= ~VoxelTable::kDirty;
        tree.setNodeValue(Unpack(e & VoxelTable::kKeyMask), miss_log_odds[n],
                          /*lazy_eval=*/true);
      } else {
        if (!(e & VoxelTable::kDirty)) dirty.push_back(i);
        e |= VoxelTable::kDirty;
        tree_behind = true;
      }
    }
    pending_free.clear();
    pending_samples = 0;
    // Most free voxels never saturate (pool_wall: ~25 000 of ~29 000): left
    // to the end, their nodes would all be made by Finalize, after the log,
    // on the critical path. Written every kSyncEvery newly dirty voxels
    // instead, here in the thread that adds the samples; the last Sync only
    // has those since (and the few a later miss changed again) left.
    if (dirty.size() >= kSyncEvery) WriteDirty();
  }

  // FlushFree, then the free voxels' log-odds written into the tree (lazily:
  // the inner nodes are brought up to date, and the tree pruned, by Finalize;
  // leaf queries do not need them). Nothing pending: no write at all (the
  // const queries call this).
  //
  // The voxels go in in the octree's depth-first order (their Morton codes
  // sorted), not in the table's hashed order: each descent from the root then
  // runs through the nodes the last one created or visited, in the cache.
  // The tree is the same whatever the order (each leaf is set once, to its
  // own value; no update prunes between them).
  //
  // Writing a voxel early and again later changes nothing: each write sets
  // the leaf to the voxel's whole history (its misses so far), the nodes on
  // its path are the same, and no update prunes or reads the inner nodes
  // before Finalize.
  void Sync() {
    if (!pending_free.empty() || pending_samples != 0) FlushFree();
    WriteDirty();
  }
  void WriteDirty() {
    const bool stale = dirty_stale || voxels.grew();
    // Nothing to write: return without touching a member, so that queries on
    // the finished map (the evaluation's and the writer's, in two threads)
    // stay reads. Every push to `dirty` sets tree_behind, so `dirty` is empty
    // here; a stale flag left set costs one scan of the table later.
    if (!tree_behind) return;
    order.clear();  // Morton code (48 bits) << 7 | misses.
    auto take = [this](uint64_t& e) {
      if (e == VoxelTable::kEmpty || !(e & VoxelTable::kDirty)) return;
      e &= ~VoxelTable::kDirty;
      if (e & VoxelTable::kTouched) return;
      order.push_back((Morton(e & VoxelTable::kKeyMask) << 7) | VoxelTable::Misses(e));
    };
    if (stale) {
      for (uint64_t& e : voxels.slots()) take(e);
    } else {
      for (const size_t i : dirty) take(voxels[i]);
    }
    dirty.clear();
    dirty_stale = false;
    std::sort(order.begin(), order.end());
    for (const uint64_t o : order)
      tree.setNodeValue(FromMorton(o >> 7), miss_log_odds[o & 0x7F], /*lazy_eval=*/true);
    tree_behind = false;
  }

  // The bits of a 16-bit key component spread to every third bit, and back.
  static uint64_t Spread(uint64_t x) {
    x &= 0xFFFF;
    x = (x | x << 16) & 0x0000FF0000FFull;
    x = (x | x << 8) & 0x00F00F00F00Full;
    x = (x | x << 4) & 0x0C30C30C30C3ull;
    x = (x | x << 2) & 0x249249249249ull;
    return x;
  }
  static uint64_t Compact(uint64_t x) {
    x &= 0x249249249249ull;
    x = (x ^ (x >> 2)) & 0x0C30C30C30C3ull;
    x = (x ^ (x >> 4)) & 0x00F00F00F00Full;
    x = (x ^ (x >> 8)) & 0x0000FF0000FFull;
    x = (x ^ (x >> 16)) & 0xFFFF;
    return x;
  }
  // A packed key's Morton code: the octree's child index (x in bit 0, y in
  // bit 1, z in bit 2) at each depth, the root's highest.
  static uint64_t Morton(uint64_t packed) {
    return Spread(packed >> 32) | (Spread(packed >> 16) << 1) | (Spread(packed) << 2);
  }
  static octomap::OcTreeKey FromMorton(uint64_t m) {
    return octomap::OcTreeKey(static_cast<octomap::key_type>(Compact(m)),
                              static_cast<octomap::key_type>(Compact(m >> 1)),
                              static_cast<octomap::key_type>(Compact(m >> 2)));
  }

  std::vector<Eigen::Vector3d> tip_path;
  std::unordered_map<int64_t, int> tip_cell;
  double tip_radius = 0.0;
  MapSummary counts;

  void CarveSegment(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    if ((b - a).squaredNorm() == 0.0) return;
    if (!tree.computeRayKeys(ToOcto(a), ToOcto(b), ray)) return;  // Outside the tree.
    for (const octomap::OcTreeKey& k : ray) {
      const size_t i = voxels.FindOrInsert(Pack(k));
      uint64_t& e = voxels[i];
      // Touched (wall), saturated (a miss changes nothing) or already in
      // the batch.
      if ((e & (VoxelTable::kTouched | VoxelTable::kPending)) ||
          VoxelTable::Misses(e) >= saturated_misses)
        continue;
      e |= VoxelTable::kPending;
      pending_free.push_back(i);
    }
  }
};

WallMap::WallMap(const MapOptions& options) {
  std::string error;
  FEELER_CHECK(options.IsValid(&error)) << "feeler::mapping::WallMap: " << error;
  impl_ = std::make_unique<Impl>(options);
}
WallMap::~WallMap() = default;
WallMap::WallMap(WallMap&&) noexcept = default;
WallMap& WallMap::operator=(WallMap&&) noexcept = default;

bool WallMap::AddContact(const contact::ContactPoint& c) {
  Impl& m = *impl_;
  const double max_var = m.options.max_contact_std_m * m.options.max_contact_std_m;
  bool ok = Finite(c.p_WC) && c.cov_W.allFinite() && Finite(c.p_WT) &&
            (c.cov_W - c.cov_W.transpose()).cwiseAbs().maxCoeff() <=
                1e-9 * c.cov_W.cwiseAbs().maxCoeff() &&
            c.cov_W.diagonal().maxCoeff() <= max_var;
  Eigen::LLT<Eigen::Matrix3d> llt;
  if (ok) {
    llt.compute(c.cov_W);
    ok = llt.info() == Eigen::Success;
  }
  if (!ok) {
    ++m.counts.contacts_rejected;
    return false;
  }
  const Eigen::Matrix3d information = llt.solve(Eigen::Matrix3d::Identity());
  if (!information.allFinite()) {
    ++m.counts.contacts_rejected;
    return false;
  }
  const int64_t key = VoxelKey(c.p_WC, m.options.fusion_voxel_m);
  auto [it, inserted] = m.cell_of.try_emplace(key, static_cast<int>(m.cells.size()));
  if (inserted) m.cells.emplace_back();
  Impl::Cell& cell = m.cells[it->second];
  cell.information += information;
  cell.eta += information * c.p_WC;
  const Eigen::Vector3d d = c.p_WT - c.p_WC;
  if (d.norm() > 1e-9) {
    cell.toward_water += d.normalized();
  } else if (c.normal_W.allFinite() && c.normal_W.norm() > 1e-9) {
    cell.toward_water += c.normal_W.normalized();
  }
  ++cell.count;
  ++m.counts.contacts_added;
  m.surface_current = false;

  // Occupied at the contact; a voxel that rays made free before is set to
  // one hit's log-odds (a touch is certain evidence of the wall).
  const octomap::point3d p = ToOcto(c.p_WC);
  octomap::OcTreeKey k;
  if (!m.tree.coordToKeyChecked(p, k)) return true;  // Outside the tree's range.
  const size_t slot = m.voxels.FindOrInsert(Impl::Pack(k));
  uint64_t& e = m.voxels[slot];
  if (!(e & VoxelTable::kTouched)) {
    // Its free-space history into the tree first: the hit adds to it.
    const uint64_t n = VoxelTable::Misses(e);
    if (n > 0) m.tree.setNodeValue(k, m.miss_log_odds[n], /*lazy_eval=*/true);
    e = (e & ~VoxelTable::kDirty) | VoxelTable::kTouched;
  }
  octomap::OcTreeNode* node = m.tree.updateNode(k, true);
  if (node != nullptr && !m.tree.isNodeOccupied(node))
    m.tree.setNodeValue(k, m.tree.getProbHitLog());
  m.inner_current = false;
  return true;
}

bool WallMap::AddRodSample(const contact::RodSample& s) {
  Impl& m = *impl_;
  if (!s.pose_valid || !Finite(s.p_WA) || !Finite(s.p_WT) || !Finite(s.p_W_mid) ||
      !std::isfinite(s.tip_radius_m)) {
    ++m.counts.rod_samples_skipped;
    return false;
  }
  ++m.counts.rod_samples_added;
  m.tip_radius = std::max(m.tip_radius, s.tip_radius_m);
  const int64_t tip_key = VoxelKey(s.p_WT, kTipPathCell_m);
  if (m.tip_cell.emplace(tip_key, static_cast<int>(m.tip_path.size())).second)
    m.tip_path.push_back(s.p_WT);

  // The polyline base → bend point → tip, shortened by free_stop_m at the tip.
  const double l2 = (s.p_WT - s.p_W_mid).norm();
  const double l1 = (s.p_W_mid - s.p_WA).norm();
  const double stop = m.options.free_stop_m;
  if (stop < l2) {
    m.CarveSegment(s.p_WA, s.p_W_mid);
    m.CarveSegment(s.p_W_mid, s.p_WT + (s.p_W_mid - s.p_WT) * (stop / l2));
  } else if (stop < l1 + l2) {
    m.CarveSegment(s.p_WA, s.p_W_mid + (s.p_WA - s.p_W_mid) * ((stop - l2) / l1));
  }
  if (++m.pending_samples >= Impl::kCarveBatch) m.FlushFree();
  return true;
}

void WallMap::PreloadSurfaceModule() { internal::PreloadSurfaceFunctions(); }

bool WallMap::BuildSurface(std::string* error) {
  const internal::SurfaceFunctions* pcl = internal::LoadSurfaceFunctions(error);
  if (pcl == nullptr) return false;
  // The cloud only: the octree is not read or written here (see Finalize).
  Impl& m = *impl_;
  std::vector<FusedPoint> points = FusedPoints();
  std::vector<Eigen::Vector3d> prior(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d& t = m.cells[i].toward_water;
    prior[i] =
        t.norm() > 1e-9 ? Eigen::Vector3d(t.normalized()) : Eigen::Vector3d::Zero();
  }
  pcl->estimate_normals(prior, m.options.normal_radius_m, m.options.planar_extent_sigmas,
                        &points, &m.curvature);
  m.normals.resize(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) m.normals[i] = points[i].normal_W;
  m.surface_edge_m =
      std::min(m.options.surface_max_edge_m,
               m.options.surface_edge_factor * pcl->median_spacing(points));
  if (!pcl->triangulate(points, m.surface_edge_m, &m.surface, error)) return false;
  m.surface_current = true;
  return true;
}

bool WallMap::Write(const std::string& dir, std::string* error) {
  impl_->Sync();
  Impl& m = *impl_;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    *error = dir + ": cannot create the directory (" + ec.message() + ")";
    return false;
  }
  if (!m.surface_current && !BuildSurface(error)) return false;
  const internal::SurfaceFunctions* pcl = internal::LoadSurfaceFunctions(error);
  if (pcl == nullptr ||
      !pcl->write_pcd(dir + "/map.pcd", FusedPoints(), m.curvature, error))
    return false;
  geometry::PlyWriteOptions ply;
  ply.comment = "feeler wall map surface (W, m)";
  if (!geometry::WritePly(dir + "/surface.ply", m.surface, error, ply)) return false;
  Finalize();
  // OctoMap's file overload does not check the stream: a full disk would pass.
  std::ofstream bt(dir + "/map.bt", std::ios::binary | std::ios::trunc);
  const bool bt_ok = bt && m.tree.writeBinaryConst(bt);
  bt.close();
  if (!bt_ok || !bt) {
    *error = dir + "/map.bt: cannot write the OctoMap file";
    return false;
  }
  return true;
}

// Finalize and BuildSurface write disjoint members (the octree's side: tree,
// voxels, pending_free, the flags; the cloud's: normals, curvature, surface,
// surface_current, surface_edge_m), and BuildSurface reads only the cells:
// pipeline::Reconstruct runs them at once.
void WallMap::Finalize() {
  Impl& m = *impl_;
  m.Sync();
  if (m.inner_current) return;
  m.tree.updateInnerOccupancy();
  m.tree.prune();
  m.inner_current = true;
}

std::vector<FusedPoint> WallMap::FusedPoints() const {
  const Impl& m = *impl_;
  std::vector<FusedPoint> out(m.cells.size());
  for (std::size_t i = 0; i < m.cells.size(); ++i) {
    const Impl::Cell& c = m.cells[i];
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(c.information);
    out[i].cov_W = ldlt.solve(Eigen::Matrix3d::Identity());
    out[i].p_W = ldlt.solve(c.eta);
    out[i].count = c.count;
    if (i < m.normals.size()) out[i].normal_W = m.normals[i];
  }
  return out;
}

const geometry::TriangleMesh& WallMap::surface() const { return impl_->surface; }

std::vector<MapVoxel> WallMap::Voxels() const {
  impl_->Sync();
  std::vector<MapVoxel> out;
  out.reserve(impl_->tree.getNumLeafNodes());
  VisitVoxels([&out](const MapVoxel& v) { out.push_back(v); });
  return out;
}

void WallMap::VisitVoxels(const std::function<void(const MapVoxel&)>& visit) const {
  impl_->Sync();
  const octomap::OcTree& tree = impl_->tree;
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    MapVoxel v;
    const octomap::point3d c = it.getCoordinate();
    v.center_W = Eigen::Vector3d(c.x(), c.y(), c.z());
    v.size_m = it.getSize();
    v.occupied = tree.isNodeOccupied(*it);
    visit(v);
  }
}

int WallMap::Occupancy(const Eigen::Vector3d& p_W) const {
  impl_->Sync();
  if (!Finite(p_W)) return -1;
  const octomap::OcTreeNode* node = impl_->tree.search(ToOcto(p_W));
  if (node == nullptr) return -1;
  return impl_->tree.isNodeOccupied(node) ? 1 : 0;
}

std::vector<Eigen::Vector3d> WallMap::TipPath() const { return impl_->tip_path; }
double WallMap::tip_radius_m() const { return impl_->tip_radius; }
std::size_t WallMap::octree_memory_bytes() const {
  impl_->Sync();
  return impl_->tree.memoryUsage();
}
const MapOptions& WallMap::options() const { return impl_->options; }

MapSummary WallMap::Summary() const {
  impl_->Sync();
  const Impl& m = *impl_;
  MapSummary s = m.counts;
  s.fused_points = static_cast<int64_t>(m.cells.size());
  s.surface_triangles = static_cast<int64_t>(m.surface.triangles.size());
  s.surface_max_edge_m = m.surface_edge_m;
  for (auto it = m.tree.begin_leafs(), end = m.tree.end_leafs(); it != end; ++it)
    (m.tree.isNodeOccupied(*it) ? s.occupied_leaves : s.free_leaves)++;
  s.octree_bytes = m.tree.memoryUsage();
  return s;
}

}  // namespace feeler::mapping
