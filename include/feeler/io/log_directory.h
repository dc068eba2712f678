// The log directory of LOG_FORMAT.md: log.yaml plus one CSV file per stream.
//
// Each stream is read row by row (memory does not grow with the log). Rows that
// break a rule are counted in the RejectionLog by reason, with file, line and
// field, and skipped; the valid rows around them are returned.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "feeler/io/csv_reader.h"
#include "feeler/io/rejection_log.h"

namespace feeler::io {

inline constexpr int kLogFormatVersion = 1;

// log.yaml.
struct LogInfo {
  std::string directory;
  int format_version = kLogFormatVersion;
  std::string setup = "mission";  ///< `mission` or `bench`.
  std::string medium = "water";   ///< `water` or `air`.
  std::string config;             ///< Config file name or inline YAML; may be empty.
  bool config_inline = false;     ///< `config` holds YAML text, not a file name.
  std::string description;
  bool has_truth = false;  ///< truth/ exists (simulated logs).

  std::string path(const std::string& file) const { return directory + "/" + file; }
};

/// Reads `dir`/log.yaml. False with a one-line error if the directory or the
/// file is missing, unreadable, or has an unknown format_version or setup.
bool ReadLogInfo(const std::string& dir, LogInfo* info, std::string* error);
/// Writes `info` as `dir`/log.yaml.
bool WriteLogInfo(const std::string& dir, const LogInfo& info, std::string* error);

struct HapticRow {
  int64_t stamp_ns = 0;
  std::string_view data;  ///< The frame text; valid until the next Next().
  int64_t line = 0;
};
struct MotorCmdRow {
  int64_t stamp_ns = 0;
  int ticks1 = 0, ticks2 = 0;
};
struct MocapRow {
  int64_t stamp_ns = 0;
  Eigen::Vector3d p_WM = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_WM = Eigen::Quaterniond::Identity();  ///< Normalised.
};
struct ImuRow {
  int64_t stamp_ns = 0;
  Eigen::Vector3d w_B = Eigen::Vector3d::Zero();  ///< rad/s.
  Eigen::Vector3d a_B = Eigen::Vector3d::Zero();  ///< Specific force, m/s².
};
struct DepthRow {
  int64_t stamp_ns = 0;
  double depth_m = 0.0;  ///< Positive down.
};

// One stream of a log directory. Row is one of the structs above.
template <typename Row>
class LogStream {
 public:
  /// Column names of the stream's file, exactly as in LOG_FORMAT.md.
  static const std::vector<std::string>& Columns();
  static const char* FileName();

  /// Opens the stream's file in the log directory.
  bool Open(const LogInfo& info, std::string* error) {
    return reader_.Open(info.path(FileName()), Columns(), error);
  }
  bool Open(const std::string& path, std::string* error) {
    return reader_.Open(path, Columns(), error);
  }
  /// Next valid row; false at the end of the file.
  bool Next(Row* row, RejectionLog* rejections);

  const CsvReader& reader() const { return reader_; }

 private:
  CsvReader reader_;
  std::vector<std::string_view> fields_;
};

template <>
const std::vector<std::string>& LogStream<HapticRow>::Columns();
template <>
const char* LogStream<HapticRow>::FileName();
template <>
bool LogStream<HapticRow>::Next(HapticRow* row, RejectionLog* rejections);
template <>
const std::vector<std::string>& LogStream<MotorCmdRow>::Columns();
template <>
const char* LogStream<MotorCmdRow>::FileName();
template <>
bool LogStream<MotorCmdRow>::Next(MotorCmdRow* row, RejectionLog* rejections);
template <>
const std::vector<std::string>& LogStream<MocapRow>::Columns();
template <>
const char* LogStream<MocapRow>::FileName();
template <>
bool LogStream<MocapRow>::Next(MocapRow* row, RejectionLog* rejections);
template <>
const std::vector<std::string>& LogStream<ImuRow>::Columns();
template <>
const char* LogStream<ImuRow>::FileName();
template <>
bool LogStream<ImuRow>::Next(ImuRow* row, RejectionLog* rejections);
template <>
const std::vector<std::string>& LogStream<DepthRow>::Columns();
template <>
const char* LogStream<DepthRow>::FileName();
template <>
bool LogStream<DepthRow>::Next(DepthRow* row, RejectionLog* rejections);

using HapticStream = LogStream<HapticRow>;
using MotorCmdStream = LogStream<MotorCmdRow>;
using MocapStream = LogStream<MocapRow>;
using ImuStream = LogStream<ImuRow>;
using DepthStream = LogStream<DepthRow>;

}  // namespace feeler::io
