// Internal: the bag reader behind OpenLog (keeps rosbag out of the public headers).
#pragma once

#include <memory>
#include <string>

#include "feeler/io/log_source.h"

namespace feeler::io::internal {

/// Opens `path` as a bag; `info` is the LogInfo chosen for it (log_source.h).
std::unique_ptr<LogSource> OpenBagSource(const std::string& path, const LogInfo& info,
                                         const BagTopics& topics, std::string* error);

}  // namespace feeler::io::internal
