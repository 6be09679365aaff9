#include "io/config.h"

#define TOML_EXCEPTIONS 1
#include <toml++/toml.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <sstream>

#include "engine/error.h"

namespace lockstep::io {

struct Config::Impl {
  toml::table table;
};

Config::Config(std::string source, std::unique_ptr<Impl> impl)
    : source_(std::move(source)), impl_(std::move(impl)) {}
Config::~Config() = default;
Config::Config(Config&&) noexcept = default;

namespace {

// The node at a dotted path, creating the parent tables for a write.
toml::table& parent_of(toml::table& root, const std::string& key, std::string& leaf, bool create,
                       const std::string& source) {
  toml::table* table = &root;
  size_t start = 0;
  while (true) {
    const size_t dot = key.find('.', start);
    if (dot == std::string::npos) break;
    const std::string part = key.substr(start, dot - start);
    toml::node* next = table->get(part);
    if (!next) {
      if (!create) throw InputError(source + ": unknown key '" + key + "'");
      table->insert(part, toml::table{});
      next = table->get(part);
    }
    if (!next->is_table())
      throw InputError(source + ": key '" + key.substr(0, dot) + "' is not a table");
    table = next->as_table();
    start = dot + 1;
  }
  leaf = key.substr(start);
  return *table;
}

const toml::node* find(const toml::table& root, const std::string& key) {
  const toml::table* table = &root;
  size_t start = 0;
  while (true) {
    const size_t dot = key.find('.', start);
    const std::string part =
        key.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    const toml::node* node = table->get(part);
    if (!node || dot == std::string::npos) return node;
    if (!node->is_table()) return nullptr;
    table = node->as_table();
    start = dot + 1;
  }
}

void collect_keys(const toml::table& table, const std::string& prefix,
                  std::vector<std::string>& out, const std::string& source) {
  for (const auto& [k, v] : table) {
    // An empty name ("".ppo) would read as another key ("ppo") and be ignored.
    if (k.str().empty())
      throw InputError(source + ": an empty key name" +
                       (prefix.empty() ? std::string() : " in table '" + prefix + "'"));
    const std::string key =
        prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (v.is_table())
      collect_keys(*v.as_table(), key, out, source);
    else
      out.push_back(key);
  }
}

}  // namespace

namespace {

// Shown in errors: control characters as '?', at most 80 characters.
std::string shown(const std::string& text) {
  std::string out;
  for (unsigned char c : text.substr(0, 80)) out += c < 0x20 || c == 0x7f ? '?' : char(c);
  return text.size() > 80 ? out + "..." : out;
}

void apply_overrides(toml::table& table, const std::vector<std::string>& overrides,
                     std::set<std::string>& overridden) {
  for (const std::string& assignment : overrides) {
    const size_t eq = assignment.find('=');
    if (eq == std::string::npos || eq == 0)
      throw InputError("--set " + shown(assignment) + ": expected key=value");
    const std::string key = assignment.substr(0, eq), text = assignment.substr(eq + 1);
    if (key.find_first_of("\n\r") != std::string::npos ||
        text.find_first_of("\n\r") != std::string::npos)
      throw InputError("--set " + shown(assignment) + ": one key=value, on one line");
    if (key.front() == '.' || key.back() == '.' || key.find("..") != std::string::npos)
      throw InputError("--set " + shown(assignment) + ": a dotted key has an empty part");
    if (text.find_first_not_of(" \t") == std::string::npos)
      throw InputError("--set " + shown(key) + "=: no value after '='");
    toml::table parsed;
    try {
      parsed = toml::parse("v = " + text);
    } catch (const toml::parse_error&) {
      parsed = toml::table{{"v", text}};  // a bare word: a string
    }
    if (parsed.size() != 1 || !parsed.get("v"))
      throw InputError("--set " + shown(assignment) + ": the value must be one TOML value");
    overridden.insert(key);
    std::string leaf;
    toml::table& parent = parent_of(table, key, leaf, true, "--set");
    parent.insert_or_assign(leaf, *parsed.get("v"));
  }
}

std::string syntax_error(const std::string& source, const toml::parse_error& e) {
  const auto& where = e.source().begin;
  return source + ":" + std::to_string(where.line) + ":" + std::to_string(where.column) +
         ": TOML syntax error: " + std::string(e.description());
}

}  // namespace

Config Config::load(const std::string& path, const std::vector<std::string>& overrides) {
  auto impl = std::make_unique<Impl>();
  try {
    impl->table = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    if (e.description().find("File could not be opened") != std::string_view::npos)
      throw InputError(path + ": cannot open file");
    throw InputError(syntax_error(path, e));
  }
  std::set<std::string> overridden;
  apply_overrides(impl->table, overrides, overridden);
  Config config(path, std::move(impl));
  config.overridden_ = std::move(overridden);
  return config;
}

Config Config::parse(const std::string& text, const std::string& source,
                     const std::vector<std::string>& overrides) {
  auto impl = std::make_unique<Impl>();
  try {
    impl->table = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    throw InputError(syntax_error(source, e));
  }
  std::set<std::string> overridden;
  apply_overrides(impl->table, overrides, overridden);
  Config config(source, std::move(impl));
  config.overridden_ = std::move(overridden);
  return config;
}

// Errors about a key name where its value came from: a --set, or the file.
std::string Config::where(const std::string& key) const {
  return overridden_.count(key) ? "--set " + key : source_ + ": key '" + key + "'";
}

const void* Config::lookup(const std::string& key) {
  read_.insert(key);
  return find(impl_->table, key);
}

namespace {
std::string number_text(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", v);
  return text;
}

std::string type_name(const toml::node& node) {
  return std::string(toml::impl::node_type_friendly_names[static_cast<int>(node.type())]);
}
}  // namespace

void Config::get(const std::string& key, double& value) {
  const auto* node = static_cast<const toml::node*>(lookup(key));
  if (!node) return;
  if (!node->is_number())
    throw InputError(where(key) + " must be a number, got " + type_name(*node));
  // An integer converts to the nearest double (toml++'s value<double>() gives
  // nothing for one a double cannot hold exactly).
  const double v = node->is_integer() ? static_cast<double>(node->as_integer()->get())
                                      : node->as_floating_point()->get();
  // Every number ends up in float32 or float64 arithmetic: inf, nan and
  // values float32 cannot hold are refused here, once for every key.
  if (!std::isfinite(v) || std::fabs(v) > std::numeric_limits<float>::max())
    throw InputError(where(key) + " must be a finite number within float32's range, got " +
                     number_text(v));
  value = v;
}

void Config::get(const std::string& key, bool& value) {
  const auto* node = static_cast<const toml::node*>(lookup(key));
  if (!node) return;
  if (!node->is_boolean())
    throw InputError(where(key) + " must be true or false, got " + type_name(*node));
  value = node->as_boolean()->get();
}

void Config::get(const std::string& key, std::string& value) {
  const auto* node = static_cast<const toml::node*>(lookup(key));
  if (!node) return;
  if (!node->is_string())
    throw InputError(where(key) + " must be a string, got " + type_name(*node));
  value = node->as_string()->get();
}

void Config::get(const std::string& key, int& value) {
  const auto* node = static_cast<const toml::node*>(lookup(key));
  if (!node) return;
  if (!node->is_integer())
    throw InputError(where(key) + " must be an integer, got " + type_name(*node));
  const int64_t v = node->as_integer()->get();
  if (v < std::numeric_limits<int>::min() || v > std::numeric_limits<int>::max())
    throw InputError(where(key) + " is out of range, got " + std::to_string(v));
  value = static_cast<int>(v);
}

void Config::get(const std::string& key, uint64_t& value) {
  const auto* node = static_cast<const toml::node*>(lookup(key));
  if (!node) return;
  if (!node->is_integer()) throw InputError(where(key) + " must be an integer");
  const int64_t v = node->as_integer()->get();
  if (v < 0) throw InputError(where(key) + " must not be negative, got " + std::to_string(v));
  value = static_cast<uint64_t>(v);
}

void Config::get(const std::string& key, std::vector<uint64_t>& value) {
  const auto* node = static_cast<const toml::node*>(lookup(key));
  if (!node) return;
  const std::string error = where(key) + " must be an array of integers >= 0";
  if (!node->is_array()) throw InputError(error);
  value.clear();
  for (const toml::node& item : *node->as_array()) {
    if (!item.is_integer() || item.as_integer()->get() < 0) throw InputError(error);
    value.push_back(static_cast<uint64_t>(item.as_integer()->get()));
  }
}

void Config::get(const std::string& key, std::vector<double>& value) {
  const auto* node = static_cast<const toml::node*>(lookup(key));
  if (!node) return;
  const std::string error = where(key) + " must be an array of finite numbers";
  if (!node->is_array()) throw InputError(error);
  value.clear();
  for (const toml::node& item : *node->as_array()) {
    const std::optional<double> v = item.value<double>();  // integers too
    if (!v || !std::isfinite(*v)) throw InputError(error);
    value.push_back(*v);
  }
}

void Config::get(const std::string& key, std::vector<std::pair<int, int>>& value) {
  const auto* node = static_cast<const toml::node*>(lookup(key));
  if (!node) return;
  const std::string error = where(key) + " must be an array of [x, y] integer pairs";
  if (!node->is_array()) throw InputError(error);
  value.clear();
  auto coordinate = [&](const toml::node& n) {
    if (!n.is_integer()) throw InputError(error);
    const int64_t v = n.as_integer()->get();
    if (v < -1000000 || v > 1000000) throw InputError(error + " (each within +-1e6)");
    return static_cast<int>(v);
  };
  for (const toml::node& item : *node->as_array()) {
    const toml::array* pair = item.as_array();
    if (!pair || pair->size() != 2) throw InputError(error);
    value.emplace_back(coordinate((*pair)[0]), coordinate((*pair)[1]));
  }
}

void Config::require(const std::string& key) const {
  if (!find(impl_->table, key)) throw InputError(source_ + ": key '" + key + "' is required");
}

void Config::finish() const {
  std::vector<std::string> keys;
  collect_keys(impl_->table, "", keys, source_);
  for (const std::string& key : keys)
    if (!read_.count(key)) throw InputError(source_ + ": unknown key '" + key + "'");
}

std::string Config::resolved() const {
  std::ostringstream out;
  out << impl_->table << "\n";
  return out.str();
}

}  // namespace lockstep::io
