#include "feeler/io/log_source.h"

#include <filesystem>
#include <optional>

#include "io/bag_source.h"

namespace feeler::io {
namespace fs = std::filesystem;

namespace {

bool IsValidGraphName(const std::string& name) {
  if (name.size() < 2 || name[0] != '/' || name.back() == '/') return false;
  for (size_t i = 1; i < name.size(); ++i) {
    const char c = name[i];
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                    (c >= '0' && c <= '9') || c == '_' || c == '/';
    if (!ok) return false;
    if (c == '/' && name[i - 1] == '/') return false;
  }
  return true;
}

// A log directory: one row held per CSV stream; the smallest stamp goes next.
class DirectorySource final : public LogSource {
 public:
  explicit DirectorySource(const std::string& path) : LogSource(path, false) {}

  bool Open(const LogInfo& info, std::string* error) {
    info_ = info;
    if (!haptic_.Open(info, error)) return false;
    std::error_code ec;
    auto open_optional = [&](auto& stream, bool* present) {
      using S = std::decay_t<decltype(stream)>;
      *present = fs::exists(info.path(S::FileName()), ec);
      return !*present || stream.Open(info, error);
    };
    if (!open_optional(motor_cmd_, &present_[1]) ||
        !open_optional(mocap_, &present_[2]) || !open_optional(imu_, &present_[3]) ||
        !open_optional(depth_, &present_[4]))
      return false;
    present_[0] = true;
    for (int i = 0; i < kNumLogStreams; ++i) need_refill_[i] = present_[i];
    return true;
  }

  bool Next(LogEvent* event) override {
    // Refill the streams whose row was returned last time (only now, so that
    // the haptic text returned before stayed valid until this call).
    for (int i = 0; i < kNumLogStreams; ++i)
      if (need_refill_[i]) Refill(i);
    int best = -1;
    for (int i = 0; i < kNumLogStreams; ++i)
      if (has_head_[i] && (best < 0 || head_.stamp(i) < head_.stamp(best))) best = i;
    if (best < 0) return false;
    event->stream = static_cast<LogStreamId>(best);
    event->stamp_ns = head_.stamp(best);
    switch (event->stream) {
      case LogStreamId::kHaptic:
        event->haptic = head_.haptic;
        break;
      case LogStreamId::kMotorCmd:
        event->motor_cmd = head_.motor_cmd;
        break;
      case LogStreamId::kMocap:
        event->mocap = head_.mocap;
        break;
      case LogStreamId::kImu:
        event->imu = head_.imu;
        break;
      case LogStreamId::kDepth:
        event->depth = head_.depth;
        break;
    }
    has_head_[best] = false;
    need_refill_[best] = true;
    ++counts_[best];
    return true;
  }

  double progress() const override {
    int64_t read = 0, size = 0;
    auto add = [&](const CsvReader& r, bool present) {
      if (!present) return;
      read += r.bytes_read();
      size += r.file_size();
    };
    add(haptic_.reader(), present_[0]);
    add(motor_cmd_.reader(), present_[1]);
    add(mocap_.reader(), present_[2]);
    add(imu_.reader(), present_[3]);
    add(depth_.reader(), present_[4]);
    return size > 0 ? std::min(1.0, static_cast<double>(read) / size) : 1.0;
  }

 private:
  struct Heads {
    HapticRow haptic;
    MotorCmdRow motor_cmd;
    MocapRow mocap;
    ImuRow imu;
    DepthRow depth;
    int64_t stamp(int i) const {
      switch (i) {
        case 0:
          return haptic.stamp_ns;
        case 1:
          return motor_cmd.stamp_ns;
        case 2:
          return mocap.stamp_ns;
        case 3:
          return imu.stamp_ns;
        default:
          return depth.stamp_ns;
      }
    }
  };

  void Refill(int i) {
    need_refill_[i] = false;
    switch (i) {
      case 0:
        has_head_[i] = haptic_.Next(&head_.haptic, &rejections_);
        break;
      case 1:
        has_head_[i] = motor_cmd_.Next(&head_.motor_cmd, &rejections_);
        break;
      case 2:
        has_head_[i] = mocap_.Next(&head_.mocap, &rejections_);
        break;
      case 3:
        has_head_[i] = imu_.Next(&head_.imu, &rejections_);
        break;
      case 4:
        has_head_[i] = depth_.Next(&head_.depth, &rejections_);
        break;
    }
  }

  HapticStream haptic_;
  MotorCmdStream motor_cmd_;
  MocapStream mocap_;
  ImuStream imu_;
  DepthStream depth_;
  Heads head_;
  bool present_[kNumLogStreams] = {};
  bool has_head_[kNumLogStreams] = {};
  bool need_refill_[kNumLogStreams] = {};
};

}  // namespace

bool BagTopics::IsValid(std::string* error) const {
  const std::pair<const char*, const std::string*> topics[] = {{"haptic", &haptic},
                                                               {"motor_cmd", &motor_cmd},
                                                               {"mocap", &mocap},
                                                               {"imu", &imu},
                                                               {"depth", &depth}};
  for (size_t i = 0; i < std::size(topics); ++i) {
    if (!IsValidGraphName(*topics[i].second)) {
      *error = std::string("topic for ") + topics[i].first + ": '" + *topics[i].second +
               "' is not a ROS topic name (expected e.g. /data_opencm)";
      return false;
    }
    for (size_t j = 0; j < i; ++j)
      if (*topics[i].second == *topics[j].second) {
        *error = std::string("topic ") + *topics[i].second + " is used for both " +
                 topics[j].first + " and " + topics[i].first;
        return false;
      }
  }
  return true;
}

const char* LogStreamName(LogStreamId id) {
  switch (id) {
    case LogStreamId::kHaptic:
      return "haptic";
    case LogStreamId::kMotorCmd:
      return "motor_cmd";
    case LogStreamId::kMocap:
      return "mocap";
    case LogStreamId::kImu:
      return "imu";
    case LogStreamId::kDepth:
      return "depth";
  }
  return "?";
}

bool IsBagPath(const std::string& path) {
  return path.size() > 4 && path.compare(path.size() - 4, 4, ".bag") == 0;
}

bool ResolveLogInfo(const std::string& path, LogInfo* info, bool* has_log_yaml,
                    std::string* error) {
  std::error_code ec;
  *info = LogInfo();
  fs::path folder = path;
  if (IsBagPath(path)) {
    if (!fs::exists(path, ec)) {
      *error = path + ": no such bag file";
      return false;
    }
    if (fs::is_directory(path, ec)) {
      *error = path + ": is a directory, expected a bag file";
      return false;
    }
    folder = fs::path(path).parent_path();
    if (folder.empty()) folder = ".";
  } else if (!fs::exists(path, ec)) {
    *error = path + ": no such log directory or bag";
    return false;
  } else if (!fs::is_directory(path, ec)) {
    *error = path + ": not a log directory (and no .bag extension)";
    return false;
  }
  *has_log_yaml = fs::exists(folder / "log.yaml", ec);
  if (*has_log_yaml) return ReadLogInfo(folder.string(), info, error);
  info->directory = folder.string();
  info->has_truth = fs::is_directory(folder / "truth", ec);
  return true;
}

std::unique_ptr<LogSource> OpenLog(const std::string& path, const BagTopics& topics,
                                   std::string* error) {
  LogInfo info;
  bool has_log_yaml = false;
  if (IsBagPath(path) && !topics.IsValid(error)) return nullptr;
  if (!ResolveLogInfo(path, &info, &has_log_yaml, error)) return nullptr;
  if (IsBagPath(path)) return internal::OpenBagSource(path, info, topics, error);
  auto source = std::make_unique<DirectorySource>(path);
  if (!source->Open(info, error)) return nullptr;
  return source;
}

}  // namespace feeler::io
