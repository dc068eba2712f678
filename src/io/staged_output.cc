#include "feeler/io/staged_output.h"

#include <unistd.h>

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
  auto move = [&](const std::string& name) {
    std::error_code rc;
    if (fs::is_directory(t / name, rc)) fs::remove_all(t / name, rc);
    fs::rename(fs::path(staging_) / name, t / name, rc);
    if (rc)
      *error = (t / name).string() + ": cannot move into place (" + rc.message() + ")";
    return !rc;
  };
  for (const std::string& name : staged)
    if (name != last && !move(name)) return false;
  if (staged.count(last) && !move(last)) return false;
  fs::remove_all(staging_, ec);
  committed_ = true;
  return true;
}

}  // namespace feeler::io
