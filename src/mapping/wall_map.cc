#include "feeler/mapping/wall_map.h"

#include <octomap/OcTree.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unordered_map>
#include <unordered_set>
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

// A set of packed octree keys (never the all-ones key: the packed keys use
// 48 bits) in one open-addressed array: a multiply, a shift and a probe or two
// per look-up, where std::unordered_set divides and follows a pointer. The
// carving asks it several times per octree voxel crossed.
class KeySet {
 public:
  bool contains(uint64_t key) const {
    if (slots_.empty()) return false;
    for (size_t i = Slot(key);; i = (i + 1) & mask_) {
      if (slots_[i] == key) return true;
      if (slots_[i] == kEmpty) return false;
    }
  }
  void insert(uint64_t key) {
    if (2 * (size_ + 1) > slots_.size()) Grow();
    size_t i = Slot(key);
    while (slots_[i] != kEmpty) {
      if (slots_[i] == key) return;
      i = (i + 1) & mask_;
    }
    slots_[i] = key;
    ++size_;
  }

 private:
  static constexpr uint64_t kEmpty = ~uint64_t{0};
  size_t Slot(uint64_t key) const {
    return static_cast<size_t>((key * 0x9E3779B97F4A7C15ull) >> shift_) & mask_;
  }
  void Grow() {
    std::vector<uint64_t> old = std::move(slots_);
    const size_t n = old.empty() ? 1024 : 2 * old.size();
    slots_.assign(n, kEmpty);
    mask_ = n - 1;
    shift_ = 64;
    for (size_t k = n; k > 1; k >>= 1) --shift_;
    size_ = 0;
    for (const uint64_t key : old)
      if (key != kEmpty) insert(key);
  }
  std::vector<uint64_t> slots_;
  size_t mask_ = 0, size_ = 0;
  int shift_ = 64;
};

}  // namespace

struct WallMap::Impl {
  struct Cell {
    Eigen::Matrix3d information = Eigen::Matrix3d::Zero();   // Σ Σᵢ⁻¹.
    Eigen::Vector3d eta = Eigen::Vector3d::Zero();           // Σ Σᵢ⁻¹ pᵢ.
    Eigen::Vector3d toward_water = Eigen::Vector3d::Zero();  // Σ unit(p_WT − p_W).
    int count = 0;
  };

  explicit Impl(const MapOptions& o) : options(o), tree(o.octree_resolution_m) {}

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
  // Free keys of the last few rod samples (packed, see Pack), deduplicated
  // (sorted, made unique) before they reach the tree: consecutive samples of a
  // sweep cross mostly the same voxels (the tip moves ≈ 3 mm per frame, the
  // voxels are 1 cm). One miss per batch already makes an unknown voxel free.
  // A vector, not a hash set: no allocation per key once it has grown.
  std::vector<uint64_t> pending_free;
  // The voxels a contact touched: occupied for good (AddContact sets them to
  // at least one hit, and free-space updates skip them), so this set answers
  // "occupied?" without a tree search.
  std::unordered_set<uint64_t> touched;
  // The voxels whose log-odds reached the lower clamp: a miss leaves them as
  // they are (OctoMap's updateNode returns early after a search of the tree),
  // and only a contact raises them (and then they are in `touched`), so the
  // search is skipped. Most free-space updates of a sweep land here.
  KeySet saturated_free;
  int pending_samples = 0;
  static constexpr int kCarveBatch = 8;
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

  void FlushFree() {
    // Nothing pending: no write at all (the const queries call this).
    if (pending_free.empty() && pending_samples == 0) return;
    if (!pending_free.empty()) inner_current = false;
    std::sort(pending_free.begin(), pending_free.end());
    pending_free.erase(std::unique(pending_free.begin(), pending_free.end()),
                       pending_free.end());
    const float clamped_free = tree.getClampingThresMinLog();
    for (const uint64_t k : pending_free) {
      if (touched.count(k) != 0) continue;  // Touched: wall.
      // Lazy: the inner nodes are brought up to date (and the tree pruned)
      // before the map is written; leaf queries do not need them.
      const octomap::OcTreeNode* leaf =
          tree.updateNode(Unpack(k), false, /*lazy_eval=*/true);
      if (leaf != nullptr && leaf->getLogOdds() <= clamped_free) saturated_free.insert(k);
    }
    pending_free.clear();
    pending_samples = 0;
  }
  std::vector<Eigen::Vector3d> tip_path;
  std::unordered_map<int64_t, int> tip_cell;
  double tip_radius = 0.0;
  MapSummary counts;

  void CarveSegment(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    if ((b - a).squaredNorm() == 0.0) return;
    if (!tree.computeRayKeys(ToOcto(a), ToOcto(b), ray)) return;  // Outside the tree.
    for (const octomap::OcTreeKey& k : ray) {
      const uint64_t packed = Pack(k);
      // Skipped at the flush anyway (saturated, or touched since: skipped
      // then too); filtered here so that the batch sorted is short.
      if (!saturated_free.contains(packed)) pending_free.push_back(packed);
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
  octomap::OcTreeNode* node = m.tree.updateNode(k, true);
  if (node != nullptr && !m.tree.isNodeOccupied(node))
    m.tree.setNodeValue(k, m.tree.getProbHitLog());
  m.inner_current = false;
  m.touched.insert(Impl::Pack(k));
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
  impl_->FlushFree();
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
  impl_->FlushFree();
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

void WallMap::Finalize() {
  Impl& m = *impl_;
  m.FlushFree();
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
  impl_->FlushFree();
  const octomap::OcTree& tree = impl_->tree;
  std::vector<MapVoxel> out;
  out.reserve(tree.getNumLeafNodes());
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    MapVoxel v;
    const octomap::point3d c = it.getCoordinate();
    v.center_W = Eigen::Vector3d(c.x(), c.y(), c.z());
    v.size_m = it.getSize();
    v.occupied = tree.isNodeOccupied(*it);
    out.push_back(v);
  }
  return out;
}

int WallMap::Occupancy(const Eigen::Vector3d& p_W) const {
  impl_->FlushFree();
  if (!Finite(p_W)) return -1;
  const octomap::OcTreeNode* node = impl_->tree.search(ToOcto(p_W));
  if (node == nullptr) return -1;
  return impl_->tree.isNodeOccupied(node) ? 1 : 0;
}

std::vector<Eigen::Vector3d> WallMap::TipPath() const { return impl_->tip_path; }
double WallMap::tip_radius_m() const { return impl_->tip_radius; }
std::size_t WallMap::octree_memory_bytes() const {
  impl_->FlushFree();
  return impl_->tree.memoryUsage();
}
const MapOptions& WallMap::options() const { return impl_->options; }

MapSummary WallMap::Summary() const {
  impl_->FlushFree();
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
