// Writes a log directory of LOG_FORMAT.md: log.yaml and one CSV per stream,
// with the column names of the readers (LogStream<Row>::Columns()), so that
// what is written is what is read. The simulator and the bag → directory
// conversion both write through it.
//
//   io::LogWriter w(io::LogWriter::Numbers::kShortest);
//   io::LogWriter::Streams streams;
//   streams.mocap = streams.imu = true;
//   if (!w.Open(dir, info, streams, &error)) ...
//   w.Haptic(stamp_ns, frame);  ...
//   if (!w.Close(&error)) ...
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <string>
#include <string_view>

#include "feeler/io/csv_writer.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"

namespace feeler::io {

class LogWriter {
 public:
  /// How the floating-point columns are written.
  enum class Numbers {
    /// The shortest text that reads back exactly (a conversion loses nothing).
    kShortest,
    /// As a recorder writes them: mocap 9 decimals, IMU 7 significant digits,
    /// depth 6 decimals.
    kRecorded,
  };
  /// The streams opened (and their files created) by Open(); haptic and
  /// motor_cmd always are. A stream not opened here is opened at its first row.
  struct Streams {
    bool mocap = false;
    bool imu = false;
    bool depth = false;
  };

  explicit LogWriter(Numbers numbers) : numbers_(numbers) {}

  /// Creates `dir`, writes `dir`/log.yaml from `info`, removes the stream
  /// files of an earlier log there and opens the streams. False with *error
  /// naming the path on failure.
  bool Open(const std::string& dir, const LogInfo& info, const Streams& streams,
            std::string* error);

  /// One row each. False once a file could not be opened (error() says why);
  /// write errors are reported by Close().
  bool Haptic(int64_t stamp_ns, std::string_view frame);
  bool MotorCommand(int64_t stamp_ns, int ticks1, int ticks2);
  bool Mocap(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
             const Eigen::Quaterniond& q_WM);
  bool Imu(int64_t stamp_ns, const Eigen::Vector3d& w_B, const Eigen::Vector3d& a_B);
  bool Depth(int64_t stamp_ns, double depth_m);
  /// The row of `event`'s stream.
  bool Write(const LogEvent& event);

  /// Flushes and closes every file. False with *error on the first failed
  /// write (disk full, I/O error) or a stream that could not be opened.
  bool Close(std::string* error);

  /// Rows written per stream (LogStreamId order).
  const std::array<int64_t, kNumLogStreams>& written() const { return written_; }
  const std::string& error() const { return error_; }

 private:
  bool Ensure(LogStreamId id);

  Numbers numbers_;
  std::string dir_;
  std::array<CsvWriter, kNumLogStreams> files_;
  std::array<int64_t, kNumLogStreams> written_{};
  std::string error_;
};

}  // namespace feeler::io
