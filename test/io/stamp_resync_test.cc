// One bad stamp costs one row, not the rest of the file; a clock jump back is
// re-aligned and counted (csv_reader.h).
#include <gtest/gtest.h>

#include <functional>
#include <string>
#include <vector>

#include "common/temp_dir.h"
#include "feeler/io/log_directory.h"

namespace feeler::io {
namespace {

using testing::TempDir;

constexpr int64_t kStep = 10'000'000;  // 100 Hz

// A depth.csv of `n` rows every 10 ms from 1 s, with `edit` applied to the
// stamps (index → stamp).
std::string DepthCsv(int n, const std::function<std::string(int, int64_t)>& edit) {
  std::string text = "stamp_ns,depth_m\n";
  for (int i = 0; i < n; ++i) text += edit(i, 1'000'000'000 + i * kStep) + ",0.5\n";
  return text;
}

std::vector<int64_t> ReadStamps(const TempDir& d, RejectionLog* rej) {
  DepthStream s;
  std::string error;
  EXPECT_TRUE(s.Open(d / "depth.csv", &error)) << error;
  DepthRow row;
  std::vector<int64_t> stamps;
  while (s.Next(&row, rej)) stamps.push_back(row.stamp_ns);
  return stamps;
}

TEST(StampResync, AStampWithADigitAppendedCostsOnlyItsRow) {
  TempDir d;
  d.Write("depth.csv", DepthCsv(200, [](int i, int64_t t) {
            return std::to_string(t) + (i == 50 ? "7" : "");
          }));
  RejectionLog rej;
  const std::vector<int64_t> stamps = ReadStamps(d, &rej);
  // Before the lookahead, every row after line 52 was out of order (149 lost).
  EXPECT_EQ(stamps.size(), 199u);
  EXPECT_EQ(rej.total(), 1);
  EXPECT_EQ(rej.count("stamp_outlier"), 1);
  ASSERT_EQ(rej.examples().size(), 1u);
  EXPECT_EQ(rej.examples()[0].rfind("depth.csv:52: stamp_ns: ", 0), 0u)
      << rej.examples()[0];
}

TEST(StampResync, AStampWithADigitDroppedCostsOnlyItsRow) {
  TempDir d;
  d.Write("depth.csv", DepthCsv(200, [](int i, int64_t t) {
            const std::string s = std::to_string(t);
            return i == 50 ? s.substr(0, s.size() - 1) : s;
          }));
  RejectionLog rej;
  EXPECT_EQ(ReadStamps(d, &rej).size(), 199u);
  EXPECT_EQ(rej.count("stamp_out_of_order"), 1);
  EXPECT_EQ(rej.total(), 1);
}

TEST(StampResync, TheFirstRowsOutlierDoesNotHideTheFile) {
  TempDir d;
  d.Write("depth.csv", DepthCsv(50, [](int i, int64_t t) {
            return std::to_string(t) + (i == 0 ? "0" : "");
          }));
  RejectionLog rej;
  const std::vector<int64_t> stamps = ReadStamps(d, &rej);
  ASSERT_EQ(stamps.size(), 49u);
  EXPECT_EQ(stamps.front(), 1'000'000'000 + kStep);
  EXPECT_EQ(rej.count("stamp_outlier"), 1);
}

TEST(StampResync, AClockJumpBackIsRealignedToTheNominalStepAndCounted) {
  TempDir d;
  // From row 100 on the clock reads 1 s early.
  d.Write("depth.csv", DepthCsv(200, [](int i, int64_t t) {
            return std::to_string(i >= 100 ? t - 1'000'000'000 : t);
          }));
  RejectionLog rej;
  const std::vector<int64_t> stamps = ReadStamps(d, &rej);
  ASSERT_EQ(stamps.size(), 200u);
  EXPECT_EQ(rej.count("clock_jump_realigned"), 1);
  // Every step is the nominal one: the jump is undone exactly (the steps are
  // exact, so the median step is too).
  for (size_t i = 1; i < stamps.size(); ++i) ASSERT_EQ(stamps[i] - stamps[i - 1], kStep);
}

TEST(StampResync, AShortReorderingIsRejectedNotRealigned) {
  TempDir d;
  // Rows 100 and 101 swapped: 101's stamp first, then 100's (20 ms back is
  // less than kLookahead steps).
  d.Write("depth.csv", DepthCsv(200, [](int i, int64_t t) {
            return std::to_string(i == 100 ? t + kStep : i == 101 ? t - kStep : t);
          }));
  RejectionLog rej;
  const std::vector<int64_t> stamps = ReadStamps(d, &rej);
  EXPECT_EQ(stamps.size(), 199u);
  EXPECT_EQ(rej.count("stamp_out_of_order"), 1);
  EXPECT_EQ(rej.count("clock_jump_realigned"), 0);
}

TEST(StampResync, AForwardGapIsKept) {
  TempDir d;
  // A 2 s gap after row 100 (an occlusion, or a clock jump forward: the same
  // stamps): the rows are kept as stamped.
  d.Write("depth.csv", DepthCsv(200, [](int i, int64_t t) {
            return std::to_string(i > 100 ? t + 2'000'000'000 : t);
          }));
  RejectionLog rej;
  const std::vector<int64_t> stamps = ReadStamps(d, &rej);
  ASSERT_EQ(stamps.size(), 200u);
  EXPECT_EQ(rej.total(), 0);
  EXPECT_EQ(stamps[101] - stamps[100], 2'000'000'000 + kStep);
}

}  // namespace
}  // namespace feeler::io
