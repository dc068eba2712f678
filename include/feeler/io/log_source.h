// One reader for every kind of log (LOG_FORMAT.md): a log directory or a ROS 1
// bag, returned as a single stream of events of all sensors in non-decreasing
// stamp order. The offline pipeline reads logs only through this interface.
//
// Log directory: the CSV files are read row by row and merged (k-way, one row
// held per file), so memory does not grow with the log. haptic.csv is required;
// motor_cmd.csv, mocap.csv, imu.csv and depth.csv are read when present. A
// missing log.yaml means the defaults of LogInfo; an invalid one is an error.
//
// ROS 1 bag (a path ending in `.bag`): the topics of BagTopics. Stamps are the
// bag record time for haptic frames, motor commands and depth, and
// `header.stamp` for poses and IMU samples. Messages are read in record-time
// order and re-sorted by stamp through a reorder buffer of `kBagReorderWindowNs`;
// a message whose stamp is older than an event already returned is counted as
// `stamp_out_of_order` (and, per stream, an equal stamp as `duplicate_stamp`,
// as in the CSV files). Messages of another type than LOG_FORMAT.md's on a topic
// (`wrong_message_type`), that do not deserialise (`bad_message`), or with bad
// content (`bad_array_length`, `bad_number`, `bad_quaternion`, `bad_frame_text`)
// are counted with the topic and the message's 1-based index on that topic (in
// record-time order, as rosbag lists them) and skipped.
//
// Damage. A bag without a readable index (a recording cut short, a truncated
// file) or whose structure does not check out (record lengths, chunk contents,
// index entries: rosbag itself trusts them) is scanned record by record
// instead: everything readable is returned, unreadable byte ranges inside
// chunks are skipped (each counted as `bag_corrupt`; reading resumes at the
// next valid record), and the scan is counted once as `bag_truncated` (the file
// ends inside a record) or `bag_unindexed` (the index was not used), with the
// byte offset. A scan reads in file order (the record-time order of a
// recording); only uncompressed chunks can be scanned.
// Memory: rosbag holds the bag's index (about 40 bytes per message).
//
// A bag holds no log.yaml. Rule: if the bag's folder has a `log.yaml`, it is
// read as for a log directory (setup, medium, config, and truth/ beside it);
// otherwise the LogInfo defaults are used (mission, water, no config). `info()`
// always has `directory` set to the bag's folder, so relative config names in
// that log.yaml resolve as they would for a log directory.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>

#include "feeler/io/log_directory.h"
#include "feeler/io/rejection_log.h"

namespace feeler::io {

/// Reorder window for bag messages stamped by their headers: an event may come
/// up to this much later (in record time) than its stamp and still be sorted.
inline constexpr int64_t kBagReorderWindowNs = 1'000'000'000;

/// Topic names of a bag (LOG_FORMAT.md, "ROS 1 bag").
struct BagTopics {
  std::string haptic = "/data_opencm";            ///< std_msgs/String.
  std::string motor_cmd = "/motor_position";      ///< std_msgs/Int32MultiArray.
  std::string mocap = "/qualisys/bluerov2/pose";  ///< geometry_msgs/PoseStamped.
  std::string imu = "/bluerov2/imu";              ///< sensor_msgs/Imu.
  std::string depth = "/bluerov2/depth";          ///< std_msgs/Float64.

  /// Each name is a ROS graph name (`/` then letters, digits, `_` and `/`,
  /// no `//`, not ending in `/`) and the five are distinct. False with a
  /// one-line error naming the topic otherwise.
  bool IsValid(std::string* error) const;
};

/// The streams of a log, in the order used to break ties of equal stamps.
enum class LogStreamId { kHaptic = 0, kMotorCmd, kMocap, kImu, kDepth };
inline constexpr int kNumLogStreams = 5;
/// "haptic", "motor_cmd", "mocap", "imu", "depth".
const char* LogStreamName(LogStreamId id);

/// One row of one stream. Only the member named by `stream` is set; its
/// `stamp_ns` equals `stamp_ns`. `haptic.data` is valid until the next Next().
/// `haptic.line` is the CSV line, or for a bag the message's 1-based index on
/// its topic in record-time order.
struct LogEvent {
  LogStreamId stream = LogStreamId::kHaptic;
  int64_t stamp_ns = 0;
  HapticRow haptic;
  MotorCmdRow motor_cmd;
  MocapRow mocap;
  ImuRow imu;
  DepthRow depth;
};

class LogSource {
 public:
  virtual ~LogSource() = default;
  LogSource(const LogSource&) = delete;
  LogSource& operator=(const LogSource&) = delete;

  /// The next event, stamps non-decreasing across all streams (ties in the
  /// order of LogStreamId). False at the end of the log. Never throws; damage
  /// is counted in rejections().
  virtual bool Next(LogEvent* event) = 0;
  /// Fraction of the input read so far (0…1).
  virtual double progress() const = 0;

  /// The log's description (see the rule for bags above).
  const LogInfo& info() const { return info_; }
  /// Records rejected so far, by reason, with located examples.
  const RejectionLog& rejections() const { return rejections_; }
  /// Events returned so far, per stream (index: LogStreamId).
  const std::array<int64_t, kNumLogStreams>& counts() const { return counts_; }
  /// True for a bag, false for a log directory.
  bool is_bag() const { return is_bag_; }
  /// The path given to OpenLog.
  const std::string& path() const { return path_; }

 protected:
  LogSource(std::string path, bool is_bag) : path_(std::move(path)), is_bag_(is_bag) {}

  LogInfo info_;
  RejectionLog rejections_;
  std::array<int64_t, kNumLogStreams> counts_{};

 private:
  std::string path_;
  bool is_bag_ = false;
};

/// True when `path` names a bag (ends in `.bag`).
bool IsBagPath(const std::string& path);

/// Opens a log directory or (by the `.bag` extension) a bag. Returns null with a
/// one-line `*error` naming the file for a missing or unreadable input, a
/// directory without haptic.csv, an invalid log.yaml, invalid `topics`, or a
/// file that is not a bag at all.
/// The LogInfo of a log without opening its data: `path`/log.yaml for a log
/// directory, the log.yaml in the bag's folder for a bag; the defaults (with
/// `directory` set) when there is none, `*has_log_yaml` false. False with a
/// one-line error for a missing path or an invalid log.yaml.
bool ResolveLogInfo(const std::string& path, LogInfo* info, bool* has_log_yaml,
                    std::string* error);

std::unique_ptr<LogSource> OpenLog(const std::string& path, const BagTopics& topics,
                                   std::string* error);

}  // namespace feeler::io
