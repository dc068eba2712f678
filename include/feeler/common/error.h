// The error convention for user input and numerical failure: functions return
// false and say why in an optional `std::string* error`.
#pragma once

#include <string>
#include <utility>

namespace feeler::common {

/// Sets *error to `message` (when error is not null) and returns false, so that
/// a check reads `if (n < 1) return common::Fail(error, "n must be >= 1");`.
inline bool Fail(std::string* error, std::string message) {
  if (error) *error = std::move(message);
  return false;
}

}  // namespace feeler::common
