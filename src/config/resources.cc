#include "feeler/config/resources.h"

#include <cstdlib>
#include <filesystem>
#include <system_error>
#include <vector>

namespace feeler::config {
namespace fs = std::filesystem;
namespace {

std::string FindIn(const char* env_var, std::vector<fs::path> dirs, const char* local,
                   const std::string& relative) {
  if (const char* env = std::getenv(env_var)) dirs.insert(dirs.begin(), fs::path(env));
  dirs.emplace_back(local);
  for (const fs::path& d : dirs) {
    std::error_code ec;
    const fs::path p = d / relative;
    if (fs::is_regular_file(p, ec)) return p.string();
  }
  return {};
}

}  // namespace

std::string FindDataFile(const std::string& relative) {
  return FindIn("FEELER_DATA_DIR", {FEELER_SOURCE_DATA_DIR, FEELER_INSTALL_DATA_DIR},
                "data", relative);
}

std::string FindScript(const std::string& name) {
  return FindIn("FEELER_SCRIPTS_DIR",
                {FEELER_SOURCE_SCRIPTS_DIR, FEELER_INSTALL_DATA_DIR "/scripts"},
                "scripts", name);
}

}  // namespace feeler::config
