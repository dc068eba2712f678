// A progress bar on stderr for long runs, shown only when stderr is a terminal
// (logs and CI stay clean). Thread-compatible, not thread-safe. The library's
// jobs report progress through a std::function<void(double)>; the verbs draw
// it with this bar.
#pragma once

#include <chrono>
#include <string>

namespace feeler::cli {

class ProgressBar {
 public:
  explicit ProgressBar(std::string label, bool enabled = IsTerminal());
  ~ProgressBar();
  /// `fraction` in [0, 1]; redraws at most ten times a second.
  void Update(double fraction);
  void Done();
  static bool IsTerminal();

 private:
  std::string label_;
  bool enabled_;
  bool done_ = false;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace feeler::cli
