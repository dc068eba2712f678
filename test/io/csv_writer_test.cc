#include "feeler/io/csv_writer.h"

#include <gtest/gtest.h>

#include <cerrno>
#include <charconv>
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

// Fixed and General format most values by integer arithmetic and the rest
// by std::to_chars (csv_writer.cc): every precision, over magnitudes from
// 1e-24 to 1e24, values that are exact binary fractions (exact decimal ties
// at a fixed precision: 0.0078125 at 6 decimals), the neighbours of decimal
// ties and of powers of ten (where the rounding carries into a new digit and
// %g's exponent changes), signed zeros, NaN and infinities: the text must be
// std::to_chars' to the byte (it is printf's, as the test above checks).
TEST(CsvWriter, FastFormattingIsByteIdenticalToToChars) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::uniform_int_distribution<int> exponent(-24, 24);
  std::vector<double> values{0.0,    -0.0,   NAN,  -NAN,  INFINITY, -INFINITY,
                             1e-310, 5e-324, 0.5,  1.5,   2.5,      0.0078125,
                             0.125,  -0.375, 1e15, 4.5e15};
  for (int i = 0; i < 6000; ++i)
    values.push_back(unit(rng) * std::pow(10.0, exponent(rng)));
  for (int i = 0; i < 3000; ++i) {
    // k / 2^n: exact in binary, often an exact decimal tie.
    const double k = std::floor(unit(rng) * 1e6);
    values.push_back(std::ldexp(k, -std::uniform_int_distribution<int>(1, 30)(rng)));
  }
  for (int e = -20; e <= 20; ++e) {
    for (int d = 1; d <= 9; ++d) {
      // 9.99…95 × 10^e and 1.0…05 × 10^e with d digits: ties at d (or d + 1)
      // significant digits, and their neighbours one ulp away.
      for (double base :
           {10.0 - 5.0 * std::pow(10.0, -d), 1.0 + 5.0 * std::pow(10.0, -d)}) {
        const double v = base * std::pow(10.0, e);
        for (double w : {v, std::nextafter(v, 0.0), std::nextafter(v, INFINITY)})
          for (double s : {w, -w}) values.push_back(s);
      }
    }
  }
  const std::string path = ::testing::TempDir() + "/csv_writer_fast.csv";
  std::string expected, error;
  char buf[400];
  {
    CsvWriter w;
    ASSERT_TRUE(w.Open(path, "", &error)) << error;
    for (double v : values) {
      for (int p = 0; p <= 17; ++p) {
        w.Fixed(v, p).General(v, p);
        expected += std::string(buf, std::to_chars(buf, buf + sizeof(buf), v,
                                                   std::chars_format::fixed, p)
                                         .ptr) +
                    "," +
                    std::string(buf, std::to_chars(buf, buf + sizeof(buf), v,
                                                   std::chars_format::general, p)
                                         .ptr);
        expected += p == 17 ? "\n" : ",";
      }
      w.EndRow();
    }
    ASSERT_TRUE(w.Close(&error)) << error;
  }
  const std::string got = ReadAll(path);
  // The first differing row, for the message.
  if (got != expected) {
    size_t at = 0;
    while (at < got.size() && at < expected.size() && got[at] == expected[at]) ++at;
    const size_t row = expected.rfind('\n', at) + 1;
    FAIL() << "got      " << got.substr(row, expected.find('\n', at) - row)
           << "\nexpected " << expected.substr(row, expected.find('\n', at) - row);
  }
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
