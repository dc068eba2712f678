#include "feeler/config/yaml_config.h"

#include <gtest/gtest.h>

#include "common/temp_dir.h"

namespace feeler::config {
namespace {

bool Parse(const std::string& text, SystemConfig* c, std::string* error) {
  return ParseSystemConfig(text, "bluerov2_antenna.yaml", c, error);
}

TEST(SystemConfig, DefaultsAreValidAndMatchSystemDoc) {
  SystemConfig c;
  std::string error;
  EXPECT_TRUE(c.IsValid(&error)) << error;
  // c = 3EI/L ≈ 0.552 N·m/rad (SYSTEM.md §3).
  EXPECT_NEAR(c.rod.stiffness(), 0.552, 0.0005);
}

TEST(SystemConfig, ShippedFileLoadsAndEqualsDefaults) {
  const std::string path = DefaultConfigPath();
  ASSERT_FALSE(path.empty());
  SystemConfig loaded;
  std::string error;
  ASSERT_TRUE(LoadSystemConfig(path, &loaded, &error)) << error;
  // Every key written: the shipped file and the in-class defaults agree.
  EXPECT_EQ(SystemConfigToYaml(loaded), SystemConfigToYaml(SystemConfig()));
}

TEST(SystemConfig, RejectsOutOfRangeValueNamingFileKeyAndReason) {
  SystemConfig c;
  std::string error;
  EXPECT_FALSE(Parse("rod:\n  length_m: -0.4\n", &c, &error));
  EXPECT_EQ(error, "bluerov2_antenna.yaml:2: rod.length_m: must be > 0, got -0.4");
}

TEST(SystemConfig, RejectsUnknownKey) {
  SystemConfig c;
  std::string error;
  EXPECT_FALSE(Parse("rod:\n  lenght_m: 0.4\n", &c, &error));
  EXPECT_EQ(error, "bluerov2_antenna.yaml:2: rod.lenght_m: unknown key");
  EXPECT_FALSE(Parse("rods: {}\n", &c, &error));
  EXPECT_EQ(error, "bluerov2_antenna.yaml:1: rods: unknown key");
}

TEST(SystemConfig, RejectsWrongTypes) {
  SystemConfig c;
  std::string error;
  EXPECT_FALSE(Parse("rod:\n  length_m: long\n", &c, &error));
  EXPECT_EQ(error,
            "bluerov2_antenna.yaml:2: rod.length_m: expected a number, got 'long'");
  EXPECT_FALSE(Parse("motor:\n  zero_ticks: 2048.5\n", &c, &error));
  EXPECT_EQ(
      error,
      "bluerov2_antenna.yaml:2: motor.zero_ticks: expected an integer, got '2048.5'");
  EXPECT_FALSE(Parse("rod: 3\n", &c, &error));
  EXPECT_EQ(error, "bluerov2_antenna.yaml:1: rod: expected a map of keys");
  EXPECT_FALSE(Parse("motor:\n  use_zero: maybe\n", &c, &error));
  EXPECT_NE(error.find("motor.use_zero: expected true or false"), std::string::npos);
  EXPECT_FALSE(Parse("sensors:\n  ft:\n    noise_std: [1, 2]\n", &c, &error));
  EXPECT_EQ(
      error,
      "bluerov2_antenna.yaml:3: sensors.ft.noise_std: expected 6 numbers (6x1), got 2");
  EXPECT_FALSE(Parse("decoder:\n  filter: butter\n", &c, &error));
  EXPECT_EQ(error,
            "bluerov2_antenna.yaml:2: decoder.filter: must be one of none, first_order, "
            "got 'butter'");
}

TEST(SystemConfig, RejectsInvalidYamlWithLine) {
  SystemConfig c;
  std::string error;
  EXPECT_FALSE(Parse("rod:\n  length_m: [0.4\n", &c, &error));
  EXPECT_EQ(error.rfind("bluerov2_antenna.yaml:", 0), 0u) << error;
  EXPECT_NE(error.find("not valid YAML"), std::string::npos);
}

TEST(SystemConfig, PartialFileKeepsDefaults) {
  SystemConfig c;
  std::string error;
  ASSERT_TRUE(Parse("tip:\n  radius_m: 0.006\n", &c, &error)) << error;
  EXPECT_DOUBLE_EQ(c.tip.radius_m, 0.006);
  EXPECT_DOUBLE_EQ(c.rod.length_m, 0.491);
  EXPECT_EQ(c.decoder.bias_samples, 50);
}

TEST(SystemConfig, MatrixAcceptsRowsOrFlatList) {
  SystemConfig c;
  std::string error;
  ASSERT_TRUE(
      Parse("sensors:\n  ft:\n    mounting: [[1,0,0],[0,-1,0],[0,0,-1]]\n", &c, &error))
      << error;
  EXPECT_DOUBLE_EQ(c.sensors.ft.mounting(1, 1), -1.0);
  ASSERT_TRUE(
      Parse("sensors:\n  ft:\n    mounting: [0,1,0, 1,0,0, 0,0,1]\n", &c, &error));
  EXPECT_DOUBLE_EQ(c.sensors.ft.mounting(0, 1), 1.0);
  EXPECT_DOUBLE_EQ(c.sensors.ft.mounting(0, 0), 0.0);
}

TEST(SystemConfig, CrossFieldRuleIsChecked) {
  SystemConfig c;
  std::string error;
  EXPECT_FALSE(
      Parse("sensors:\n  ft:\n    ticks_min: 100\n    ticks_max: 50\n", &c, &error));
  EXPECT_EQ(error, "bluerov2_antenna.yaml: sensors.ft.ticks_max: must be >= ticks_min");
}

TEST(SystemConfig, OverridesApplyDottedKeys) {
  SystemConfig c;
  std::string error;
  ASSERT_TRUE(ApplyOverrides({"rod.length_m=0.5", "model.large_deflection.enabled=false",
                              "sensors.ft.noise_std=[0,0,0,0,0,0]"},
                             &c, &error))
      << error;
  EXPECT_DOUBLE_EQ(c.rod.length_m, 0.5);
  EXPECT_FALSE(c.model.large_deflection.enabled);
  EXPECT_DOUBLE_EQ(c.sensors.ft.noise_std[3], 0.0);
  EXPECT_FALSE(ApplyOverrides({"rod.length_m=-1"}, &c, &error));
  EXPECT_EQ(error, "--set rod.length_m=-1: rod.length_m: must be > 0, got -1");
  EXPECT_FALSE(ApplyOverrides({"rod.length_m"}, &c, &error));
  EXPECT_EQ(error, "--set rod.length_m: expected key=value");
}

TEST(SystemConfig, WrittenYamlRoundTrips) {
  SystemConfig c;
  c.rod.length_m = 0.45;
  c.sensors.ft.calibration(2, 3) = 1.25;
  c.decoder.on_reset = "rezero";
  SystemConfig d;
  std::string error;
  ASSERT_TRUE(Parse(SystemConfigToYaml(c), &d, &error)) << error;
  EXPECT_EQ(SystemConfigToYaml(c), SystemConfigToYaml(d));
  EXPECT_DOUBLE_EQ(d.sensors.ft.calibration(2, 3), 1.25);
}

TEST(SystemConfig, RejectsDuplicateKeysNamingBothLines) {
  // yaml-cpp keeps the first of two equal keys silently; the loader refuses.
  SystemConfig c;
  std::string error;
  EXPECT_FALSE(
      Parse("rod:\n  length_m: 0.5\n  diameter_m: 0.002\n  length_m: 0.4\n", &c, &error));
  EXPECT_EQ(error,
            "bluerov2_antenna.yaml:4: rod.length_m: duplicate key (first on line 2)");
  EXPECT_FALSE(Parse("rod: {}\ntip: {}\nrod: {}\n", &c, &error));
  EXPECT_EQ(error, "bluerov2_antenna.yaml:3: rod: duplicate key (first on line 1)");
}

TEST(SystemConfig, RefusesADirectoryOrASpecialFileAsTheConfig) {
  testing::TempDir dir("config_dir");
  SystemConfig c;
  std::string error;
  // Before: an ifstream on a directory read nothing and the defaults were used.
  EXPECT_FALSE(LoadSystemConfig(dir.str(), &c, &error));
  EXPECT_EQ(error, dir.str() + ": is a directory, not a config file");
  // Before: /dev/zero was read forever.
  EXPECT_FALSE(LoadSystemConfig("/dev/zero", &c, &error));
  EXPECT_EQ(error,
            "/dev/zero: not a regular file (a device or a pipe), not a config file");
  EXPECT_FALSE(LoadSystemConfig(dir / "missing.yaml", &c, &error));
  EXPECT_EQ(error, (dir / "missing.yaml") + ": cannot open the config file");
  dir.Write("ok.yaml", "rod:\n  length_m: 0.45\n");
  EXPECT_TRUE(LoadSystemConfig(dir / "ok.yaml", &c, &error)) << error;
  EXPECT_DOUBLE_EQ(c.rod.length_m, 0.45);
}

TEST(SystemConfig, OverrideWithALineBreakIsRefused) {
  // "rod.length_m=0.5\ntip:\n  radius_m: 0.1" would also set tip.radius_m.
  SystemConfig c;
  std::string error;
  EXPECT_FALSE(ApplyOverrides({"rod.length_m=0.5\ntip:\n  radius_m: 0.1"}, &c, &error));
  EXPECT_EQ(error,
            "--set rod.length_m: a line break in an override would set further keys");
  EXPECT_DOUBLE_EQ(c.tip.radius_m, SystemConfig().tip.radius_m);
  std::string yaml;
  ASSERT_TRUE(OverrideToYaml("a.b.c=[1, 2]", &yaml, &error)) << error;
  EXPECT_EQ(yaml, "a:\n  b:\n    c: [1, 2]\n");
  EXPECT_FALSE(OverrideToYaml("a..b=1", &yaml, &error));
  EXPECT_EQ(error, "--set a..b=1: empty key component");
}

}  // namespace
}  // namespace feeler::config
