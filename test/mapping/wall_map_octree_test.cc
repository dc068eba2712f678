// WallMap's octree against OctoMap driven directly, one updateNode per miss:
// the map's per-voxel miss counts must give the same tree, byte for byte.
#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <random>
#include <sstream>
#include <string>
#include <unordered_set>
#include <vector>

#include "common/temp_dir.h"
#include "feeler/mapping/wall_map.h"

namespace feeler::mapping {
namespace {

octomap::point3d ToOcto(const Eigen::Vector3d& p) {
  return octomap::point3d(static_cast<float>(p.x()), static_cast<float>(p.y()),
                          static_cast<float>(p.z()));
}

uint64_t Pack(const octomap::OcTreeKey& k) {
  return (uint64_t{k[0]} << 32) | (uint64_t{k[1]} << 16) | uint64_t{k[2]};
}

// The octree as WallMap documents it, built the plain way: every batch of 8
// samples' ray voxels once each, a miss each (lazily), touched voxels
// skipped; a contact a hit, raised to one hit's log-odds if still free.
class ReferenceTree {
 public:
  explicit ReferenceTree(const MapOptions& o)
      : options_(o), tree_(o.octree_resolution_m) {}

  void AddRodSample(const contact::RodSample& s) {
    const double l2 = (s.p_WT - s.p_W_mid).norm();
    const double l1 = (s.p_W_mid - s.p_WA).norm();
    const double stop = options_.free_stop_m;
    if (stop < l2) {
      Carve(s.p_WA, s.p_W_mid);
      Carve(s.p_W_mid, s.p_WT + (s.p_W_mid - s.p_WT) * (stop / l2));
    } else if (stop < l1 + l2) {
      Carve(s.p_WA, s.p_W_mid + (s.p_WA - s.p_W_mid) * ((stop - l2) / l1));
    }
    if (++samples_ == 8) Flush();
  }

  void AddContact(const Eigen::Vector3d& p_WC) {
    octomap::OcTreeKey k;
    if (!tree_.coordToKeyChecked(ToOcto(p_WC), k)) return;
    octomap::OcTreeNode* node = tree_.updateNode(k, true);
    if (node != nullptr && !tree_.isNodeOccupied(node))
      tree_.setNodeValue(k, tree_.getProbHitLog());
    touched_.insert(Pack(k));
  }

  std::string Binary() {
    Flush();
    tree_.updateInnerOccupancy();
    tree_.prune();
    std::ostringstream s;
    tree_.writeBinaryConst(s);
    return s.str();
  }

 private:
  void Carve(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    if ((b - a).squaredNorm() == 0.0) return;
    if (!tree_.computeRayKeys(ToOcto(a), ToOcto(b), ray_)) return;
    for (const octomap::OcTreeKey& k : ray_) pending_.push_back(k);
  }
  void Flush() {
    std::sort(pending_.begin(), pending_.end(),
              [](const auto& a, const auto& b) { return Pack(a) < Pack(b); });
    pending_.erase(std::unique(pending_.begin(), pending_.end()), pending_.end());
    for (const octomap::OcTreeKey& k : pending_)
      if (touched_.count(Pack(k)) == 0) tree_.updateNode(k, false, /*lazy_eval=*/true);
    pending_.clear();
    samples_ = 0;
  }

  MapOptions options_;
  octomap::OcTree tree_;
  octomap::KeyRay ray_;
  std::vector<octomap::OcTreeKey> pending_;
  std::unordered_set<uint64_t> touched_;
  int samples_ = 0;
};

TEST(WallMapOctree, MissCountsGiveTheTreeOfOneUpdatePerMiss) {
  // Rods swept toward a wall at x = 0.5 m, tapping it now and then: voxels
  // crossed once, a few times and to saturation, touched before and after
  // rays crossed them, and contacts inside a batch of samples.
  const MapOptions options;
  WallMap map(options);
  ReferenceTree reference(options);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 3000; ++i) {
    const double t = i * 0.01;
    contact::RodSample s;
    s.pose_valid = true;
    s.tip_radius_m = 0.004;
    s.p_WA = Eigen::Vector3d(0.0, 0.3 * std::sin(0.2 * t), 0.2 * std::sin(0.05 * t));
    s.p_WT =
        Eigen::Vector3d(0.46 + 0.04 * std::abs(std::sin(t)) + 0.002 * u(rng),
                        s.p_WA.y() + 0.1 * std::sin(1.3 * t), s.p_WA.z() + 0.02 * u(rng));
    s.p_W_mid = 0.5 * (s.p_WA + s.p_WT) + Eigen::Vector3d(0, 0.02 * u(rng), 0);
    ASSERT_TRUE(map.AddRodSample(s));
    reference.AddRodSample(s);
    if (s.p_WT.x() > 0.495 || i % 97 == 0) {
      contact::ContactPoint c;
      c.p_WC = Eigen::Vector3d(0.5, s.p_WT.y(), s.p_WT.z());
      // Now and then a contact in the water, where rays have passed.
      if (i % 97 == 0) c.p_WC.x() = 0.2 + 0.1 * u(rng);
      c.p_WT = c.p_WC - Eigen::Vector3d(0.004, 0, 0);
      c.cov_W = Eigen::Matrix3d::Identity() * 1e-6;
      ASSERT_TRUE(map.AddContact(c));
      reference.AddContact(c.p_WC);
    }
  }
  const std::string expected = reference.Binary();
  testing::TempDir dir("wall_map_octree");
  std::string error;
  ASSERT_TRUE(map.Write(dir.str(), &error)) << error;
  std::ifstream f(dir / "map.bt", std::ios::binary);
  const std::string written((std::istreambuf_iterator<char>(f)),
                            std::istreambuf_iterator<char>());
  ASSERT_GT(expected.size(), 1000u);  // A tree of thousands of nodes.
  // The same header (node count, resolution) and the same nodes.
  EXPECT_TRUE(written == expected)
      << written.size() << " vs " << expected.size() << " bytes";
  const MapSummary summary = map.Summary();
  EXPECT_GT(summary.free_leaves, 100);
  EXPECT_GT(summary.occupied_leaves, 10);
}

TEST(WallMapOctree, GrownTableAndSyncMidwayGiveTheTreeOfOneUpdatePerMiss) {
  // Rods swept over a wide band (metres of water at 1 cm voxels), so that the
  // map's voxel table outgrows its first 2^16 slots (3/4 full: 49 152), and
  // the free space is written into the octree halfway (a query syncs it)
  // and then updated again: the tree must still be the reference's, byte for
  // byte (the voxels are written in depth-first order, not the table's).
  const MapOptions options;
  WallMap map(options);
  ReferenceTree reference(options);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 6000; ++i) {
    if (i == 3000) (void)map.Occupancy(Eigen::Vector3d::Zero());
    contact::RodSample s;
    s.pose_valid = true;
    s.tip_radius_m = 0.004;
    s.p_WA = Eigen::Vector3d(0.0, 1.5 * u(rng), 1.5 * u(rng));
    s.p_WT = s.p_WA + Eigen::Vector3d(0.45 + 0.05 * u(rng), 0.1 * u(rng), 0.1 * u(rng));
    s.p_W_mid = 0.5 * (s.p_WA + s.p_WT) + Eigen::Vector3d(0, 0.02 * u(rng), 0);
    ASSERT_TRUE(map.AddRodSample(s));
    reference.AddRodSample(s);
    if (i % 13 == 0) {
      contact::ContactPoint c;
      c.p_WC = s.p_WT + Eigen::Vector3d(0.004, 0, 0);
      c.p_WT = s.p_WT;
      c.cov_W = Eigen::Matrix3d::Identity() * 1e-6;
      ASSERT_TRUE(map.AddContact(c));
      reference.AddContact(c.p_WC);
    }
  }
  const std::string expected = reference.Binary();
  testing::TempDir dir("wall_map_octree_grown");
  std::string error;
  ASSERT_TRUE(map.Write(dir.str(), &error)) << error;
  std::ifstream f(dir / "map.bt", std::ios::binary);
  const std::string written((std::istreambuf_iterator<char>(f)),
                            std::istreambuf_iterator<char>());
  EXPECT_TRUE(written == expected)
      << written.size() << " vs " << expected.size() << " bytes";
  // Every leaf is one voxel of the table at least (a pruned leaf is eight
  // or more): more than 49 152 leaves means the table grew.
  const MapSummary summary = map.Summary();
  EXPECT_GT(summary.free_leaves + summary.occupied_leaves, 49152);
}

}  // namespace
}  // namespace feeler::mapping
