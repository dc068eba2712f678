#include "feeler/io/log_directory.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace feeler::io {
namespace fs = std::filesystem;

bool ReadLogInfo(const std::string& dir, LogInfo* info, std::string* error) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) {
    *error = dir + ": no such log directory";
    return false;
  }
  if (!fs::is_directory(dir, ec)) {
    *error = dir + ": not a directory (expected a log directory)";
    return false;
  }
  *info = LogInfo();
  info->directory = dir;
  const std::string path = dir + "/log.yaml";
  if (!fs::exists(path, ec)) {
    *error = path + ": missing (every log directory has a log.yaml)";
    return false;
  }
  try {
    const YAML::Node root = YAML::LoadFile(path);
    if (!root.IsMap()) {
      *error = path + ": expected a map of keys";
      return false;
    }
    for (const auto& kv : root) {
      const std::string key = kv.first.as<std::string>("");
      const YAML::Node& v = kv.second;
      const int line = kv.first.Mark().line + 1;
      auto bad = [&](const std::string& why) {
        *error = path + ":" + std::to_string(line) + ": " + key + ": " + why;
        return false;
      };
      if (key == "format_version") {
        if (!v.IsScalar() || !YAML::convert<int>::decode(v, info->format_version))
          return bad("expected an integer");
        if (info->format_version != kLogFormatVersion)
          return bad("format_version " + std::to_string(info->format_version) +
                     " is not supported (this reader knows " +
                     std::to_string(kLogFormatVersion) + ")");
      } else if (key == "setup") {
        info->setup = v.as<std::string>("");
        if (info->setup != "mission" && info->setup != "bench")
          return bad("must be mission or bench, got '" + info->setup + "'");
      } else if (key == "medium") {
        info->medium = v.as<std::string>("");
        if (info->medium != "water" && info->medium != "air")
          return bad("must be water or air, got '" + info->medium + "'");
      } else if (key == "config") {
        if (v.IsScalar()) {
          info->config = v.Scalar();
        } else if (v.IsMap()) {
          info->config = YAML::Dump(v);
          info->config_inline = true;
        } else if (!v.IsNull()) {
          return bad("expected a file name or a map");
        }
      } else if (key == "description") {
        info->description = v.IsScalar() ? v.Scalar() : "";
      }
      // Other keys are free-form additions by other tools: kept, not an error.
    }
  } catch (const YAML::Exception& e) {
    *error = path + ":" + std::to_string(e.mark.line + 1) + ": not valid YAML: " + e.msg;
    return false;
  }
  info->has_truth = fs::is_directory(dir + "/truth", ec);
  return true;
}

bool WriteLogInfo(const std::string& dir, const LogInfo& info, std::string* error) {
  YAML::Emitter out;
  out << YAML::BeginMap;
  out << YAML::Key << "format_version" << YAML::Value << kLogFormatVersion;
  out << YAML::Key << "setup" << YAML::Value << info.setup;
  out << YAML::Key << "medium" << YAML::Value << info.medium;
  if (!info.config.empty()) {
    out << YAML::Key << "config" << YAML::Value;
    if (info.config_inline)
      out << YAML::Load(info.config);
    else
      out << info.config;
  }
  out << YAML::Key << "description" << YAML::Value << info.description;
  out << YAML::EndMap;
  std::ofstream f(dir + "/log.yaml");
  f << out.c_str() << "\n";
  if (!f) {
    *error = dir + "/log.yaml: cannot write";
    return false;
  }
  return true;
}

namespace {

// Parses fields[first..] as finite doubles; counts the first bad one.
bool ParseNumbers(const std::vector<std::string_view>& fields,
                  const std::vector<std::string>& columns, size_t first, double* out,
                  const CsvReader& reader, RejectionLog* rejections) {
  for (size_t i = first; i < fields.size(); ++i) {
    if (!ParseDouble(fields[i], &out[i - first])) {
      std::string text(fields[i].substr(0, 40));
      for (char& c : text)
        if (static_cast<unsigned char>(c) < 32 || static_cast<unsigned char>(c) > 126)
          c = '?';
      rejections->Add("bad_number", reader.file_name(), reader.line(), columns[i],
                      "'" + text + "' is not a finite number");
      return false;
    }
  }
  return true;
}

}  // namespace

// ---- haptic.csv
template <>
const std::vector<std::string>& LogStream<HapticRow>::Columns() {
  static const std::vector<std::string> c{"stamp_ns", "data"};
  return c;
}
template <>
const char* LogStream<HapticRow>::FileName() {
  return "haptic.csv";
}
template <>
bool LogStream<HapticRow>::Next(HapticRow* row, RejectionLog* rejections) {
  if (!reader_.Next(&row->stamp_ns, &fields_, rejections)) return false;
  row->data = fields_[1];
  row->line = reader_.line();
  reader_.Accept(row->stamp_ns);
  return true;
}

// ---- motor_cmd.csv
template <>
const std::vector<std::string>& LogStream<MotorCmdRow>::Columns() {
  static const std::vector<std::string> c{"stamp_ns", "ticks1", "ticks2"};
  return c;
}
template <>
const char* LogStream<MotorCmdRow>::FileName() {
  return "motor_cmd.csv";
}
template <>
bool LogStream<MotorCmdRow>::Next(MotorCmdRow* row, RejectionLog* rejections) {
  while (reader_.Next(&row->stamp_ns, &fields_, rejections)) {
    int64_t t[2];
    bool ok = true;
    for (int i = 0; i < 2 && ok; ++i) {
      if (!ParseInt64(fields_[1 + i], &t[i]) || t[i] < -100000 || t[i] > 100000) {
        rejections->Add(
            "bad_number", reader_.file_name(), reader_.line(), Columns()[1 + i],
            "'" + std::string(fields_[1 + i].substr(0, 40)) + "' is not a tick count");
        ok = false;
      }
    }
    if (!ok) continue;
    row->ticks1 = static_cast<int>(t[0]);
    row->ticks2 = static_cast<int>(t[1]);
    reader_.Accept(row->stamp_ns);
    return true;
  }
  return false;
}

// ---- mocap.csv
template <>
const std::vector<std::string>& LogStream<MocapRow>::Columns() {
  static const std::vector<std::string> c{"stamp_ns", "x",  "y",  "z",
                                          "qx",       "qy", "qz", "qw"};
  return c;
}
template <>
const char* LogStream<MocapRow>::FileName() {
  return "mocap.csv";
}
template <>
bool LogStream<MocapRow>::Next(MocapRow* row, RejectionLog* rejections) {
  double v[7];
  while (reader_.Next(&row->stamp_ns, &fields_, rejections)) {
    if (!ParseNumbers(fields_, Columns(), 1, v, reader_, rejections)) continue;
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    const double n = q.norm();
    if (std::abs(n - 1.0) > 1e-2) {
      rejections->Add("bad_quaternion", reader_.file_name(), reader_.line(),
                      "qx,qy,qz,qw", "norm " + std::to_string(n) + " is not 1");
      continue;
    }
    row->p_WM = Eigen::Vector3d(v[0], v[1], v[2]);
    row->q_WM = q.normalized();
    reader_.Accept(row->stamp_ns);
    return true;
  }
  return false;
}

// ---- imu.csv
template <>
const std::vector<std::string>& LogStream<ImuRow>::Columns() {
  static const std::vector<std::string> c{"stamp_ns", "wx", "wy", "wz", "ax", "ay", "az"};
  return c;
}
template <>
const char* LogStream<ImuRow>::FileName() {
  return "imu.csv";
}
template <>
bool LogStream<ImuRow>::Next(ImuRow* row, RejectionLog* rejections) {
  double v[6];
  while (reader_.Next(&row->stamp_ns, &fields_, rejections)) {
    if (!ParseNumbers(fields_, Columns(), 1, v, reader_, rejections)) continue;
    row->w_B = Eigen::Vector3d(v[0], v[1], v[2]);
    row->a_B = Eigen::Vector3d(v[3], v[4], v[5]);
    reader_.Accept(row->stamp_ns);
    return true;
  }
  return false;
}

// ---- depth.csv
template <>
const std::vector<std::string>& LogStream<DepthRow>::Columns() {
  static const std::vector<std::string> c{"stamp_ns", "depth_m"};
  return c;
}
template <>
const char* LogStream<DepthRow>::FileName() {
  return "depth.csv";
}
template <>
bool LogStream<DepthRow>::Next(DepthRow* row, RejectionLog* rejections) {
  double v[1];
  while (reader_.Next(&row->stamp_ns, &fields_, rejections)) {
    if (!ParseNumbers(fields_, Columns(), 1, v, reader_, rejections)) continue;
    row->depth_m = v[0];
    reader_.Accept(row->stamp_ns);
    return true;
  }
  return false;
}

}  // namespace feeler::io
