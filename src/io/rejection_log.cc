#include "feeler/io/rejection_log.h"

namespace feeler::io {

void RejectionLog::Add(const std::string& reason, const std::string& file, int64_t line,
                       const std::string& field, const std::string& detail) {
  ++total_;
  ++by_reason_[reason];
  if (examples_.size() < max_examples_) {
    std::string s = file;
    if (line > 0) s += ":" + std::to_string(line);
    s += ": ";
    if (!field.empty()) s += field + ": ";
    s += detail;
    examples_.push_back(std::move(s));
  }
}

int64_t RejectionLog::count(const std::string& reason) const {
  auto it = by_reason_.find(reason);
  return it == by_reason_.end() ? 0 : it->second;
}

void RejectionLog::Merge(const RejectionLog& other) {
  total_ += other.total_;
  for (const auto& [k, v] : other.by_reason_) by_reason_[k] += v;
  for (const auto& e : other.examples_)
    if (examples_.size() < max_examples_) examples_.push_back(e);
}

}  // namespace feeler::io
