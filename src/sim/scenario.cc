#include "feeler/sim/scenario.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "config/yaml_archive.h"
#include "feeler/config/yaml_config.h"

namespace feeler::sim {
namespace fs = std::filesystem;

std::string ScenarioDirectory(const std::string& path) {
  return fs::path(path).parent_path().string();
}

std::string ScenarioToYaml(const Scenario& scenario) {
  return config::WriteStruct(scenario);
}

namespace {

bool ReadYaml(const std::string& text, const std::string& source, Scenario* sc,
              std::string* error) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    *error =
        source + ":" + std::to_string(e.mark.line + 1) + ": not valid YAML: " + e.msg;
    return false;
  }
  return config::ReadStruct(root, source, sc, error);
}

}  // namespace

bool LoadScenario(const std::string& path, const std::vector<std::string>& overrides,
                  Scenario* sc, config::SystemConfig* system, std::string* error) {
  std::string text;
  if (!config::ReadConfigText(path, "scenario file", &text, error)) return false;
  *sc = Scenario();
  const std::string name = fs::path(path).filename().string();
  if (!ReadYaml(text, name, sc, error)) return false;
  if (sc->name.empty()) sc->name = fs::path(path).stem().string();

  std::vector<std::string> config_overrides, scenario_overrides;
  for (const std::string& o : overrides) {
    if (o.rfind("config.", 0) == 0)
      config_overrides.push_back(o.substr(7));
    else
      scenario_overrides.push_back(o);
  }
  for (const std::string& a : scenario_overrides) {
    std::string yaml;
    if (!config::OverrideToYaml(a, &yaml, error)) return false;
    YAML::Node node;
    try {
      node = YAML::Load(yaml);
    } catch (const YAML::Exception& e) {
      *error = "--set " + a + ": not valid YAML: " + e.msg;
      return false;
    }
    if (!config::ReadStruct(node, "--set " + a, sc, error)) return false;
  }

  // The system config: next to the scenario, then the shipped ones.
  *system = config::SystemConfig();
  std::error_code ec;
  fs::path cfg = sc->config;
  if (cfg.is_relative()) {
    const fs::path local = fs::path(ScenarioDirectory(path)) / cfg;
    const std::string def = config::DefaultConfigPath();
    const fs::path shipped = def.empty() ? fs::path() : fs::path(def).parent_path() / cfg;
    if (fs::exists(local, ec))
      cfg = local;
    else if (!shipped.empty() && fs::exists(shipped, ec))
      cfg = shipped;
  }
  if (!config::LoadSystemConfig(cfg.string(), system, error)) return false;
  system->medium = sc->medium;
  return config::ApplyOverrides(config_overrides, system, error);
}

}  // namespace feeler::sim
