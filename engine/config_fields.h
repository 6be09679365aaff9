#pragma once
// Config keys are declared once, next to their struct, by a function
//
//   template <class Visitor> void visit_fields(Visitor& v, PpoConfig& c) {
//     v("ppo.lr", c.optim.lr, "Adam's step size", config::positive);
//     ...
//   }
//
// that names every key with its field, a line of documentation and its check.
// The default is what the struct holds before it is read. The same
// declaration reads a TOML file (io::ConfigReader), writes the resolved config
// with every default spelled out (io::ConfigWriter), prints `lockstep train
// --help-config ALGO` (io::ConfigHelp) and range-checks a config built in code
// (RangeCheck, below), so a key is spelled in one place only.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <initializer_list>
#include <limits>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "engine/error.h"

namespace lockstep::config {

// The values a numeric key may take: [lo, hi], either end open or unbounded.
struct Range {
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  bool lo_open = false, hi_open = false;

  bool contains(double v) const {
    return (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
  }
  bool any() const { return std::isinf(lo) && std::isinf(hi); }
  // "must be > 0", "must be at least 1", "must be in [0, 1)".
  std::string describe(bool integer) const {
    auto text = [](double v) {
      std::string s = std::to_string(v);
      s.erase(s.find_last_not_of('0') + 1);
      if (!s.empty() && s.back() == '.') s.pop_back();
      return s;
    };
    if (std::isinf(hi)) {
      if (lo_open) return "must be > " + text(lo);
      return integer ? "must be at least " + text(lo) : "must be >= " + text(lo);
    }
    if (std::isinf(lo)) return hi_open ? "must be < " + text(hi) : "must be at most " + text(hi);
    return "must be in " + std::string(lo_open ? "(" : "[") + text(lo) + ", " + text(hi) +
           (hi_open ? ")" : "]");
  }
};

inline constexpr Range kAny{};
inline constexpr Range positive{0, std::numeric_limits<double>::infinity(), true, false};
inline constexpr Range non_negative{0, std::numeric_limits<double>::infinity()};
inline constexpr Range unit_interval{0, 1};           // [0, 1]
inline constexpr Range fraction{0, 1, false, true};   // [0, 1)
inline constexpr Range step_size{0, 1, true, false};  // (0, 1]
inline constexpr Range at_least(double lo) {
  return {lo, std::numeric_limits<double>::infinity()};
}
inline constexpr Range between(double lo, double hi) {
  return {lo, hi};
}

// The values a string key may take (empty: any string).
struct OneOf {
  std::vector<std::string> values;
  OneOf() = default;
  OneOf(std::initializer_list<const char*> list) : values(list.begin(), list.end()) {}
  bool contains(const std::string& v) const {
    if (values.empty()) return true;
    for (const auto& x : values)
      if (x == v) return true;
    return false;
  }
  std::string describe() const {
    std::string s;
    for (size_t k = 0; k < values.size(); ++k)
      s += (k ? k + 1 == values.size() ? " or " : ", " : "") + ("\"" + values[k] + "\"");
    return "must be " + s;
  }
};

// The check of one value, or an empty string when it passes.
template <class T>
std::string check(const T& value, const Range& range) {
  if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
    if (range.contains(static_cast<double>(value))) return {};
    std::string shown = std::to_string(value);
    if constexpr (std::is_floating_point_v<T>) {
      char text[32];
      std::snprintf(text, sizeof text, "%g", static_cast<double>(value));
      shown = text;
    }
    return range.describe(std::is_integral_v<T>) + ", got " + shown;
  } else {
    return {};
  }
}
inline std::string check(const std::string& value, const OneOf& choices) {
  return choices.contains(value) ? std::string() : choices.describe() + ", got \"" + value + "\"";
}

// A visitor of every field type a config has, for code that meets configs
// through the algorithm registry (type-erased: the reader, the writer and the
// help printer of io/ implement it). visit_fields() calls it as v(key, field,
// doc[, check]).
class FieldVisitor {
 public:
  virtual ~FieldVisitor() = default;
  virtual void field(const std::string& key, double& value, const char* doc, const Range& r) = 0;
  virtual void field(const std::string& key, uint64_t& value, const char* doc, const Range& r) = 0;
  virtual void field(const std::string& key, int& value, const char* doc, const Range& r) = 0;
  virtual void field(const std::string& key, bool& value, const char* doc) = 0;
  virtual void field(const std::string& key, std::string& value, const char* doc,
                     const OneOf& choices) = 0;
  virtual void field(const std::string& key, std::vector<uint64_t>& value, const char* doc) = 0;
  virtual void field(const std::string& key, std::vector<double>& value, const char* doc) = 0;
  virtual void field(const std::string& key, std::vector<std::pair<int, int>>& value,
                     const char* doc) = 0;

  template <class T, class Check>
  void operator()(const std::string& key, T& value, const char* doc, const Check& check) {
    field(key, value, doc, check);
  }
  template <class T>
  void operator()(const std::string& key, T& value, const char* doc) {
    if constexpr (std::is_same_v<T, std::string>)
      field(key, value, doc, OneOf{});
    else if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>)
      field(key, value, doc, kAny);
    else
      field(key, value, doc);
  }
};

// Applies every declared check to a config built in code (the reader applies
// them as it reads, naming the file or --set).
struct RangeCheck {
  template <class T, class Check>
  void operator()(const std::string& key, T& field, const char*, const Check& c) {
    if (const std::string error = check(field, c); !error.empty())
      throw InputError("key '" + key + "' " + error);
  }
  template <class T>
  void operator()(const std::string&, T&, const char*) {}
};

}  // namespace lockstep::config
