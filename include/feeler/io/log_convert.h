// Conversions between the two log forms of LOG_FORMAT.md: log directory ↔ ROS 1
// bag. Both write exactly the documented files, topics and message types, so
// tools written by others read the result.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"
#include "feeler/io/rejection_log.h"

namespace feeler::io {

struct ConvertSummary {
  /// Events written, per stream (index: LogStreamId).
  std::array<int64_t, kNumLogStreams> written{};
  /// Input records rejected while reading (never written).
  RejectionLog rejections;
  /// Events that could not be stored (a bag cannot hold a stamp before 1 ns),
  /// also counted in `rejections` as `stamp_not_storable`.
  int64_t not_storable = 0;

  int64_t total_written() const;
  /// A few lines: per-stream counts, rejections by reason and located examples.
  std::string BriefReport() const;
};

/// Writes the log directory `log_dir` (as read by ReadLogInfo, or a LogInfo with
/// only `directory` set) as the bag `bag_path`, uncompressed, with the topics of
/// `topics`: haptic frames as std_msgs/String, motor commands as
/// std_msgs/Int32MultiArray `[ticks1, ticks2]`, poses as geometry_msgs/PoseStamped
/// (frame_id "world", header.seq counting from 0), IMU samples as sensor_msgs/Imu
/// (frame_id "base_link"; orientation unknown: covariance[0] = -1 as REP 145 says;
/// the other covariances 0, unknown), depth as std_msgs/Float64. The record time
/// of every message is its stamp. Rejected input rows are counted in the summary
/// and not written. False with a one-line `*error` when the directory cannot be
/// read or the bag cannot be written (a partial bag is removed).
bool WriteBag(const LogInfo& log_dir, const std::string& bag_path,
              const BagTopics& topics, ConvertSummary* summary, std::string* error);

/// Writes every event of `source` as the log directory `dir` (created if
/// missing; existing log files are replaced): log.yaml from source->info(),
/// haptic.csv and motor_cmd.csv always, mocap.csv and imu.csv for a mission log
/// or when they have rows, depth.csv when it has rows. Numbers are written in
/// the shortest form that reads back to the same double. False with a one-line
/// error when a file cannot be written.
bool WriteLogDirectory(LogSource* source, const std::string& dir, ConvertSummary* summary,
                       std::string* error);

}  // namespace feeler::io
