// The exported files read back with PCL's and OctoMap's own readers.
#include <gtest/gtest.h>
#include <octomap/OcTree.h>
#include <pcl/PCLPointCloud2.h>
#include <pcl/PolygonMesh.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_types.h>

#include <filesystem>
#include <fstream>
#include <set>

#include "feeler/mapping/wall_map.h"

namespace feeler::mapping {
namespace {

namespace fs = std::filesystem;

// A small synthetic patch of the wall x = 1 (water on −x), touched on a 4 mm
// grid three times per point, with the rod reaching it from x = 0.6.
WallMap MakePatchMap() {
  WallMap map;
  const Eigen::Matrix3d cov = Eigen::Vector3d(1e-6, 4e-6, 4e-6).asDiagonal();
  for (int pass = 0; pass < 3; ++pass)
    for (int i = 0; i < 15; ++i)
      for (int j = 0; j < 15; ++j) {
        contact::ContactPoint c;
        c.p_WC = Eigen::Vector3d(1.0, 0.0021 + 0.005 * i, -0.3021 - 0.005 * j);
        c.cov_W = cov;
        c.p_WT = c.p_WC - Eigen::Vector3d(0.004, 0, 0);
        EXPECT_TRUE(map.AddContact(c));
        contact::RodSample s;
        s.p_WT = c.p_WT;
        s.p_WA = Eigen::Vector3d(0.6, c.p_WC.y() - 0.2, c.p_WC.z());
        s.p_W_mid = 0.5 * (s.p_WA + s.p_WT);
        s.tip_radius_m = 0.004;
        s.in_contact = true;
        EXPECT_TRUE(map.AddRodSample(s));
      }
  return map;
}

TEST(MapExport, FilesReadBackWithPclAndOctomap) {
  WallMap map = MakePatchMap();
  const std::string dir =
      (fs::temp_directory_path() / ("feeler_map_export_" + std::to_string(::getpid())))
          .string();
  fs::remove_all(dir);
  std::string error;
  ASSERT_TRUE(map.Write(dir, &error)) << error;
  const auto points = map.FusedPoints();
  ASSERT_EQ(points.size(), 225u);

  // map.pcd: binary, with the covariance fields.
  {
    std::ifstream in(dir + "/map.pcd");
    std::string line, data;
    while (std::getline(in, line))
      if (line.rfind("DATA", 0) == 0) {
        data = line;
        break;
      }
    EXPECT_EQ(data, "DATA binary");
  }
  pcl::PCLPointCloud2 blob;
  ASSERT_EQ(pcl::io::loadPCDFile(dir + "/map.pcd", blob), 0);
  std::set<std::string> fields;
  for (const auto& f : blob.fields) fields.insert(f.name);
  for (const char* name : {"x", "y", "z", "normal_x", "normal_y", "normal_z", "cov_xx",
                           "cov_xy", "cov_xz", "cov_yy", "cov_yz", "cov_zz", "count"})
    EXPECT_EQ(fields.count(name), 1u) << name;
  EXPECT_EQ(blob.width * blob.height, points.size());
  pcl::PointCloud<pcl::PointNormal> cloud;
  ASSERT_EQ(pcl::io::loadPCDFile(dir + "/map.pcd", cloud), 0);
  ASSERT_EQ(cloud.size(), points.size());
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    EXPECT_NEAR(cloud[i].x, points[i].p_W.x(), 1e-6);  // Float storage.
    EXPECT_NEAR(cloud[i].z, points[i].p_W.z(), 1e-6);
    EXPECT_NEAR(cloud[i].normal_x, -1.0, 1e-3);  // The patch is flat, water on −x.
  }

  // surface.ply through PCL's PLY reader.
  pcl::PolygonMesh mesh;
  ASSERT_EQ(pcl::io::loadPLYFile(dir + "/surface.ply", mesh), 0);
  EXPECT_EQ(mesh.polygons.size(), map.surface().triangles.size());
  // A 15 × 15 grid triangulates into about 2 × 14 × 14 = 392 triangles.
  EXPECT_GT(mesh.polygons.size(), 300u);

  // map.bt through OctoMap's reader.
  octomap::OcTree tree(0.1);
  ASSERT_TRUE(tree.readBinary(dir + "/map.bt"));
  EXPECT_DOUBLE_EQ(tree.getResolution(), map.options().octree_resolution_m);
  EXPECT_EQ(tree.getNumLeafNodes(), map.Voxels().size());
  const octomap::OcTreeNode* hit = tree.search(1.0, 0.0021, -0.3021);
  ASSERT_NE(hit, nullptr);
  EXPECT_TRUE(tree.isNodeOccupied(hit));
  const octomap::OcTreeNode* water = tree.search(0.8, 0.0021 - 0.1, -0.3021);
  ASSERT_NE(water, nullptr);
  EXPECT_FALSE(tree.isNodeOccupied(water));
  fs::remove_all(dir);
}

TEST(MapExport, UnwritableDirectoryIsAnError) {
  WallMap map = MakePatchMap();
  std::string error;
  EXPECT_FALSE(map.Write("/proc/feeler_cannot_write_here", &error));
  EXPECT_FALSE(error.empty());
}

}  // namespace
}  // namespace feeler::mapping
