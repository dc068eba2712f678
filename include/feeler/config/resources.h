// Where feeler finds its shipped files (configs, walls, scenarios, scripts),
// in this order: the FEELER_DATA_DIR / FEELER_SCRIPTS_DIR environment
// variables, the source tree the library was built from, the install tree
// (CMAKE_INSTALL_DATADIR/feeler), and `data/` or `scripts/` below the current
// directory.
#pragma once

#include <string>

namespace feeler::config {

/// The first existing `<data dir>/relative` (for example "config/x.yaml",
/// "walls/quay.ply"); empty if none exists.
std::string FindDataFile(const std::string& relative);

/// The first existing `<scripts dir>/name` (for example "report.py"); empty if
/// none exists (common::RunScript runs it).
std::string FindScript(const std::string& name);

}  // namespace feeler::config
