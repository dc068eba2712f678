// Output directories written all at once: a job writes its files into a
// staging directory beside the target (same parent, hence the same file
// system) and Commit() moves them into place when every write succeeded. A
// failed job leaves the target as it was; a rerun replaces the job's old
// files, including the ones it no longer writes.
#pragma once

#include <string>
#include <vector>

namespace feeler::io {

class StagedOutput {
 public:
  StagedOutput() = default;
  ~StagedOutput();  ///< Removes the staging directory unless committed.
  StagedOutput(const StagedOutput&) = delete;
  StagedOutput& operator=(const StagedOutput&) = delete;

  /// Creates an empty staging directory for `target` (a directory, created by
  /// Commit() if missing). False with the reason when `target` is not a
  /// directory or its parent cannot hold the staging directory.
  bool Begin(const std::string& target, std::string* error);
  /// Where the job writes its files.
  const std::string& dir() const { return staging_; }
  const std::string& target() const { return target_; }
  /// `message` with the staging directory's path replaced by the target's
  /// (for errors about files being written).
  std::string InTarget(std::string message) const;

  /// Moves every file and folder of the staging directory into the target,
  /// replacing entries of the same name. The entries named in `owned` that
  /// the job did not write this time are removed from the target. `last` (a
  /// summary describing the others) is removed first and moved in last, so
  /// the target never holds a summary of other files than its own.
  bool Commit(const std::vector<std::string>& owned, const std::string& last,
              std::string* error);

 private:
  std::string target_, staging_;
  bool committed_ = false;
};

}  // namespace feeler::io
