#include "feeler/geometry/ply_io.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <random>

namespace feeler::geometry {
namespace {

TriangleMesh RandomMesh(int seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  TriangleMesh m;
  for (int i = 0; i < 200; ++i) m.vertices.emplace_back(u(rng), u(rng), u(rng));
  std::uniform_int_distribution<int> idx(0, 199);
  for (int i = 0; i < 300; ++i) m.triangles.emplace_back(idx(rng), idx(rng), idx(rng));
  return m;
}

std::string TempPath(const std::string& name) {
  return std::string(FEELER_BINARY_DIR) + "/" + name;
}

TEST(Ply, BinaryAndAsciiRoundTripsAreExactInDoublePrecision) {
  const TriangleMesh m = RandomMesh(31);
  for (const PlyFormat format : {PlyFormat::kBinaryLittleEndian, PlyFormat::kAscii}) {
    PlyWriteOptions options;
    options.format = format;
    options.comment = "feeler test";
    const std::string path =
        TempPath(format == PlyFormat::kAscii ? "rt_ascii.ply" : "rt_binary.ply");
    std::string error;
    ASSERT_TRUE(WritePly(path, m, &error, options)) << error;
    TriangleMesh back;
    ASSERT_TRUE(ReadPly(path, &back, &error)) << error;
    ASSERT_EQ(back.vertices.size(), m.vertices.size());
    ASSERT_EQ(back.triangles.size(), m.triangles.size());
    for (size_t i = 0; i < m.vertices.size(); ++i)
      EXPECT_EQ(back.vertices[i], m.vertices[i]);
    for (size_t i = 0; i < m.triangles.size(); ++i)
      EXPECT_EQ(back.triangles[i], m.triangles[i]);
  }
}

TEST(Ply, FloatRoundTripKeepsSinglePrecision) {
  const TriangleMesh m = RandomMesh(32);
  PlyWriteOptions options;
  options.double_precision = false;
  TriangleMesh back;
  std::string error;
  ASSERT_TRUE(ParsePly(PlyToString(m, options), "f.ply", &back, &error)) << error;
  for (size_t i = 0; i < m.vertices.size(); ++i)
    EXPECT_LT((back.vertices[i] - m.vertices[i]).norm(), 1e-6);
}

TEST(Ply, WrittenHeaderIsTheStandardOne) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  m.triangles = {{0, 1, 2}};
  const std::string s = PlyToString(m);
  EXPECT_EQ(s.substr(0, s.find("end_header") + 11),
            "ply\nformat binary_little_endian 1.0\nelement vertex 3\n"
            "property double x\nproperty double y\nproperty double z\nelement face 1\n"
            "property list uchar int vertex_indices\nend_header\n");
  EXPECT_EQ(s.size(), s.find("end_header") + 11 + 3 * 24 + 13);
}

TEST(Ply, ReadsAsciiWithExtraPropertiesQuadsCommentsAndOtherElements) {
  const std::string text =
      "ply\r\nformat ascii 1.0\r\ncomment made by hand\nobj_info x\n"
      "element vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
      "property float nx\nproperty uchar red\n"
      "element face 1\nproperty uchar flags\nproperty list uchar uint vertex_index\n"
      "element edge 1\nproperty int vertex1\nproperty int vertex2\n"
      "end_header\n"
      "0 0 0 0 1\n1 0 0 0 2\n1 1 0 0 3\n0 1 0.5 0 4\n"
      "7 4 0 1 2 3\n"
      "0 1\n";
  TriangleMesh m;
  std::string error;
  ASSERT_TRUE(ParsePly(text, "hand.ply", &m, &error)) << error;
  ASSERT_EQ(m.vertices.size(), 4u);
  EXPECT_EQ(m.vertices[3], Eigen::Vector3d(0, 1, 0.5));
  ASSERT_EQ(m.triangles.size(), 2u);  // The quad as a fan.
  EXPECT_EQ(m.triangles[0], Eigen::Vector3i(0, 1, 2));
  EXPECT_EQ(m.triangles[1], Eigen::Vector3i(0, 2, 3));
}

// PCL's default: float vertices, uchar count, int indices; also big endian.
TEST(Ply, ReadsBinaryFloatLittleAndBigEndian) {
  for (const bool big : {false, true}) {
    std::string s = std::string("ply\nformat ") +
                    (big ? "binary_big_endian" : "binary_little_endian") +
                    " 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                    "property float z\nelement face 1\n"
                    "property list uchar int vertex_indices\nend_header\n";
    auto put = [&](auto x) {
      char b[sizeof(x)];
      std::memcpy(b, &x, sizeof(x));
      if (big) std::reverse(b, b + sizeof(x));
      s.append(b, sizeof(x));
    };
    const float v[9] = {0, 0, 0, 1.5f, 0, 0, 0, 2.25f, -1};
    for (float f : v) put(f);
    put(static_cast<uint8_t>(3));
    for (int32_t i : {0, 1, 2}) put(i);
    TriangleMesh m;
    std::string error;
    ASSERT_TRUE(ParsePly(s, "pcl.ply", &m, &error)) << error;
    ASSERT_EQ(m.vertices.size(), 3u);
    EXPECT_EQ(m.vertices[2], Eigen::Vector3d(0, 2.25, -1));
    EXPECT_EQ(m.triangles[0], Eigen::Vector3i(0, 1, 2));
  }
}

TEST(Ply, MalformedFilesAreRejectedNamingTheFileAndTheProblem) {
  const std::string head =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
      "property double z\nelement face 1\nproperty list uchar int vertex_indices\n"
      "end_header\n";
  const std::string verts = "0 0 0\n1 0 0\n0 1 0\n";
  struct Case {
    std::string bytes, message;
  } cases[] = {
      {"OFF\n3 1 0\n", "bad.ply:1: not a PLY file (the first line must be 'ply')"},
      {"ply\nformat ascii 1.0\nelement vertex 3\n", "bad.ply: no end_header line"},
      {"ply\nformat ascii 2.0 x\nend_header\n", "bad.ply:2: malformed format line"},
      {"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n",
       "bad.ply:4: unknown property type 'quad'"},
      {"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n",
       "bad.ply:3: element vertex: needs scalar properties x, y and z"},
      {head + verts + "3 0 1 7\n",
       "bad.ply:13: face 0: vertex index 7 out of range [0, 2]"},
      // Found by the PLY fuzz target: an index beyond every integer type (UB in the
      // message's cast), and NaN.
      {head + verts + "3 0 1 3.3e40\n",
       "bad.ply:13: face 0: vertex index 3.3e+40 out of range [0, 2]"},
      // Found by the PLY fuzz target: a second face element without indices
      // read the first one's property index out of its bounds.
      {"ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
       "property double z\nelement face 1\nproperty list uchar int vertex_indices\n"
       "element face 1\nproperty float x\nend_header\n",
       "bad.ply:9: element face: given twice"},
      {head + verts + "3 0 1 nan\n",
       "bad.ply:13: element face 0, property vertex_indices: expected an integer, got "
       "'nan'"},
      {head + verts + "2 0 1\n",
       "bad.ply:13: face 0: a polygon needs at least 3 vertices, got 2"},
      {head + "0 0 0\n1 zero 0\n",
       "bad.ply:11: element vertex 1, property y: expected a number, got 'zero'"},
      {head + verts,
       "bad.ply:13: element face 0, property vertex_indices: unexpected end "
       "of file"},
  };
  for (const Case& c : cases) {
    TriangleMesh m;
    std::string error;
    EXPECT_FALSE(ParsePly(c.bytes, "bad.ply", &m, &error)) << c.message;
    EXPECT_EQ(error, c.message);
  }
  // Truncated binary data and an impossible element count.
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  m.triangles = {{0, 1, 2}};
  std::string bytes = PlyToString(m);
  std::string error;
  TriangleMesh back;
  EXPECT_FALSE(ParsePly(bytes.substr(0, bytes.size() - 5), "cut.ply", &back, &error));
  EXPECT_NE(error.find("cut.ply: element face 0"), std::string::npos) << error;
  EXPECT_NE(error.find("truncated"), std::string::npos) << error;
  std::string huge = bytes;
  huge.replace(huge.find("vertex 3"), 8, "vertex 99999999");
  EXPECT_FALSE(ParsePly(huge, "huge.ply", &back, &error));
  EXPECT_EQ(error,
            "huge.ply:3: element vertex: count 99999999 exceeds the size of the file");
  EXPECT_FALSE(ReadPly("/nonexistent/wall.ply", &back, &error));
  EXPECT_EQ(error, "/nonexistent/wall.ply: cannot open the PLY file");
}

TEST(Ply, WritingAnInvalidMeshFails) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}};
  m.triangles = {{0, 0, 1}};
  std::string error;
  EXPECT_FALSE(WritePly(TempPath("invalid.ply"), m, &error));
  EXPECT_NE(error.find("vertex index 1 out of range"), std::string::npos) << error;
}

}  // namespace
}  // namespace feeler::geometry
