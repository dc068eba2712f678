// Internal: the ROS bag reader and writer live in a module of their own
// (libfeeler_bag.so), loaded on the first bag: rosbag and what it pulls in
// (roslib, rospack, Python, Boost; a third of the libraries) cost every
// process ≈ 15 ms of loading, and most never see a bag. A static build links
// the module's sources in and finds the functions without loading anything.
#pragma once

#include <memory>
#include <string>

#include "feeler/io/log_convert.h"
#include "feeler/io/log_source.h"

namespace feeler::io::internal {

struct BagFunctions {
  /// bag_source.h OpenBagSource.
  std::unique_ptr<LogSource> (*open)(const std::string& path, const LogInfo& info,
                                     const BagTopics& topics, std::string* error);
  /// Writes every event of `source` (a log directory) as the bag `bag_path`
  /// (log_convert.h WriteBag).
  bool (*write)(LogSource* source, const std::string& bag_path, const BagTopics& topics,
                ConvertSummary* summary, std::string* error);
};

/// The module's functions (loaded once, never unloaded); null with `*error`
/// naming the file and the loader's reason when the module cannot be loaded.
const BagFunctions* LoadBagFunctions(std::string* error);

}  // namespace feeler::io::internal

/// The module's one entry point.
extern "C" const feeler::io::internal::BagFunctions* feeler_bag_functions();
