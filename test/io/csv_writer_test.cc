#include "feeler/io/csv_writer.h"

#include <gtest/gtest.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

namespace feeler::io {
namespace {

std::string ReadAll(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

std::string Printf(const char* format, double v) {
  char buf[400];
  std::snprintf(buf, sizeof(buf), format, v);
  return buf;
}

TEST(CsvWriter, WritesTheSameTextAsPrintf) {
  const std::string path = ::testing::TempDir() + "/csv_writer_printf.csv";
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> mantissa(-1.0, 1.0);
  std::uniform_int_distribution<int> exponent(-12, 12);
  std::vector<double> values{0.0,     -0.0, 1.0,  -1.0,     0.5,    1e-300,
                             1.7e308, NAN,  -NAN, INFINITY, 2.5e-7, 123456789.125};
  for (int i = 0; i < 2000; ++i)
    values.push_back(mantissa(rng) * std::pow(10.0, exponent(rng)));
  std::string expected = "a,b,c,d\n";
  std::string error;
  {
    CsvWriter w;
    ASSERT_TRUE(w.Open(path, "a,b,c,d", &error)) << error;
    for (double v : values) {
      const int64_t i =
          static_cast<int64_t>(std::isfinite(v) && std::abs(v) < 9e18 ? v : 0);
      w.Int(i).Fixed(v, 9).General(v, 7).General(v, 10);
      w.EndRow();
      expected += std::to_string(i) + "," + Printf("%.9f", v) + "," + Printf("%.7g", v) +
                  "," + Printf("%.10g", v) + "\n";
    }
    ASSERT_TRUE(w.Close(&error)) << error;
  }
  EXPECT_EQ(ReadAll(path), expected);
}

TEST(CsvWriter, ShortestReadsBackExactlyAndSeparatorIsConfigurable) {
  const std::string path = ::testing::TempDir() + "/csv_writer_tum.txt";
  std::string error;
  CsvWriter w(' ');
  ASSERT_TRUE(w.Open(path, "", &error)) << error;
  const double v = 0.1 + 0.2;  // 0.30000000000000004
  w.Shortest(v).Text("x").Int(-5);
  w.EndRow();
  ASSERT_TRUE(w.Close(&error)) << error;
  const std::string text = ReadAll(path);
  EXPECT_EQ(text, "0.30000000000000004 x -5\n");
  EXPECT_EQ(std::stod(text), v);
}

TEST(CsvWriter, RowsLongerThanTheBufferAreWrittenWhole) {
  const std::string path = ::testing::TempDir() + "/csv_writer_long.csv";
  std::string error;
  const std::string big(200000, 'z');  // over the 64 KiB buffer
  CsvWriter w;
  ASSERT_TRUE(w.Open(path, "h", &error));
  w.Int(1).Text(big).Int(2);
  w.EndRow();
  ASSERT_TRUE(w.Close(&error)) << error;
  EXPECT_EQ(ReadAll(path), "h\n1," + big + ",2\n");
}

TEST(CsvWriter, ReportsUncreatableFilesAndFailedWrites) {
  std::string error;
  CsvWriter w;
  EXPECT_FALSE(w.Open("/nonexistent_dir_feeler/x.csv", "a", &error));
  EXPECT_NE(error.find("/nonexistent_dir_feeler/x.csv: cannot create the file"),
            std::string::npos)
      << error;
  if (!std::filesystem::exists("/dev/full")) GTEST_SKIP() << "no /dev/full";
  ASSERT_TRUE(w.Open("/dev/full", "a", &error)) << error;
  for (int i = 0; i < 100000; ++i) {  // several buffers: the writes reach the device
    w.Fixed(i, 3);
    w.EndRow();
  }
  EXPECT_EQ(std::fopen("/nonexistent_dir_feeler/y", "r"), nullptr);  // errno: ENOENT
  EXPECT_FALSE(w.Close(&error));
  EXPECT_NE(error.find("/dev/full: write failed"), std::string::npos) << error;
  // The reason is that of the failed write, not of a later call.
  EXPECT_NE(error.find(std::strerror(ENOSPC)), std::string::npos) << error;
}

}  // namespace
}  // namespace feeler::io
