#include "feeler/io/log_source.h"
#include "verb.h"

namespace feeler::cli {

bool ReadLogInfoForVerb(const std::string& log, io::LogInfo* info, std::string* error) {
  bool has_log_yaml = false;
  if (!io::ResolveLogInfo(log, info, &has_log_yaml, error)) return false;
  // Without log.yaml a log directory can still be processed with the defaults.
  if (!has_log_yaml && !io::IsBagPath(log))
    std::cerr << "feeler: warning: " << log
              << "/log.yaml: missing; using the default config\n";
  return true;
}

}  // namespace feeler::cli
