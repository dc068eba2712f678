// libFuzzer: the system config loader (YAML text, every key checked).
#include <cstddef>
#include <cstdint>
#include <string>

#include "feeler/config/yaml_config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  feeler::config::SystemConfig config;
  std::string error;
  if (feeler::config::ParseSystemConfig(text, "fuzz.yaml", &config, &error))
    (void)feeler::config::SystemConfigToYaml(config);
  return 0;
}
