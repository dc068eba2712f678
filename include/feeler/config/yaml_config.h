// YAML loading and writing of configuration structs.
//
// The loader is strict: an unknown key, a value of the wrong type or a value out
// of its range is an error whose message names the file, the key (dotted path)
// and the reason, for example
//   bluerov2_antenna.yaml: rod.length_m: must be > 0, got -0.4
// Keys that the file leaves out keep their in-class defaults.
#pragma once

#include <string>
#include <vector>

#include "feeler/config/system_config.h"

namespace feeler::config {

/// Loads `path` into `*config`, starting from the values already in it. Returns
/// false and sets `*error` (one line) on any problem; `*config` is then unspecified.
bool LoadSystemConfig(const std::string& path, SystemConfig* config, std::string* error);

/// Same, from YAML text; `source_name` stands for the file name in messages.
bool ParseSystemConfig(const std::string& yaml_text, const std::string& source_name,
                       SystemConfig* config, std::string* error);

/// Applies `key=value` overrides (dotted keys, YAML values: `rod.length_m=0.5`,
/// `model.large_deflection.enabled=false`, `sensors.ft.noise_std=[0,0,0,0,0,0]`),
/// then validates. Messages name the override.
bool ApplyOverrides(const std::vector<std::string>& assignments, SystemConfig* config,
                    std::string* error);

/// One `key=value` override (dotted key) as nested YAML text
/// (`a.b=1` → "a:\n  b: 1\n"). False with *error naming the override when it
/// has no `=`, an empty key component, or a line break in the value (which
/// would set further keys).
bool OverrideToYaml(const std::string& assignment, std::string* yaml, std::string* error);

/// The text of a config or scenario file `path`; `what` names it in messages
/// ("config file"). Refuses a directory, a special file (a device or a pipe:
/// /dev/zero would never end) and files over 16 MiB, with a one-line *error.
bool ReadConfigText(const std::string& path, const std::string& what, std::string* text,
                    std::string* error);

/// The config as YAML text, every field written (round-trips through the loader).
std::string SystemConfigToYaml(const SystemConfig& config);

/// The shipped default config file, data/config/bluerov2_antenna.yaml, found
/// as config/resources.h says; empty if not found.
std::string DefaultConfigPath();

}  // namespace feeler::config
