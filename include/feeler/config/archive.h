// Field visitors for configuration structs.
//
// Every configuration struct declares its fields once, in
//
//   template <typename Archive>
//   void Serialize(Archive* a) {
//     a->Visit("length_m", &length_m, Positive());
//   }
//
// and every archive walks that one list: the YAML reader (src/config), the YAML
// writer, and the ValidateArchive below that implements IsValid(). The file format
// and the struct therefore cannot drift apart, and a range error always names the
// key as it is spelled in the file.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <initializer_list>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace feeler::config {

// A constraint on a numeric field. Check() returns an empty string when `value`
// is acceptable, otherwise the reason ("must be > 0").
struct Constraint {
  enum class Kind { kAny, kPositive, kNonNegative, kRange, kOneOf };
  Kind kind = Kind::kAny;
  double lo = 0.0;
  double hi = 0.0;
  std::vector<std::string> choices;  // kOneOf only, for string fields

  std::string Check(double value) const {
    if (!std::isfinite(value)) return "must be a finite number";
    switch (kind) {
      case Kind::kPositive:
        if (!(value > 0.0)) return "must be > 0";
        break;
      case Kind::kNonNegative:
        if (!(value >= 0.0)) return "must be >= 0";
        break;
      case Kind::kRange:
        if (!(value >= lo && value <= hi)) {
          std::ostringstream s;
          s << "must be in [" << lo << ", " << hi << "]";
          return s.str();
        }
        break;
      default:
        break;
    }
    return {};
  }
  std::string Check(const std::string& value) const {
    if (kind != Kind::kOneOf) return {};
    for (const auto& c : choices)
      if (c == value) return {};
    std::string s = "must be one of";
    for (size_t i = 0; i < choices.size(); ++i) s += (i ? ", " : " ") + choices[i];
    return s;
  }
};

inline Constraint Any() { return Constraint{}; }
inline Constraint Positive() { return Constraint{Constraint::Kind::kPositive, 0, 0, {}}; }
inline Constraint NonNegative() {
  return Constraint{Constraint::Kind::kNonNegative, 0, 0, {}};
}
inline Constraint InRange(double lo, double hi) {
  return {Constraint::Kind::kRange, lo, hi, {}};
}
inline Constraint OneOf(std::initializer_list<const char*> choices) {
  Constraint c{Constraint::Kind::kOneOf, 0, 0, {}};
  for (const char* s : choices) c.choices.emplace_back(s);
  return c;
}

// A list of rows of numbers (waypoints, breakpoints): `[[x, y], [x, y]]`.
using Rows = std::vector<std::vector<double>>;

// Detects nested structs: anything with a Serialize(Archive*) member.
template <typename T, typename A, typename = void>
struct IsSerializable : std::false_type {};
template <typename T, typename A>
struct IsSerializable<
    T, A, std::void_t<decltype(std::declval<T&>().Serialize(std::declval<A*>()))>>
    : std::true_type {};

// Walks a struct and records the first field that violates its constraint, as
// "prefix.key: reason, got value".
class ValidateArchive {
 public:
  explicit ValidateArchive(std::string prefix = {}) : prefix_(std::move(prefix)) {}

  template <typename T>
  void Visit(const char* key, T* value, const Constraint& c = Any()) {
    if (!error_.empty()) return;
    if constexpr (IsSerializable<T, ValidateArchive>::value) {
      ValidateArchive sub(Join(key));
      value->Serialize(&sub);
      if (!sub.error_.empty()) error_ = sub.error_;
    } else if constexpr (std::is_same_v<T, bool>) {
      (void)c;
    } else if constexpr (std::is_same_v<T, std::string>) {
      std::string why = c.Check(*value);
      if (!why.empty()) error_ = Join(key) + ": " + why + ", got '" + *value + "'";
    } else if constexpr (std::is_arithmetic_v<T>) {
      Report(key, c.Check(static_cast<double>(*value)), static_cast<double>(*value));
    } else if constexpr (std::is_same_v<T, std::vector<double>>) {
      for (size_t i = 0; i < value->size() && error_.empty(); ++i)
        Report(key, c.Check((*value)[i]), (*value)[i], static_cast<int>(i));
    } else if constexpr (std::is_same_v<T, Rows>) {
      for (size_t i = 0; i < value->size() && error_.empty(); ++i)
        for (size_t j = 0; j < (*value)[i].size() && error_.empty(); ++j)
          Report(key, c.Check((*value)[i][j]), (*value)[i][j], static_cast<int>(i));
    } else {
      // Eigen fixed-size matrices and vectors.
      for (Eigen::Index i = 0; i < value->size() && error_.empty(); ++i)
        Report(key, c.Check(value->data()[i]), value->data()[i], static_cast<int>(i));
    }
  }

  // A cross-field rule, checked by a struct's Serialize after its fields.
  void Require(bool ok, const char* key, const std::string& why) {
    if (error_.empty() && !ok) error_ = Join(key) + ": " + why;
  }

  const std::string& error() const { return error_; }

 private:
  std::string Join(const char* key) const {
    return prefix_.empty() ? std::string(key) : prefix_ + "." + key;
  }
  void Report(const char* key, const std::string& why, double v, int index = -1) {
    if (why.empty()) return;
    std::ostringstream s;
    s << Join(key);
    if (index >= 0) s << "[" << index << "]";
    s << ": " << why << ", got " << v;
    error_ = s.str();
  }

  std::string prefix_;
  std::string error_;
};

// Archives other than ValidateArchive ignore Require().
template <typename Archive>
void RequireIfValidating(Archive* a, bool ok, const char* key, const std::string& why) {
  if constexpr (std::is_same_v<Archive, ValidateArchive>) a->Require(ok, key, why);
}

// IsValid() for any serializable struct.
template <typename T>
bool ValidateStruct(const T& value, std::string* error, const std::string& prefix = {}) {
  ValidateArchive a(prefix);
  const_cast<T&>(value).Serialize(&a);  // ValidateArchive only reads.
  if (error) *error = a.error();
  return a.error().empty();
}

}  // namespace feeler::config
