#include "feeler/geometry/wall_config.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <set>

#include "feeler/geometry/wall.h"

namespace feeler::geometry {
namespace {

std::string WallsDir() { return std::string(FEELER_SOURCE_DIR) + "/data/walls"; }

bool Parse(const std::string& text, WallConfig* c, std::string* error) {
  return ParseWallConfig(text, "w.yaml", c, error);
}

TEST(WallConfig, EveryShippedExampleParsesBuildsAndRoundTrips) {
  int count = 0;
  std::set<std::string> types;
  for (const auto& entry : std::filesystem::directory_iterator(WallsDir())) {
    if (entry.path().extension() != ".yaml") continue;
    ++count;
    WallConfig c;
    std::string error;
    ASSERT_TRUE(LoadWallConfig(entry.path().string(), &c, &error)) << error;
    types.insert(c.type);
    auto wall = MakeWall(c, WallsDir(), &error);
    ASSERT_TRUE(wall) << entry.path() << ": " << error;
    EXPECT_GT(wall->ToMesh().triangles.size(), 0u) << entry.path();
    // Written and read back: the same config.
    const std::string yaml = WallConfigToYaml(c);
    WallConfig back;
    ASSERT_TRUE(Parse(yaml, &back, &error)) << error << "\n" << yaml;
    EXPECT_EQ(WallConfigToYaml(back), yaml);
  }
  EXPECT_GE(count, 7);
  EXPECT_EQ(types.size(), 7u);  // One example per type at least.
}

TEST(WallConfig, WriterEmitsOnlyTheActiveSection) {
  WallConfig c;
  c.type = "cylinder";
  const std::string yaml = WallConfigToYaml(c);
  EXPECT_NE(yaml.find("cylinder:"), std::string::npos);
  EXPECT_EQ(yaml.find("plane:"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("extent:"), std::string::npos);
}

TEST(WallConfig, RejectsUnknownKeysAndSectionsOfAnotherType) {
  WallConfig c;
  std::string error;
  EXPECT_FALSE(Parse("type: plane\nplane:\n  pointt_m: [0, 0, 0]\n", &c, &error));
  EXPECT_EQ(error, "w.yaml:3: plane.pointt_m: unknown key");
  c = WallConfig();
  EXPECT_FALSE(Parse("type: plane\nradius_m: 1\n", &c, &error));
  EXPECT_EQ(error, "w.yaml:2: radius_m: unknown key");
  c = WallConfig();
  EXPECT_FALSE(Parse("type: plane\ncylinder:\n  radius_m: 1\n", &c, &error));
  EXPECT_EQ(error, "w.yaml:2: cylinder: section does not match type 'plane'");
  c = WallConfig();
  EXPECT_FALSE(Parse("type: sphere\n", &c, &error));
  EXPECT_EQ(error,
            "w.yaml:1: type: must be one of plane, polyline, cylinder, corner, "
            "corrugated, step, mesh, got 'sphere'");
  c = WallConfig();
  EXPECT_FALSE(
      Parse("type: mesh\nmesh:\n  file: a.ply\nextent:\n  z_m: [0, 1]\n", &c, &error));
  EXPECT_EQ(error, "w.yaml:4: extent: unknown key");
}

TEST(WallConfig, PolylineVerticesAreAListOfPairs) {
  WallConfig c;
  std::string error;
  ASSERT_TRUE(Parse(
      "type: polyline\npolyline:\n  vertices_m: [[0, -1], [0, 0], [1, 2]]\n", &c, &error))
      << error;
  ASSERT_EQ(c.polyline.vertices_m.rows(), 3);
  EXPECT_EQ(c.polyline.vertices_m(2, 1), 2.0);
  c = WallConfig();
  EXPECT_FALSE(Parse("type: polyline\npolyline:\n  vertices_m: [[0, -1], [0, 0, 3]]\n",
                     &c, &error));
  EXPECT_EQ(error, "w.yaml:3: polyline.vertices_m[1]: expected a row of 2 numbers");
  c = WallConfig();
  EXPECT_FALSE(Parse("type: polyline\npolyline:\n  vertices_m: [[0, 0]]\n", &c, &error));
  EXPECT_EQ(error, "w.yaml: polyline.vertices_m: needs at least 2 vertices [x, y]");
}

TEST(WallConfig, GeometricRulesAreCheckedWithTheKeyName) {
  struct Case {
    std::string text, message;
  } cases[] = {
      {"type: cylinder\ncylinder:\n  radius_m: -0.2\n",
       "w.yaml:3: cylinder.radius_m: must be > 0, got -0.2"},
      {"type: cylinder\ncylinder:\n  z_min_m: 1\n  z_max_m: 0\n",
       "w.yaml: cylinder.z_max_m: must be > z_min_m"},
      {"type: plane\nplane:\n  normal: [0, 0, 0]\n",
       "w.yaml: plane.normal: must be a non-zero vector"},
      {"type: corrugated\ncorrugated:\n  normal: [1, 0, 0]\n  along: [2, 0, 0]\n",
       "w.yaml: corrugated.along: must not be parallel to the normal"},
      {"type: polyline\npolyline:\n  vertices_m: [[0, 0], [1, 0], [1, 1], [0.5, -1]]\n",
       "w.yaml: polyline.vertices_m: the path (with its end rays) intersects itself"},
      {"type: polyline\npolyline:\n  vertices_m: [[0, 0], [1, 0], [0.5, 0]]\n",
       "w.yaml: polyline.vertices_m: the path folds back on itself at vertex 1"},
      {"type: corner\ncorner:\n  heading_1_rad: 1.0\n  heading_2_rad: "
       "7.283185307179586\n",
       "w.yaml: corner.heading_2_rad: the two walls must not coincide (opening angle "
       "heading_2 - heading_1 must be in (0, 2 pi))"},
      {"type: plane\nextent:\n  along_m: [1, -1]\n",
       "w.yaml: extent.along_m: must be [min, max] with max > min"},
      {"type: mesh\nmesh:\n  transform: {yaw_rad: 1}\n",
       "w.yaml: mesh.file: must name a PLY file"},
  };
  for (const Case& c : cases) {
    WallConfig config;
    std::string error;
    EXPECT_FALSE(Parse(c.text, &config, &error)) << c.text;
    EXPECT_EQ(error, c.message);
  }
}

TEST(MakeWall, BadConfigsAndMissingMeshFilesGiveErrorsNotCrashes) {
  WallConfig c;
  c.type = "cylinder";
  c.cylinder.radius_m = 0.0;
  std::string error;
  EXPECT_FALSE(MakeWall(c, "", &error));
  EXPECT_EQ(error, "wall: cylinder.radius_m: must be > 0, got 0");
  c = WallConfig();
  c.type = "mesh";
  c.mesh.file = "no_such_wall.ply";
  EXPECT_FALSE(MakeWall(c, "/tmp", &error));
  EXPECT_EQ(
      error,
      "mesh.file: cannot find 'no_such_wall.ply' (looked in '/tmp' and data/walls/)");
  // A file that is not a PLY: the PLY reader's message, with the file name.
  c.mesh.file = WallsDir() + "/plane.yaml";
  EXPECT_FALSE(MakeWall(c, "", &error));
  EXPECT_EQ(error, "plane.yaml:1: not a PLY file (the first line must be 'ply')");
}

TEST(MakeWall, MeshFileIsFoundInDataWallsAndTransformed) {
  WallConfig c;
  c.type = "mesh";
  c.mesh.file = "rough_quay_wall.ply";
  c.mesh.transform.translation_m = Eigen::Vector3d(1.0, 0.0, 0.0);
  c.mesh.transform.yaw_rad = 3.14159265358979323846;  // Now facing +x, at x = 1.
  std::string error;
  auto wall = MakeWall(c, "/nonexistent", &error);
  ASSERT_TRUE(wall) << error;
  EXPECT_GT(wall->SignedDistance({1.3, 0.0, -1.0}), 0.2);
  EXPECT_LT(wall->SignedDistance({0.7, 0.0, -1.0}), -0.2);
}

}  // namespace
}  // namespace feeler::geometry
