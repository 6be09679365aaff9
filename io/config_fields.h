#pragma once
// The visitors of the config declarations (engine/config_fields.h): read a
// config from a Config, write its resolved TOML, print its documentation.
#include <string>
#include <utility>
#include <vector>

#include "engine/config_fields.h"
#include "io/config.h"

namespace lockstep::io {

// Reads every declared key that is present (the config keeps its default
// otherwise) and checks it, naming the file or the --set it came from.
class ConfigReader final : public config::FieldVisitor {
 public:
  explicit ConfigReader(Config& config) : config_(config) {}
  using FieldVisitor::operator();
  void field(const std::string& key, double& v, const char*, const config::Range& r) override {
    read(key, v, r);
  }
  void field(const std::string& key, uint64_t& v, const char*, const config::Range& r) override {
    read(key, v, r);
  }
  void field(const std::string& key, int& v, const char*, const config::Range& r) override {
    read(key, v, r);
  }
  void field(const std::string& key, bool& v, const char*) override { config_.get(key, v); }
  void field(const std::string& key, std::string& v, const char*,
             const config::OneOf& choices) override {
    read(key, v, choices);
  }
  void field(const std::string& key, std::vector<uint64_t>& v, const char*) override {
    config_.get(key, v);
  }
  void field(const std::string& key, std::vector<double>& v, const char*) override {
    config_.get(key, v);
  }
  void field(const std::string& key, std::vector<std::pair<int, int>>& v, const char*) override {
    config_.get(key, v);
  }

 private:
  template <class T, class Check>
  void read(const std::string& key, T& value, const Check& check) {
    config_.get(key, value);
    if (const std::string error = config::check(value, check); !error.empty())
      throw InputError(config_.where(key) + " " + error);
  }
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
std::string toml_value(const std::vector<double>& v);
std::string toml_value(const std::vector<std::pair<int, int>>& v);

// The resolved config: every declared key with its value, top-level keys
// first, then one [table] per key prefix, in declaration order.
class ConfigWriter final : public config::FieldVisitor {
 public:
  using FieldVisitor::operator();
  void field(const std::string& k, double& v, const char*, const config::Range&) override {
    add(k, toml_value(v));
  }
  void field(const std::string& k, uint64_t& v, const char*, const config::Range&) override {
    add(k, toml_value(v));
  }
  void field(const std::string& k, int& v, const char*, const config::Range&) override {
    add(k, toml_value(v));
  }
  void field(const std::string& k, bool& v, const char*) override { add(k, toml_value(v)); }
  void field(const std::string& k, std::string& v, const char*, const config::OneOf&) override {
    add(k, toml_value(v));
  }
  void field(const std::string& k, std::vector<uint64_t>& v, const char*) override {
    add(k, toml_value(v));
  }
  void field(const std::string& k, std::vector<double>& v, const char*) override {
    add(k, toml_value(v));
  }
  void field(const std::string& k, std::vector<std::pair<int, int>>& v, const char*) override {
    add(k, toml_value(v));
  }
  void add(const std::string& key, const std::string& value_text) {
    entries_.emplace_back(key, value_text);
  }
  std::string text() const;

 private:
  std::vector<std::pair<std::string, std::string>> entries_;
};

// `--help-config`: every key with its default, its check and its line of doc.
class ConfigHelp final : public config::FieldVisitor {
 public:
  using FieldVisitor::operator();
  void field(const std::string& k, double& v, const char* doc, const config::Range& r) override {
    add(k, toml_value(v), doc, r.any() ? "" : r.describe(false));
  }
  void field(const std::string& k, uint64_t& v, const char* doc, const config::Range& r) override {
    add(k, toml_value(v), doc, r.any() ? "" : r.describe(true));
  }
  void field(const std::string& k, int& v, const char* doc, const config::Range& r) override {
    add(k, toml_value(v), doc, r.any() ? "" : r.describe(true));
  }
  void field(const std::string& k, bool& v, const char* doc) override {
    add(k, toml_value(v), doc, "");
  }
  void field(const std::string& k, std::string& v, const char* doc,
             const config::OneOf& c) override {
    add(k, toml_value(v), doc, c.values.empty() ? "" : c.describe());
  }
  void field(const std::string& k, std::vector<uint64_t>& v, const char* doc) override {
    add(k, toml_value(v), doc, "");
  }
  void field(const std::string& k, std::vector<double>& v, const char* doc) override {
    add(k, toml_value(v), doc, "");
  }
  void field(const std::string& k, std::vector<std::pair<int, int>>& v, const char* doc) override {
    add(k, toml_value(v), doc, "");
  }
  std::string text() const;

 private:
  void add(const std::string& key, const std::string& value, const char* doc,
           const std::string& check);
  std::vector<std::vector<std::string>> rows_;
};

}  // namespace lockstep::io
