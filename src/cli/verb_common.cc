#include <memory>

#include "feeler/io/log_source.h"
#include "verb.h"

namespace feeler::cli {

bool ReadLogInfoForVerb(const std::string& log, io::LogInfo* info, std::string* error) {
  if (io::IsBagPath(log)) {
    const std::unique_ptr<io::LogSource> source =
        io::OpenLog(log, io::BagTopics(), error);
    if (!source) return false;
    *info = source->info();
    return true;
  }
  if (io::ReadLogInfo(log, info, error)) return true;
  // Without log.yaml a log can still be processed with the defaults.
  if (error->find("log.yaml: missing") == std::string::npos) return false;
  std::cerr << "feeler: warning: " << *error << "; using the default config\n";
  *info = io::LogInfo();
  info->directory = log;
  error->clear();
  return true;
}

}  // namespace feeler::cli
