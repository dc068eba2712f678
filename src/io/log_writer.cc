#include "feeler/io/log_writer.h"

#include <filesystem>

namespace feeler::io {
namespace fs = std::filesystem;
namespace {

const char* FileName(LogStreamId id) {
  switch (id) {
    case LogStreamId::kHaptic:
      return HapticStream::FileName();
    case LogStreamId::kMotorCmd:
      return MotorCmdStream::FileName();
    case LogStreamId::kMocap:
      return MocapStream::FileName();
    case LogStreamId::kImu:
      return ImuStream::FileName();
    case LogStreamId::kDepth:
      return DepthStream::FileName();
  }
  return "";
}

const std::vector<std::string>& Columns(LogStreamId id) {
  switch (id) {
    case LogStreamId::kHaptic:
      return HapticStream::Columns();
    case LogStreamId::kMotorCmd:
      return MotorCmdStream::Columns();
    case LogStreamId::kMocap:
      return MocapStream::Columns();
    case LogStreamId::kImu:
      return ImuStream::Columns();
    case LogStreamId::kDepth:
      break;
  }
  return DepthStream::Columns();
}

}  // namespace

bool LogWriter::Open(const std::string& dir, const LogInfo& info, const Streams& streams,
                     std::string* error) {
  dir_ = dir;
  error_.clear();
  written_.fill(0);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir, ec)) {
    *error = dir + ": cannot create the log directory";
    return false;
  }
  if (!WriteLogInfo(dir, info, error)) return false;
  // Files this log does not write must not survive from an earlier one.
  for (int i = 0; i < kNumLogStreams; ++i)
    fs::remove(dir + "/" + FileName(static_cast<LogStreamId>(i)), ec);
  bool ok = Ensure(LogStreamId::kHaptic) && Ensure(LogStreamId::kMotorCmd);
  if (ok && streams.mocap) ok = Ensure(LogStreamId::kMocap);
  if (ok && streams.imu) ok = Ensure(LogStreamId::kImu);
  if (ok && streams.depth) ok = Ensure(LogStreamId::kDepth);
  if (!ok) *error = error_;
  return ok;
}

bool LogWriter::Ensure(LogStreamId id) {
  CsvWriter& f = files_[static_cast<int>(id)];
  if (f.is_open()) return true;
  if (!error_.empty()) return false;
  std::string header;
  for (const std::string& c : Columns(id)) header += (header.empty() ? "" : ",") + c;
  return f.Open(dir_ + "/" + FileName(id), header, &error_);
}

bool LogWriter::Haptic(int64_t stamp_ns, std::string_view frame) {
  if (!Ensure(LogStreamId::kHaptic)) return false;
  files_[0].Int(stamp_ns).Text(frame).EndRow();
  ++written_[0];
  return true;
}

bool LogWriter::MotorCommand(int64_t stamp_ns, int ticks1, int ticks2) {
  if (!Ensure(LogStreamId::kMotorCmd)) return false;
  files_[1].Int(stamp_ns).Int(ticks1).Int(ticks2).EndRow();
  ++written_[1];
  return true;
}

bool LogWriter::Mocap(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
                      const Eigen::Quaterniond& q_WM) {
  if (!Ensure(LogStreamId::kMocap)) return false;
  CsvWriter& f = files_[2];
  f.Int(stamp_ns);
  // x y z, then the quaternion as x y z w.
  if (numbers_ == Numbers::kShortest) {
    for (int i = 0; i < 3; ++i) f.Shortest(p_WM[i]);
    for (int i = 0; i < 4; ++i) f.Shortest(q_WM.coeffs()[i]);
  } else {
    for (int i = 0; i < 3; ++i) f.Fixed(p_WM[i], 9);
    for (int i = 0; i < 4; ++i) f.Fixed(q_WM.coeffs()[i], 9);
  }
  f.EndRow();
  ++written_[2];
  return true;
}

bool LogWriter::Imu(int64_t stamp_ns, const Eigen::Vector3d& w_B,
                    const Eigen::Vector3d& a_B) {
  if (!Ensure(LogStreamId::kImu)) return false;
  CsvWriter& f = files_[3];
  f.Int(stamp_ns);
  if (numbers_ == Numbers::kShortest) {
    for (int i = 0; i < 3; ++i) f.Shortest(w_B[i]);
    for (int i = 0; i < 3; ++i) f.Shortest(a_B[i]);
  } else {
    for (int i = 0; i < 3; ++i) f.General(w_B[i], 7);
    for (int i = 0; i < 3; ++i) f.General(a_B[i], 7);
  }
  f.EndRow();
  ++written_[3];
  return true;
}

bool LogWriter::Depth(int64_t stamp_ns, double depth_m) {
  if (!Ensure(LogStreamId::kDepth)) return false;
  CsvWriter& f = files_[4];
  f.Int(stamp_ns);
  if (numbers_ == Numbers::kShortest)
    f.Shortest(depth_m);
  else
    f.Fixed(depth_m, 6);
  f.EndRow();
  ++written_[4];
  return true;
}

bool LogWriter::Write(const LogEvent& e) {
  switch (e.stream) {
    case LogStreamId::kHaptic:
      return Haptic(e.stamp_ns,
                    std::string_view(e.haptic.data.data(), e.haptic.data.size()));
    case LogStreamId::kMotorCmd:
      return MotorCommand(e.stamp_ns, e.motor_cmd.ticks1, e.motor_cmd.ticks2);
    case LogStreamId::kMocap:
      return Mocap(e.stamp_ns, e.mocap.p_WM, e.mocap.q_WM);
    case LogStreamId::kImu:
      return Imu(e.stamp_ns, e.imu.w_B, e.imu.a_B);
    case LogStreamId::kDepth:
      return Depth(e.stamp_ns, e.depth.depth_m);
  }
  return false;
}

bool LogWriter::Close(std::string* error) {
  bool ok = error_.empty();
  if (!ok) *error = error_;
  for (CsvWriter& f : files_) {
    std::string e;
    if (f.is_open() && !f.Close(&e) && ok) {
      *error = e;
      ok = false;
    }
  }
  return ok;
}

}  // namespace feeler::io
