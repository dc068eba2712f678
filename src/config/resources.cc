#include "feeler/config/resources.h"

#include <cstdlib>
#include <filesystem>
#include <system_error>
#include <vector>

namespace feeler::config {
namespace fs = std::filesystem;
namespace {

std::string ShellQuote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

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

bool RunScript(const std::string& name, const std::vector<std::string>& args,
               const std::string& log_path, std::string* error) {
  const std::string script = FindScript(name);
  if (script.empty()) {
    *error = "scripts/" + name + " not found (set FEELER_SCRIPTS_DIR)";
    return false;
  }
  std::error_code ec;
  const char* env = std::getenv("FEELER_PYTHON");
  const std::string python =
      env ? env : (fs::exists("/usr/bin/python3", ec) ? "/usr/bin/python3" : "python3");
  std::string cmd = ShellQuote(python) + " " + ShellQuote(script);
  for (const std::string& a : args) cmd += " " + ShellQuote(a);
  cmd += " > " + (log_path.empty() ? std::string("/dev/null") : ShellQuote(log_path)) +
         " 2>&1";
  if (std::system(cmd.c_str()) != 0) {
    *error = script + " failed" + (log_path.empty() ? "" : ": see " + log_path);
    return false;
  }
  return true;
}

}  // namespace feeler::config
