// Test helper: a fresh directory under the system's temporary directory,
// unique per process and per instance, removed with everything in it when
// the object goes out of scope.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

namespace feeler::testing {

class TempDir {
 public:
  /// `name` makes the path readable in a failure message.
  explicit TempDir(const std::string& name = "test") {
    path_ = std::filesystem::temp_directory_path() /
            ("feeler_" + name + "_" + std::to_string(::getpid()) + "_" +
             std::to_string(counter_++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  std::string str() const { return path_.string(); }
  std::string operator/(const std::string& name) const { return (path_ / name).string(); }
  /// Writes `text` (binary) to the file `name` in the directory.
  void Write(const std::string& name, const std::string& text) const {
    std::ofstream(path_ / name, std::ios::binary) << text;
  }

 private:
  static inline int counter_ = 0;
  std::filesystem::path path_;
};

}  // namespace feeler::testing
