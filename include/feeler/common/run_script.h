// Runs a Python script as a child process (the report and plot scripts).
#pragma once

#include <string>
#include <vector>

namespace feeler::common {

/// Runs the Python script at `script_path` (for example found by
/// config::FindScript) with `args`, its output going to `log_path` (nothing if
/// empty). The interpreter: $FEELER_PYTHON, else /usr/bin/python3 (Debian's,
/// with the packages setup.sh installs), else python3 on the PATH. Arguments
/// are shell-quoted. False, with the reason in `error`, if the script does not
/// exist or exits non-zero.
bool RunScript(const std::string& script_path, const std::vector<std::string>& args,
               const std::string& log_path, std::string* error);

}  // namespace feeler::common
