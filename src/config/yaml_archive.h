// Private to the library: yaml-cpp archives for any struct with Serialize().
// Other modules (sim scenarios) include this from src/ to load their own structs
// with the same strictness.
#pragma once

#include <yaml-cpp/yaml.h>

#include <map>
#include <set>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

#include "feeler/config/archive.h"

namespace feeler::config {

// Reads fields from a YAML map. Records the first error as
// "source:line: dotted.key: reason"; keys in the map that no Visit() asked for
// are reported by Finish().
class YamlReadArchive {
 public:
  YamlReadArchive(const YAML::Node& node, std::string source, std::string prefix = {})
      : node_(node), source_(std::move(source)), prefix_(std::move(prefix)) {}

  template <typename T>
  void Visit(const char* key, T* value, const Constraint& c = Any()) {
    if (!error_.empty()) return;
    visited_.insert(key);
    if (!node_.IsMap()) return;
    const YAML::Node child = node_[key];
    if (!child) return;  // Absent: keep the default.
    const std::string path = Join(key);
    if constexpr (IsSerializable<T, YamlReadArchive>::value) {
      if (!child.IsMap()) {
        Fail(child, path, "expected a map of keys");
        return;
      }
      YamlReadArchive sub(child, source_, path);
      value->Serialize(&sub);
      sub.Finish();
      if (!sub.error_.empty()) error_ = sub.error_;
    } else {
      ReadValue(child, path, value);
    }
    if (error_.empty()) CheckRange(child, path, *value, c);
  }

  template <typename... Args>
  void Require(Args&&...) {}

  // Reports a key that appears twice in the map (yaml-cpp keeps the first one
  // silently), then the first key that no field matched.
  void Finish() {
    if (!error_.empty() || !node_.IsMap()) return;
    std::map<std::string, int> line_of;
    for (const auto& kv : node_) {
      const std::string k = kv.first.as<std::string>("");
      const auto [it, inserted] = line_of.emplace(k, kv.first.Mark().line + 1);
      if (!inserted) {
        Fail(kv.first, Join(k.c_str()),
             "duplicate key (first on line " + std::to_string(it->second) + ")");
        return;
      }
    }
    for (const auto& kv : node_) {
      const std::string k = kv.first.as<std::string>("");
      if (!visited_.count(k)) {
        Fail(kv.first, Join(k.c_str()), "unknown key");
        return;
      }
    }
  }

  const std::string& error() const { return error_; }

 private:
  std::string Join(const char* key) const {
    return prefix_.empty() ? std::string(key) : prefix_ + "." + key;
  }
  void Fail(const YAML::Node& n, const std::string& path, const std::string& why) {
    std::ostringstream s;
    s << source_;
    // Overrides are one line: a line number would only confuse.
    if (n.Mark().line >= 0 && source_.rfind("--set ", 0) != 0)
      s << ":" << n.Mark().line + 1;
    s << ": " << path << ": " << why;
    error_ = s.str();
  }
  static std::string Text(const YAML::Node& n) {
    if (n.IsScalar()) return "'" + n.Scalar() + "'";
    if (n.IsSequence()) return "a list";
    if (n.IsMap()) return "a map";
    return "nothing";
  }

  void ReadValue(const YAML::Node& n, const std::string& path, bool* v) {
    if (!n.IsScalar() || !YAML::convert<bool>::decode(n, *v))
      Fail(n, path, "expected true or false, got " + Text(n));
  }
  void ReadValue(const YAML::Node& n, const std::string& path, std::string* v) {
    if (!n.IsScalar()) return Fail(n, path, "expected a string, got " + Text(n));
    *v = n.Scalar();
  }
  template <typename T>
  std::enable_if_t<std::is_arithmetic_v<T>> ReadValue(const YAML::Node& n,
                                                      const std::string& path, T* v) {
    const char* want = std::is_integral_v<T> ? "an integer" : "a number";
    if (!n.IsScalar())
      return Fail(n, path, std::string("expected ") + want + ", got " + Text(n));
    T tmp{};
    if (!YAML::convert<T>::decode(n, tmp))
      return Fail(n, path, std::string("expected ") + want + ", got " + Text(n));
    *v = tmp;
  }
  void ReadValue(const YAML::Node& n, const std::string& path, std::vector<double>* v) {
    if (!n.IsSequence())
      return Fail(n, path, "expected a list of numbers, got " + Text(n));
    std::vector<double> out;
    for (size_t i = 0; i < n.size(); ++i) {
      double x;
      if (!n[i].IsScalar() || !YAML::convert<double>::decode(n[i], x))
        return Fail(n[i], path + "[" + std::to_string(i) + "]",
                    "expected a number, got " + Text(n[i]));
      out.push_back(x);
    }
    *v = std::move(out);
  }
  void ReadValue(const YAML::Node& n, const std::string& path, Rows* v) {
    if (!n.IsSequence()) return Fail(n, path, "expected a list of rows, got " + Text(n));
    Rows out;
    for (size_t i = 0; i < n.size(); ++i) {
      std::vector<double> row;
      ReadValue(n[i], path + "[" + std::to_string(i) + "]", &row);
      if (!error_.empty()) return;
      out.push_back(std::move(row));
    }
    *v = std::move(out);
  }
  // Eigen fixed-size matrix: a flat list (row-major) or a list of rows.
  template <typename Derived>
  void ReadValue(const YAML::Node& n, const std::string& path,
                 Eigen::PlainObjectBase<Derived>* m) {
    const Eigen::Index rows = m->rows(), cols = m->cols();
    std::vector<double> flat;
    if (!n.IsSequence())
      return Fail(n, path, "expected a list of numbers, got " + Text(n));
    const bool nested = n.size() > 0 && n[0].IsSequence();
    for (size_t i = 0; i < n.size(); ++i) {
      if (nested) {
        if (!n[i].IsSequence() || static_cast<Eigen::Index>(n[i].size()) != cols)
          return Fail(n[i], path + "[" + std::to_string(i) + "]",
                      "expected a row of " + std::to_string(cols) + " numbers");
        for (size_t j = 0; j < n[i].size(); ++j) {
          double x;
          if (!YAML::convert<double>::decode(n[i][j], x))
            return Fail(n[i][j], path, "expected a number, got " + Text(n[i][j]));
          flat.push_back(x);
        }
      } else {
        double x;
        if (!n[i].IsScalar() || !YAML::convert<double>::decode(n[i], x))
          return Fail(n[i], path + "[" + std::to_string(i) + "]",
                      "expected a number, got " + Text(n[i]));
        flat.push_back(x);
      }
    }
    if (static_cast<Eigen::Index>(flat.size()) != rows * cols) {
      std::ostringstream s;
      s << "expected " << rows * cols << " numbers (" << rows << "x" << cols << "), got "
        << flat.size();
      return Fail(n, path, s.str());
    }
    for (Eigen::Index r = 0; r < rows; ++r)
      for (Eigen::Index c = 0; c < cols; ++c) (*m)(r, c) = flat[r * cols + c];
  }

  template <typename T>
  void CheckRange(const YAML::Node& n, const std::string& path, const T& v,
                  const Constraint& c) {
    if constexpr (std::is_same_v<T, std::string>) {
      std::string why = c.Check(v);
      if (!why.empty()) Fail(n, path, why + ", got '" + v + "'");
    } else if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
      std::string why = c.Check(static_cast<double>(v));
      if (!why.empty()) {
        std::ostringstream s;
        s << why << ", got " << v;
        Fail(n, path, s.str());
      }
    } else if constexpr (std::is_same_v<T, std::vector<double>>) {
      for (size_t i = 0; i < v.size(); ++i) {
        std::string why = c.Check(v[i]);
        if (!why.empty()) {
          std::ostringstream s;
          s << why << ", got " << v[i];
          return Fail(n, path + "[" + std::to_string(i) + "]", s.str());
        }
      }
    } else if constexpr (std::is_base_of_v<Eigen::EigenBase<T>, T>) {
      for (Eigen::Index i = 0; i < v.size(); ++i) {
        std::string why = c.Check(v.data()[i]);
        if (!why.empty()) {
          std::ostringstream s;
          s << why << ", got " << v.data()[i];
          return Fail(n, path + "[" + std::to_string(i) + "]", s.str());
        }
      }
    }
  }

  YAML::Node node_;
  std::string source_;
  std::string prefix_;
  std::set<std::string> visited_;
  std::string error_;
};

// Writes fields into a YAML emitter, in declaration order.
class YamlWriteArchive {
 public:
  explicit YamlWriteArchive(YAML::Emitter* out) : out_(out) {}

  template <typename T>
  void Visit(const char* key, T* value, const Constraint& = Any()) {
    *out_ << YAML::Key << key << YAML::Value;
    if constexpr (IsSerializable<T, YamlWriteArchive>::value) {
      *out_ << YAML::BeginMap;
      value->Serialize(this);
      *out_ << YAML::EndMap;
    } else if constexpr (std::is_arithmetic_v<T> || std::is_same_v<T, std::string>) {
      *out_ << *value;
    } else if constexpr (std::is_same_v<T, std::vector<double>>) {
      *out_ << YAML::Flow << *value;
    } else if constexpr (std::is_same_v<T, Rows>) {
      *out_ << YAML::BeginSeq;
      for (const auto& row : *value) *out_ << YAML::Flow << row;
      *out_ << YAML::EndSeq;
    } else {
      if (value->cols() == 1 || value->rows() == 1) {
        *out_ << YAML::Flow << YAML::BeginSeq;
        for (Eigen::Index i = 0; i < value->size(); ++i) *out_ << value->data()[i];
        *out_ << YAML::EndSeq;
      } else {
        *out_ << YAML::BeginSeq;
        for (Eigen::Index r = 0; r < value->rows(); ++r) {
          *out_ << YAML::Flow << YAML::BeginSeq;
          for (Eigen::Index c = 0; c < value->cols(); ++c) *out_ << (*value)(r, c);
          *out_ << YAML::EndSeq;
        }
        *out_ << YAML::EndSeq;
      }
    }
  }
  template <typename... Args>
  void Require(Args&&...) {}

 private:
  YAML::Emitter* out_;
};

// Reads `node` (a map) into `*value`: fields, then unknown keys, then IsValid-style
// range rules. Returns false with `*error` set.
template <typename T>
bool ReadStruct(const YAML::Node& node, const std::string& source, T* value,
                std::string* error, const std::string& prefix = {}) {
  if (!node.IsMap()) {
    *error = source + ": expected a map of keys at the top level";
    return false;
  }
  YamlReadArchive a(node, source, prefix);
  value->Serialize(&a);
  a.Finish();
  if (!a.error().empty()) {
    *error = a.error();
    return false;
  }
  std::string why;
  if (!ValidateStruct(*value, &why, prefix)) {
    *error = source + ": " + why;
    return false;
  }
  return true;
}

template <typename T>
std::string WriteStruct(const T& value) {
  YAML::Emitter out;
  out.SetDoublePrecision(10);
  out << YAML::BeginMap;
  YamlWriteArchive a(&out);
  const_cast<T&>(value).Serialize(&a);
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

}  // namespace feeler::config
