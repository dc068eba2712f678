// Converting into a directory that held another log: no stale truth/.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/temp_dir.h"
#include "feeler/io/log_convert.h"
#include "feeler/io/log_source.h"

namespace feeler::io {
namespace {
namespace fs = std::filesystem;
using testing::TempDir;

void WriteSmallLog(const TempDir& d, const std::string& sub) {
  fs::create_directories(d / sub);
  d.Write(sub + "/log.yaml",
          "format_version: 1\nsetup: bench\nmedium: air\ndescription: t\n");
  std::string haptic = "stamp_ns,data\n";
  for (int i = 1; i <= 5; ++i)
    haptic += std::to_string(i * 1'000'000) +
              ",250000250000250000250000250000250000304830480\n";
  d.Write(sub + "/haptic.csv", haptic);
  d.Write(sub + "/motor_cmd.csv", "stamp_ns,ticks1,ticks2\n");
}

std::string Text(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

TEST(LogConvert, ConvertingIntoAnOldLogReplacesItsTruthWithTheSources) {
  TempDir d;
  WriteSmallLog(d, "src");
  fs::create_directories(d / "src/truth");
  d.Write("src/truth/wall.yaml", "this log's wall");
  // The bag in the source's folder: its truth/ is beside it.
  LogInfo info;
  info.directory = d / "src";
  ConvertSummary summary;
  std::string error;
  ASSERT_TRUE(WriteBag(info, d / "src/log.bag", BagTopics(), &summary, &error)) << error;
  // The target held another log with its truth.
  fs::create_directories(d / "old/truth");
  d.Write("old/truth/wall.yaml", "another log's wall");
  d.Write("old/truth/pose.csv", "stale");
  auto bag = OpenLog(d / "src/log.bag", BagTopics(), &error);
  ASSERT_TRUE(bag) << error;
  ASSERT_TRUE(WriteLogDirectory(bag.get(), d / "old", &summary, &error)) << error;
  EXPECT_EQ(Text(d / "old/truth/wall.yaml"), "this log's wall");
  EXPECT_FALSE(fs::exists(d / "old/truth/pose.csv"));

  // A source without truth/: the old one is removed.
  WriteSmallLog(d, "bare");
  auto bare = OpenLog(d / "bare", BagTopics(), &error);
  ASSERT_TRUE(bare) << error;
  ASSERT_TRUE(WriteLogDirectory(bare.get(), d / "old", &summary, &error)) << error;
  EXPECT_FALSE(fs::exists(d / "old/truth"));

  // Converting a bag into its own folder keeps the truth there.
  auto again = OpenLog(d / "src/log.bag", BagTopics(), &error);
  ASSERT_TRUE(again) << error;
  ASSERT_TRUE(WriteLogDirectory(again.get(), d / "src", &summary, &error)) << error;
  EXPECT_EQ(Text(d / "src/truth/wall.yaml"), "this log's wall");
}

}  // namespace
}  // namespace feeler::io
