// Where feeler finds its shipped files (configs, walls, scenarios, scripts),
// in this order: the FEELER_DATA_DIR / FEELER_SCRIPTS_DIR environment
// variables, the source tree the library was built from, the install tree
// (CMAKE_INSTALL_DATADIR/feeler), and `data/` or `scripts/` below the current
// directory.
#pragma once

#include <string>
#include <vector>

namespace feeler::config {

/// The first existing `<data dir>/relative` (for example "config/x.yaml",
/// "walls/quay.ply"); empty if none exists.
std::string FindDataFile(const std::string& relative);

/// The first existing `<scripts dir>/name` (for example "report.py"); empty if
/// none exists.
std::string FindScript(const std::string& name);

/// Runs the Python script `name` (found by FindScript) with `args`, its output
/// going to `log_path` (nothing if empty). The interpreter: $FEELER_PYTHON,
/// else /usr/bin/python3 (Debian's, with the packages setup.sh installs), else
/// python3 on the PATH. Arguments are shell-quoted. False, with the reason in
/// `error`, if the script is missing or exits non-zero.
bool RunScript(const std::string& name, const std::vector<std::string>& args,
               const std::string& log_path, std::string* error);

}  // namespace feeler::config
