// Counts of rejected input records by reason, with the first few located
// examples ("haptic.csv:17: data: frame has 44 characters, expected 45") so a
// user can find the damage. Nothing is dropped without being counted here.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace feeler::io {

class RejectionLog {
 public:
  explicit RejectionLog(size_t max_examples = 20) : max_examples_(max_examples) {}

  /// Counts one rejected record. `file` is the file name, `line` 1-based (0: none),
  /// `field` the column at fault (may be empty), `detail` the reason in words.
  void Add(const std::string& reason, const std::string& file, int64_t line,
           const std::string& field, const std::string& detail);

  int64_t total() const { return total_; }
  int64_t count(const std::string& reason) const;
  const std::map<std::string, int64_t>& by_reason() const { return by_reason_; }
  const std::vector<std::string>& examples() const { return examples_; }
  void Merge(const RejectionLog& other);

 private:
  size_t max_examples_;
  int64_t total_ = 0;
  std::map<std::string, int64_t> by_reason_;
  std::vector<std::string> examples_;
};

}  // namespace feeler::io
