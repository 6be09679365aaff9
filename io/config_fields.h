#pragma once
// The visitors of the config declarations (engine/config_fields.h): read a
// struct from a Config, write its resolved TOML, print its documentation.
#include <string>
#include <utility>
#include <vector>

#include "engine/config_fields.h"
#include "io/config.h"

namespace lockstep::io {

// Reads every declared key that is present (the struct keeps its default
// otherwise) and checks it, naming the file or the --set it came from.
class ConfigReader {
 public:
  explicit ConfigReader(Config& config) : config_(config) {}
  template <class T, class Check>
  void operator()(const std::string& key, T& field, const char* doc, const Check& check) {
    (*this)(key, field, doc);
    if (const std::string error = config::check(field, check); !error.empty())
      throw InputError(config_.where(key) + " " + error);
  }
  template <class T>
  void operator()(const std::string& key, T& field, const char*) {
    config_.get(key, field);
  }

 private:
  Config& config_;
};

// TOML text of one value, as a reader gives it back bit for bit (doubles in
// their shortest round-trip form).
std::string toml_value(double v);
std::string toml_value(uint64_t v);
std::string toml_value(int v);
std::string toml_value(bool v);
std::string toml_value(const std::string& v);
std::string toml_value(const std::vector<uint64_t>& v);
std::string toml_value(const std::vector<std::pair<int, int>>& v);

// The resolved config: every declared key with its value, top-level keys
// first, then one [table] per key prefix, in declaration order.
class ConfigWriter {
 public:
  template <class T, class Check>
  void operator()(const std::string& key, T& field, const char* doc, const Check&) {
    (*this)(key, field, doc);
  }
  template <class T>
  void operator()(const std::string& key, T& field, const char*) {
    entries_.emplace_back(key, toml_value(field));
  }
  void add(const std::string& key, const std::string& value_text) {
    entries_.emplace_back(key, value_text);
  }
  std::string text() const;

 private:
  std::vector<std::pair<std::string, std::string>> entries_;
};

// `--help-config`: every key with its default, its check and its line of doc.
class ConfigHelp {
 public:
  template <class T, class Check>
  void operator()(const std::string& key, T& field, const char* doc, const Check& check) {
    add(key, toml_value(field), doc, describe(check, std::is_integral_v<T>));
  }
  template <class T>
  void operator()(const std::string& key, T& field, const char* doc) {
    add(key, toml_value(field), doc, "");
  }
  std::string text() const;

 private:
  static std::string describe(const config::Range& r, bool integer) {
    return r.any() ? "" : r.describe(integer);
  }
  static std::string describe(const config::OneOf& c, bool) {
    return c.values.empty() ? "" : c.describe();
  }
  void add(const std::string& key, const std::string& value, const char* doc,
           const std::string& check);
  std::vector<std::vector<std::string>> rows_;
};

}  // namespace lockstep::io
