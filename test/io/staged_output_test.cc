// Output directories replaced only when complete.
#include "feeler/io/staged_output.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/temp_dir.h"

namespace feeler::io {
namespace {
namespace fs = std::filesystem;
using testing::TempDir;

std::string Text(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}
void Put(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

TEST(StagedOutput, FirstRunMovesTheStagingDirectoryIntoPlace) {
  TempDir d;
  StagedOutput stage;
  std::string error;
  ASSERT_TRUE(stage.Begin(d / "out", &error)) << error;
  EXPECT_FALSE(fs::exists(d / "out"));  // Nothing visible until the commit.
  Put(stage.dir() + "/a.csv", "1");
  Put(stage.dir() + "/summary.json", "{}");
  ASSERT_TRUE(stage.Commit({"a.csv", "summary.json"}, "summary.json", &error)) << error;
  EXPECT_EQ(Text(d / "out/a.csv"), "1");
  EXPECT_EQ(Text(d / "out/summary.json"), "{}");
  EXPECT_FALSE(fs::exists(stage.dir()));
}

TEST(StagedOutput, RerunReplacesItsFilesRemovesStaleOnesAndKeepsOthers) {
  TempDir d;
  fs::create_directory(d / "out");
  Put(d / "out/a.csv", "old");
  Put(d / "out/report.html", "old report");
  Put(d / "out/summary.json", "old");
  Put(d / "out/notes.txt", "the user's");
  StagedOutput stage;
  std::string error;
  ASSERT_TRUE(stage.Begin(d / "out/", &error)) << error;
  Put(stage.dir() + "/a.csv", "new");
  Put(stage.dir() + "/summary.json", "new");
  ASSERT_TRUE(
      stage.Commit({"a.csv", "report.html", "summary.json"}, "summary.json", &error))
      << error;
  EXPECT_EQ(Text(d / "out/a.csv"), "new");
  EXPECT_EQ(Text(d / "out/summary.json"), "new");
  EXPECT_FALSE(fs::exists(d / "out/report.html"));  // Not written this time: stale.
  EXPECT_EQ(Text(d / "out/notes.txt"), "the user's");
  EXPECT_FALSE(fs::exists(stage.dir()));  // The old files went with it.
}

// The new entries take the old ones' places whatever their kinds (a swap
// where the system has one, else a rename after removing an old folder).
TEST(StagedOutput, RerunReplacesAFolderByAFileAndAFileByAFolder) {
  TempDir d;
  fs::create_directories(d / "out/a.csv");
  Put(d / "out/a.csv/inside", "old");
  Put(d / "out/b", "old");
  StagedOutput stage;
  std::string error;
  ASSERT_TRUE(stage.Begin(d / "out", &error)) << error;
  Put(stage.dir() + "/a.csv", "new");
  fs::create_directory(stage.dir() + "/b");
  Put(stage.dir() + "/b/inside", "new");
  ASSERT_TRUE(stage.Commit({"a.csv", "b"}, "", &error)) << error;
  EXPECT_EQ(Text(d / "out/a.csv"), "new");
  EXPECT_EQ(Text(d / "out/b/inside"), "new");
  EXPECT_FALSE(fs::exists(stage.dir()));
}

TEST(StagedOutput, AbandonedRunLeavesTheOldOutputsAndNoStagingDirectory) {
  TempDir d;
  fs::create_directory(d / "out");
  Put(d / "out/summary.json", "old");
  std::string staging;
  {
    StagedOutput stage;
    std::string error;
    ASSERT_TRUE(stage.Begin(d / "out", &error)) << error;
    staging = stage.dir();
    Put(staging + "/summary.json", "");  // A failed run: never committed.
  }
  EXPECT_EQ(Text(d / "out/summary.json"), "old");
  EXPECT_FALSE(fs::exists(staging));
}

TEST(StagedOutput, TargetThatIsAFileIsAnError) {
  TempDir d;
  Put(d / "file", "x");
  StagedOutput stage;
  std::string error;
  EXPECT_FALSE(stage.Begin(d / "file", &error));
  EXPECT_NE(error.find("is not a directory"), std::string::npos) << error;
}

}  // namespace
}  // namespace feeler::io
