#include "io/config.h"

#define TOML_EXCEPTIONS 1
#include <toml++/toml.h>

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
                  std::vector<std::string>& out) {
  for (const auto& [k, v] : table) {
    const std::string key =
        prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (v.is_table())
      collect_keys(*v.as_table(), key, out);
    else
      out.push_back(key);
  }
}

}  // namespace

namespace {

void apply_overrides(toml::table& table, const std::vector<std::string>& overrides) {
  for (const std::string& assignment : overrides) {
    const size_t eq = assignment.find('=');
    if (eq == std::string::npos || eq == 0)
      throw InputError("--set " + assignment + ": expected key=value");
    const std::string key = assignment.substr(0, eq), text = assignment.substr(eq + 1);
    toml::table parsed;
    try {
      parsed = toml::parse("v = " + text);
    } catch (const toml::parse_error&) {
      parsed = toml::table{{"v", text}};  // a bare word: a string
    }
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
  apply_overrides(impl->table, overrides);
  return Config(path, std::move(impl));
}

Config Config::parse(const std::string& text, const std::string& source,
                     const std::vector<std::string>& overrides) {
  auto impl = std::make_unique<Impl>();
  try {
    impl->table = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    throw InputError(syntax_error(source, e));
  }
  apply_overrides(impl->table, overrides);
  return Config(source, std::move(impl));
}

#define LOCKSTEP_CONFIG_GET(Type, Check, Convert, Name)                                       \
  void Config::get(const std::string& key, Type& value) {                                     \
    read_.insert(key);                                                                        \
    const toml::node* node = find(impl_->table, key);                                         \
    if (!node) return;                                                                        \
    if (!(Check))                                                                             \
      throw InputError(                                                                       \
          source_ + ": key '" + key + "' must be " + Name + ", got " +                        \
          std::string(toml::impl::node_type_friendly_names[static_cast<int>(node->type())])); \
    value = Convert;                                                                          \
  }

LOCKSTEP_CONFIG_GET(double, node->is_number(), node->value<double>().value(), "a number")
LOCKSTEP_CONFIG_GET(bool, node->is_boolean(), node->as_boolean()->get(), "true or false")
LOCKSTEP_CONFIG_GET(std::string, node->is_string(), node->as_string()->get(), "a string")
LOCKSTEP_CONFIG_GET(int, node->is_integer(), static_cast<int>(node->as_integer()->get()),
                    "an integer")

void Config::get(const std::string& key, uint64_t& value) {
  read_.insert(key);
  const toml::node* node = find(impl_->table, key);
  if (!node) return;
  if (!node->is_integer()) throw InputError(source_ + ": key '" + key + "' must be an integer");
  const int64_t v = node->as_integer()->get();
  if (v < 0)
    throw InputError(source_ + ": key '" + key + "' must not be negative, got " +
                     std::to_string(v));
  value = static_cast<uint64_t>(v);
}

void Config::get(const std::string& key, std::vector<uint64_t>& value) {
  read_.insert(key);
  const toml::node* node = find(impl_->table, key);
  if (!node) return;
  const std::string error = source_ + ": key '" + key + "' must be an array of integers >= 0";
  if (!node->is_array()) throw InputError(error);
  value.clear();
  for (const toml::node& item : *node->as_array()) {
    if (!item.is_integer() || item.as_integer()->get() < 0) throw InputError(error);
    value.push_back(static_cast<uint64_t>(item.as_integer()->get()));
  }
}

void Config::get(const std::string& key, std::vector<std::pair<int, int>>& value) {
  read_.insert(key);
  const toml::node* node = find(impl_->table, key);
  if (!node) return;
  const std::string error =
      source_ + ": key '" + key + "' must be an array of [x, y] integer pairs";
  if (!node->is_array()) throw InputError(error);
  value.clear();
  for (const toml::node& item : *node->as_array()) {
    const toml::array* pair = item.as_array();
    if (!pair || pair->size() != 2 || !(*pair)[0].is_integer() || !(*pair)[1].is_integer())
      throw InputError(error);
    value.emplace_back(static_cast<int>((*pair)[0].as_integer()->get()),
                       static_cast<int>((*pair)[1].as_integer()->get()));
  }
}

void Config::finish() const {
  std::vector<std::string> keys;
  collect_keys(impl_->table, "", keys);
  for (const std::string& key : keys)
    if (!read_.count(key)) throw InputError(source_ + ": unknown key '" + key + "'");
}

std::string Config::resolved() const {
  std::ostringstream out;
  out << impl_->table << "\n";
  return out.str();
}

}  // namespace lockstep::io
