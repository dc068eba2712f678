// Internal: rosbag::Bag loads its encryptor through pluginlib's class_loader
// in its constructor, on open and on close, and unloads it in its destructor;
// class_loader does not lock loading against unloading, so two bags opened or
// closed at once in two threads (reconstruct's contact pass reads a bag beside
// the main pass) can fail with "no factory exists" or crash (ros2/rosbag2
// #2350, ros/class_loader #39). Every Bag here is made, opened, closed and
// destroyed under one lock of the bag module; reading and writing records
// need none.
#pragma once

#include <rosbag/bag.h>

#include <memory>
#include <mutex>
#include <string>

namespace feeler::io::internal {

/// The bag module's lock on class_loader (one per process: the module is one
/// library, or linked into a static build once).
inline std::mutex& RosbagPluginLock() {
  static std::mutex m;
  return m;
}

struct LockedBagDeleter {
  void operator()(rosbag::Bag* bag) const {
    std::lock_guard<std::mutex> lock(RosbagPluginLock());
    delete bag;
  }
};
/// A rosbag::Bag destroyed under the lock.
using LockedBag = std::unique_ptr<rosbag::Bag, LockedBagDeleter>;

/// A closed Bag, made under the lock.
inline LockedBag MakeLockedBag() {
  std::lock_guard<std::mutex> lock(RosbagPluginLock());
  return LockedBag(new rosbag::Bag());
}

/// Opens `bag` under the lock (rosbag's exceptions pass through).
inline void OpenLocked(rosbag::Bag* bag, const std::string& path, uint32_t mode) {
  std::lock_guard<std::mutex> lock(RosbagPluginLock());
  bag->open(path, mode);
}

/// Closes `bag` under the lock (rosbag's exceptions pass through).
inline void CloseLocked(rosbag::Bag* bag) {
  std::lock_guard<std::mutex> lock(RosbagPluginLock());
  bag->close();
}

}  // namespace feeler::io::internal
