// One bad stamp costs one row, not the rest of the file; a clock jump back is
// re-aligned and counted (csv_reader.h).
#include <gtest/gtest.h>

#include <functional>
#include <string>
#include <vector>

#include "common/temp_dir.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"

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

TEST(StampResync, ExtremeStampsAreJudgedWithoutOverflow) {
  // The first row at INT64_MIN, a later one at INT64_MAX: the step between
  // INT64_MIN and the next row does not fit int64 (signed overflow, UBSan in
  // the bad-input sweep, before the fix). Both are lone outliers or out of
  // order; the rows between them are kept.
  TempDir d;
  d.Write("depth.csv", DepthCsv(50, [](int i, int64_t t) {
            return i == 0    ? std::string("-9223372036854775808")
                   : i == 25 ? std::string("9223372036854775807")
                             : std::to_string(t);
          }));
  RejectionLog rej;
  const std::vector<int64_t> stamps = ReadStamps(d, &rej);
  EXPECT_GE(stamps.size(), 48u);
  EXPECT_LE(rej.total(), 2);
}

// A log directory of haptic.csv and depth.csv, 300 rows each over the same
// 3 s; `jump_s` added to depth's stamps from row 100 on, and `cut` rows
// dropped there (an occlusion); `bad_tail` rows with no stamp at the end of
// depth.csv.
std::vector<int64_t> DirectoryDepthStamps(double jump_s, int cut, RejectionLog* rej,
                                          int bad_tail = 0) {
  constexpr int kRows = 300;
  TempDir d;
  std::string haptic = "stamp_ns,data\n";
  for (int i = 0; i < kRows; ++i)
    haptic += std::to_string(1'000'000'000 + i * kStep) +
              ",250000250000250000250000250000250000304830480\n";
  d.Write("haptic.csv", haptic);
  std::string depth = "stamp_ns,depth_m\n";
  for (int i = 0; i < kRows; ++i) {
    if (i >= 100 && i < 100 + cut) continue;
    const int64_t t =
        1'000'000'000 + i * kStep + (i >= 100 ? static_cast<int64_t>(jump_s * 1e9) : 0);
    depth += std::to_string(t) + ",0.5\n";
  }
  for (int i = 0; i < bad_tail; ++i) depth += "x,0.5\n";
  d.Write("depth.csv", depth);
  std::string error;
  std::unique_ptr<LogSource> source = OpenLog(d.str(), BagTopics(), &error);
  EXPECT_TRUE(source) << error;
  std::vector<int64_t> stamps;
  LogEvent ev;
  while (source && source->Next(&ev))
    if (ev.stream == LogStreamId::kDepth) stamps.push_back(ev.stamp_ns);
  if (source) rej->Merge(source->rejections());
  return stamps;
}

TEST(StampResync, AStreamEndingLateByItsGapIsRealignedAnOcclusionIsNot) {
  // Depth jumps 1 s forward at row 100: it ends 1 s after haptic.csv.
  RejectionLog jumped;
  std::vector<int64_t> s = DirectoryDepthStamps(1.0, 0, &jumped);
  ASSERT_EQ(s.size(), 300u);
  EXPECT_EQ(jumped.count("clock_jump_realigned"), 1);
  EXPECT_EQ(jumped.total(), 1);
  EXPECT_EQ(s[100] - s[99], kStep);  // The steps are exact: undone exactly.
  EXPECT_EQ(s.back(), 1'000'000'000 + 299 * kStep);
  // A 1 s occlusion: 100 rows lost, the stream ends with the others: a gap.
  RejectionLog occluded;
  s = DirectoryDepthStamps(0.0, 100, &occluded);
  ASSERT_EQ(s.size(), 200u);
  EXPECT_EQ(occluded.total(), 0);
  EXPECT_EQ(s[100] - s[99], 101 * kStep);
}

TEST(StampResync, AJumpIsFoundBehindATailOfRowsWithoutStamps) {
  // The stream's span is read from the file's head and tail (4 KB first):
  // here its last 4.8 KB are 800 rows without a stamp, so the end is found
  // further back (the 64 KB chunk, the whole file here), and the jump too.
  RejectionLog rej;
  const std::vector<int64_t> s = DirectoryDepthStamps(1.0, 0, &rej, 800);
  ASSERT_EQ(s.size(), 300u);
  EXPECT_EQ(rej.count("clock_jump_realigned"), 1);
  EXPECT_EQ(s[100] - s[99], kStep);
  EXPECT_EQ(s.back(), 1'000'000'000 + 299 * kStep);
}

}  // namespace
}  // namespace feeler::io
