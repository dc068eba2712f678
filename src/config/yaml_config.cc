#include "feeler/config/yaml_config.h"

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "config/yaml_archive.h"
#include "feeler/config/resources.h"

namespace feeler::config {
namespace fs = std::filesystem;

namespace {

// Physical bounds of the keys that size buffers, spans or rates: a value past
// them is a typo or a unit error, and would otherwise be taken (max_gap_s =
// 1e6 sizes the pose buffer at 12 GB; 1e10 overflows its nanoseconds).
struct Bound {
  const char* key;
  double (*get)(const SystemConfig&);
  double lo, hi;
};
const Bound kBounds[] = {
    {"sensors.ft.rate_hz", [](const SystemConfig& c) { return c.sensors.ft.rate_hz; },
     1.0, 1e5},
    {"sensors.ft.latency_s", [](const SystemConfig& c) { return c.sensors.ft.latency_s; },
     0.0, 1.0},
    {"sensors.mocap.rate_hz",
     [](const SystemConfig& c) { return c.sensors.mocap.rate_hz; }, 1.0, 1e4},
    {"sensors.mocap.latency_s",
     [](const SystemConfig& c) { return c.sensors.mocap.latency_s; }, 0.0, 1.0},
    {"sensors.mocap.max_gap_s",
     [](const SystemConfig& c) { return c.sensors.mocap.max_gap_s; }, 1e-4, 10.0},
    {"sensors.mocap.noise_std_m",
     [](const SystemConfig& c) { return c.sensors.mocap.noise_std_m; }, 0.0, 1.0},
    {"sensors.imu.rate_hz", [](const SystemConfig& c) { return c.sensors.imu.rate_hz; },
     1.0, 1e5},
    {"sensors.depth.rate_hz",
     [](const SystemConfig& c) { return c.sensors.depth.rate_hz; }, 0.01, 1e4},
    {"decoder.cutoff_hz", [](const SystemConfig& c) { return c.decoder.cutoff_hz; }, 1e-3,
     1e5},
    {"contact.time_offset_std_s",
     [](const SystemConfig& c) { return c.contact.time_offset_std_s; }, 0.0, 1.0},
    {"contact.wall_memory_s",
     [](const SystemConfig& c) { return c.contact.wall_memory_s; }, 1e-3, 86400.0},
};

bool WithinBounds(const SystemConfig& config, const std::string& source_name,
                  std::string* error) {
  for (const Bound& b : kBounds) {
    const double v = b.get(config);
    if (v >= b.lo && v <= b.hi) continue;
    std::ostringstream s;
    s << source_name << ": " << b.key << ": must be in [" << b.lo << ", " << b.hi
      << "], got " << v;
    *error = s.str();
    return false;
  }
  return true;
}

bool ParseSystemConfigText(const std::string& yaml_text, const std::string& source_name,
                           SystemConfig* config, std::string* error) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    *error = source_name + ":" + std::to_string(e.mark.line + 1) +
             ": not valid YAML: " + e.msg;
    return false;
  }
  if (root.IsNull()) return config->IsValid(error);  // Empty file: all defaults.
  return ReadStruct(root, source_name, config, error);
}

}  // namespace

bool ParseSystemConfig(const std::string& yaml_text, const std::string& source_name,
                       SystemConfig* config, std::string* error) {
  return ParseSystemConfigText(yaml_text, source_name, config, error) &&
         WithinBounds(*config, source_name, error);
}

bool ReadConfigText(const std::string& path, const std::string& what, std::string* text,
                    std::string* error) {
  constexpr std::uintmax_t kMaxBytes = 16u << 20;
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st)) {
    *error = path + ": cannot open the " + what;
    return false;
  }
  if (fs::is_directory(st)) {
    *error = path + ": is a directory, not a " + what;
    return false;
  }
  if (!fs::is_regular_file(st)) {
    *error = path + ": not a regular file (a device or a pipe), not a " + what;
    return false;
  }
  const std::uintmax_t size = fs::file_size(path, ec);
  if (ec || size > kMaxBytes) {
    *error = path + ": " + (ec ? "cannot read its size" : "larger than 16 MiB") +
             ", not a " + what;
    return false;
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    *error = path + ": cannot open the " + what;
    return false;
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  *text = buffer.str();
  return true;
}

bool LoadSystemConfig(const std::string& path, SystemConfig* config, std::string* error) {
  std::string text;
  if (!ReadConfigText(path, "config file", &text, error)) return false;
  return ParseSystemConfig(text, fs::path(path).filename().string(), config, error);
}

bool OverrideToYaml(const std::string& a, std::string* yaml, std::string* error) {
  const size_t eq = a.find('=');
  if (eq == std::string::npos || eq == 0) {
    *error = "--set " + a + ": expected key=value";
    return false;
  }
  const std::string key = a.substr(0, eq);
  const std::string value = a.substr(eq + 1);
  if (value.find_first_of("\r\n") != std::string::npos ||
      key.find_first_of("\r\n") != std::string::npos) {
    *error = "--set " + key + ": a line break in an override would set further keys";
    return false;
  }
  // {k1: {k2: {...: value}}}
  std::string text, indent;
  size_t start = 0;
  while (true) {
    const size_t dot = key.find('.', start);
    const std::string part = key.substr(start, dot - start);
    if (part.empty()) {
      *error = "--set " + a + ": empty key component";
      return false;
    }
    text += indent + part + ":";
    if (dot == std::string::npos) break;
    text += "\n";
    indent += "  ";
    start = dot + 1;
  }
  *yaml = text + " " + value + "\n";
  return true;
}

bool ApplyOverrides(const std::vector<std::string>& assignments, SystemConfig* config,
                    std::string* error) {
  for (const std::string& a : assignments) {
    std::string text;
    if (!OverrideToYaml(a, &text, error)) return false;
    if (!ParseSystemConfig(text, "--set " + a, config, error)) return false;
  }
  return config->IsValid(error);
}

std::string SystemConfigToYaml(const SystemConfig& config) { return WriteStruct(config); }

std::string DefaultConfigPath() { return FindDataFile("config/bluerov2_antenna.yaml"); }

}  // namespace feeler::config
