// Keys that size buffers or spans have physical bounds: a value past them is
// an error naming the key and the range, not 12 GB of pose buffer.
#include <gtest/gtest.h>

#include <string>

#include "feeler/config/yaml_config.h"

namespace feeler::config {
namespace {

void ExpectRejected(const std::string& assignment, const std::string& message) {
  SystemConfig c;
  std::string error;
  EXPECT_FALSE(ApplyOverrides({assignment}, &c, &error)) << assignment;
  EXPECT_NE(error.find(message), std::string::npos) << error;
}

TEST(SystemConfigRanges, RejectValuesOutsideThePhysicalRangeNamingKeyAndRange) {
  ExpectRejected("sensors.mocap.max_gap_s=1e6",
                 "sensors.mocap.max_gap_s: must be in [0.0001, 10], got 1e+06");
  ExpectRejected("sensors.mocap.max_gap_s=1e10", "sensors.mocap.max_gap_s: must be in");
  ExpectRejected("sensors.ft.rate_hz=1e9", "sensors.ft.rate_hz: must be in [1, 100000]");
  ExpectRejected("sensors.ft.latency_s=5", "sensors.ft.latency_s: must be in [0, 1]");
  ExpectRejected("sensors.mocap.rate_hz=1e6", "sensors.mocap.rate_hz: must be in");
  ExpectRejected("decoder.cutoff_hz=1e30", "decoder.cutoff_hz: must be in");
  ExpectRejected("contact.wall_memory_s=1e12", "contact.wall_memory_s: must be in");
  // The gates' limits are keys with ranges too.
  ExpectRejected("decoder.spike_fraction=2", "decoder.spike_fraction: must be in [0, 1]");
  ExpectRejected("sensors.mocap.outlier_sigmas=-1", "sensors.mocap.outlier_sigmas: must");
  ExpectRejected("sensors.mocap.max_accel_m_s2=0", "sensors.mocap.max_accel_m_s2: must");
  ExpectRejected("sensors.mocap.max_angular_accel_rad_s2=1e9",
                 "sensors.mocap.max_angular_accel_rad_s2: must");
  ExpectRejected("sensors.max_stream_offset_s=0", "sensors.max_stream_offset_s: must");
  // The shipped values are inside.
  SystemConfig c;
  std::string error;
  EXPECT_TRUE(ApplyOverrides({"sensors.mocap.max_gap_s=0.05"}, &c, &error)) << error;
  EXPECT_TRUE(LoadSystemConfig(DefaultConfigPath(), &c, &error)) << error;
}

TEST(SystemConfigRanges, ARangeIsCheckedOnConfigsBuiltInCodeToo) {
  // One rule in one place (Serialize): IsValid applies the range as the
  // loader does.
  SystemConfig c;
  c.sensors.mocap.max_gap_s = 1e6;
  std::string error;
  EXPECT_FALSE(c.IsValid(&error));
  EXPECT_NE(error.find("sensors.mocap.max_gap_s: must be in [0.0001, 10]"),
            std::string::npos)
      << error;
}

}  // namespace
}  // namespace feeler::config
