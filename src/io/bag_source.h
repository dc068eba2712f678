// Internal: the bag reader behind OpenLog and the writer behind WriteBag (keep
// rosbag out of the public headers; both in the bag module, bag_module.h).
#pragma once

#include <memory>
#include <string>

#include "feeler/io/log_convert.h"
#include "feeler/io/log_source.h"

namespace feeler::io::internal {

/// Opens `path` as a bag; `info` is the LogInfo chosen for it (log_source.h).
std::unique_ptr<LogSource> OpenBagSource(const std::string& path, const LogInfo& info,
                                         const BagTopics& topics, std::string* error);

/// Writes every event of `source` as the bag `bag_path` (WriteBag's writing;
/// the caller merges the source's rejections).
bool WriteBagEvents(LogSource* source, const std::string& bag_path,
                    const BagTopics& topics, ConvertSummary* summary, std::string* error);

}  // namespace feeler::io::internal
