// A log held in memory for the gap diagnosis: the decoded haptic frames, the
// motor commands, the motion capture and the IMU, read once (io::OpenLog: a log
// directory or a ROS 1 bag) so that the model can be replayed against them
// many times. truth/ is never read.
#pragma once

#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"
#include "feeler/io/rejection_log.h"
#include "feeler/sensors/haptic_decoder.h"

namespace feeler::diagnosis {

struct LogData {
  std::string path;
  io::LogInfo info;
  bool bench = false;  ///< info.setup == "bench" (fixed base, no motion capture).
  /// Decoded frames (zeroed wrench in A, θ with the config's zero_ticks), stamp order.
  std::vector<sensors::HapticSample> haptic;
  std::vector<io::MotorCmdRow> commands;  ///< Stamp order.
  std::vector<io::MocapRow> mocap;        ///< Stamp order.
  std::vector<io::ImuRow> imu;            ///< Stamp order (mission logs).
  /// Mean stamp of the frames that set the FT zero (s): an FT drift is zero there.
  double zero_stamp_s = 0.0;
  io::RejectionLog rejections;
  int64_t frames_read = 0;
};

/// Reads and decodes `path` with `config`'s decoder. False with a one-line
/// error for a missing or unreadable log, no valid frame, a decoder that
/// cannot zero, or no motor command (the replay needs θ*).
bool LoadLogData(const std::string& path, const io::BagTopics& topics,
                 const config::SystemConfig& config, LogData* data, std::string* error);

}  // namespace feeler::diagnosis
