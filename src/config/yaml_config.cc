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
  return ParseSystemConfigText(yaml_text, source_name, config, error);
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
