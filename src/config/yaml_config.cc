#include "feeler/config/yaml_config.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "config/yaml_archive.h"
#include "feeler/config/resources.h"

namespace feeler::config {
namespace fs = std::filesystem;

bool ParseSystemConfig(const std::string& yaml_text, const std::string& source_name,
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

bool LoadSystemConfig(const std::string& path, SystemConfig* config, std::string* error) {
  std::ifstream in(path);
  if (!in) {
    *error = path + ": cannot open the config file";
    return false;
  }
  std::stringstream text;
  text << in.rdbuf();
  return ParseSystemConfig(text.str(), fs::path(path).filename().string(), config, error);
}

bool ApplyOverrides(const std::vector<std::string>& assignments, SystemConfig* config,
                    std::string* error) {
  for (const std::string& a : assignments) {
    const size_t eq = a.find('=');
    if (eq == std::string::npos || eq == 0) {
      *error = "--set " + a + ": expected key=value";
      return false;
    }
    const std::string key = a.substr(0, eq);
    const std::string value = a.substr(eq + 1);
    // Build {k1: {k2: {...: value}}} and read it over the current config.
    std::string text;
    std::string indent;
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
    text += " " + value + "\n";
    if (!ParseSystemConfig(text, "--set " + a, config, error)) return false;
  }
  return config->IsValid(error);
}

std::string SystemConfigToYaml(const SystemConfig& config) { return WriteStruct(config); }

std::string DefaultConfigPath() { return FindDataFile("config/bluerov2_antenna.yaml"); }

}  // namespace feeler::config
