#include "feeler/common/run_script.h"

#include <cstdlib>
#include <filesystem>
#include <system_error>

namespace feeler::common {
namespace fs = std::filesystem;
namespace {

std::string ShellQuote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

}  // namespace

bool RunScript(const std::string& script_path, const std::vector<std::string>& args,
               const std::string& log_path, std::string* error) {
  std::error_code ec;
  if (script_path.empty() || !fs::is_regular_file(script_path, ec)) {
    *error = "script " + (script_path.empty() ? std::string("(none)") : script_path) +
             " not found";
    return false;
  }
  const char* env = std::getenv("FEELER_PYTHON");
  const std::string python =
      env ? env : (fs::exists("/usr/bin/python3", ec) ? "/usr/bin/python3" : "python3");
  std::string cmd = ShellQuote(python) + " " + ShellQuote(script_path);
  for (const std::string& a : args) cmd += " " + ShellQuote(a);
  cmd += " > " + (log_path.empty() ? std::string("/dev/null") : ShellQuote(log_path)) +
         " 2>&1";
  if (std::system(cmd.c_str()) != 0) {
    *error = script_path + " failed" + (log_path.empty() ? "" : ": see " + log_path);
    return false;
  }
  return true;
}

}  // namespace feeler::common
