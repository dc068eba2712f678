#include "feeler/io/staged_output.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <filesystem>
#include <set>

namespace feeler::io {
namespace fs = std::filesystem;

StagedOutput::~StagedOutput() {
  if (staging_.empty() || committed_) return;
  std::error_code ec;
  fs::remove_all(staging_, ec);
}

bool StagedOutput::Begin(const std::string& target, std::string* error) {
  std::error_code ec;
  fs::path t = fs::path(target).lexically_normal();
  if (t.has_filename() == false && t.has_parent_path()) t = t.parent_path();
  if (t.empty() || t == "." || t == "..") t = fs::absolute(t, ec).lexically_normal();
  if (fs::exists(t, ec) && !fs::is_directory(t, ec)) {
    *error = target + ": exists and is not a directory";
    return false;
  }
  const fs::path parent = t.has_parent_path() ? t.parent_path() : fs::path(".");
  fs::create_directories(parent, ec);
  if (!fs::is_directory(parent, ec)) {
    *error = parent.string() + ": cannot create the directory";
    return false;
  }
  const fs::path staging =
      parent / ("." + t.filename().string() + ".partial-" + std::to_string(::getpid()));
  fs::remove_all(staging, ec);
  if (!fs::create_directory(staging, ec)) {
    *error =
        staging.string() + ": cannot create the staging directory (" + ec.message() + ")";
    return false;
  }
  target_ = t.string();
  staging_ = staging.string();
  return true;
}

std::string StagedOutput::InTarget(std::string message) const {
  if (staging_.empty()) return message;
  for (size_t at = message.find(staging_); at != std::string::npos;
       at = message.find(staging_, at + target_.size()))
    message.replace(at, staging_.size(), target_);
  return message;
}

bool StagedOutput::Commit(const std::vector<std::string>& owned, const std::string& last,
                          std::string* error) {
  std::error_code ec;
  if (!fs::exists(target_, ec)) {
    fs::rename(staging_, target_, ec);
    if (ec) {
      *error = target_ + ": cannot move the outputs into place (" + ec.message() + ")";
      return false;
    }
    committed_ = true;
    return true;
  }
  std::set<std::string> staged;
  for (const auto& e : fs::directory_iterator(staging_, ec))
    staged.insert(e.path().filename().string());
  if (ec) {
    *error = staging_ + ": cannot list the outputs (" + ec.message() + ")";
    return false;
  }
  const fs::path t(target_);
  auto remove = [&](const std::string& name) {
    std::error_code rc;
    fs::remove_all(t / name, rc);
    if (rc) *error = (t / name).string() + ": cannot remove (" + rc.message() + ")";
    return !rc;
  };
  if (!last.empty() && !remove(last)) return false;
  for (const std::string& name : owned)
    if (!staged.count(name) && !remove(name)) return false;
  // An old entry that cannot be removed after its swap stops nothing: every
  // new entry is moved in first, and the commit then fails naming it.
  std::string leftover;
  auto move = [&](const std::string& name) {
    std::error_code rc;
    const fs::path from = fs::path(staging_) / name;
    const fs::path to = t / name;
#if defined(__linux__) && defined(RENAME_EXCHANGE)
    // The new entry and the old one swap places (Linux 3.15, ext4, xfs,
    // btrfs, tmpfs), and the old one is removed from the staging directory
    // at once. A rename over an existing file has ext4 start the new file's
    // writeback first (its auto_da_alloc: the new data on disk before the old
    // is gone, without a sync): 0.3-4 ms a file on a shared virtual machine,
    // where the swap and the old file's unlink take ~0.05 ms. Where the
    // target has no such entry or the file system cannot swap (overlayfs
    // across layers: EXDEV), the rename below; any other failure is the
    // target's and is reported.
    const int swapped =
        ::renameat2(AT_FDCWD, from.c_str(), AT_FDCWD, to.c_str(), RENAME_EXCHANGE);
    const int swap_errno = errno;
    if (swapped == 0) {
      fs::remove_all(from, rc);
      if (rc && leftover.empty())
        leftover = to.string() +
                   ": in place, but the old one could not be removed from " +
                   from.string() + " (" + rc.message() + ")";
      return true;
    }
    if (swap_errno != ENOENT && swap_errno != EINVAL && swap_errno != ENOSYS &&
        swap_errno != EOPNOTSUPP && swap_errno != EXDEV) {
      *error = to.string() + ": cannot move into place (" +
               std::error_code(swap_errno, std::generic_category()).message() + ")";
      return false;
    }
#endif
    // A rename replaces a file by a file only: a folder on either side goes
    // first.
    const bool exists = fs::exists(to, rc);
    const bool folder =
        !rc && exists && (fs::is_directory(to, rc) || fs::is_directory(from, rc));
    if (!rc && folder) fs::remove_all(to, rc);
    if (rc) {
      *error = to.string() + ": cannot remove (" + rc.message() + ")";
      return false;
    }
    fs::rename(from, to, rc);
    if (rc) *error = to.string() + ": cannot move into place (" + rc.message() + ")";
    return !rc;
  };
  for (const std::string& name : staged)
    if (name != last && !move(name)) return false;
  if (staged.count(last) && !move(last)) return false;
  if (leftover.empty()) {
    fs::remove(staging_, ec);
    if (ec)
      leftover = "the outputs are in place, but " + staging_ + " could not be removed (" +
                 ec.message() + ")";
  }
  if (!leftover.empty()) {
    *error = leftover;
    return false;
  }
  committed_ = true;
  return true;
}

}  // namespace feeler::io
