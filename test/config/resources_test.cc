#include "feeler/config/resources.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>

namespace feeler::config {
namespace {

TEST(Resources, FindsTheShippedFilesAndHonoursTheEnvironment) {
  EXPECT_FALSE(FindDataFile("config/bluerov2_antenna.yaml").empty());
  EXPECT_FALSE(FindDataFile("walls/rough_quay_wall.ply").empty());
  EXPECT_FALSE(FindScript("report.py").empty());
  EXPECT_TRUE(FindDataFile("config/no_such_file.yaml").empty());

  // FEELER_DATA_DIR comes first.
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) / "feeler_resources_test";
  std::filesystem::create_directories(dir / "config");
  std::ofstream(dir / "config" / "bluerov2_antenna.yaml") << "{}\n";
  ASSERT_EQ(::setenv("FEELER_DATA_DIR", dir.c_str(), 1), 0);
  const std::string found = FindDataFile("config/bluerov2_antenna.yaml");
  ::unsetenv("FEELER_DATA_DIR");
  EXPECT_EQ(found, (dir / "config" / "bluerov2_antenna.yaml").string());
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace feeler::config
