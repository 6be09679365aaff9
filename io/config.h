#pragma once
// The one config loader: TOML (toml++) plus `--set key=value` overrides, read
// into plain structs by name. Every key must be read: an unknown key, a value
// of the wrong type or a syntax error is an InputError naming the file and key.
#include <cstdint>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace lockstep::io {

class Config {
 public:
  // Parses the file, then applies each "dotted.key=value" (value in TOML
  // syntax; a bare word is taken as a string).
  static Config load(const std::string& path, const std::vector<std::string>& overrides);
  // The same from TOML text (a run file's stored config); `source` names it in errors.
  static Config parse(const std::string& text, const std::string& source,
                      const std::vector<std::string>& overrides = {});
  ~Config();
  Config(Config&&) noexcept;

  // Reads an optional key into `value` (left unchanged when absent).
  void get(const std::string& key, double& value);
  void get(const std::string& key, uint64_t& value);  // also size_t (the same type here)
  void get(const std::string& key, int& value);
  void get(const std::string& key, bool& value);
  void get(const std::string& key, std::string& value);
  // An array of non-negative integers (layer sizes).
  void get(const std::string& key, std::vector<uint64_t>& value);
  void get(const std::string& key, std::vector<double>& value);
  // An array of [x, y] integer pairs.
  void get(const std::string& key, std::vector<std::pair<int, int>>& value);
  // InputError unless the key is present (no default would be right).
  void require(const std::string& key) const;
  // Throws for any key that was never read (or that has an empty name).
  void finish() const;
  // The resolved config, as TOML text (for the run folder).
  std::string resolved() const;
  const std::string& source() const { return source_; }
  // Where a key's value came from, for errors: "--set k" or "file: key 'k'".
  std::string where(const std::string& key) const;

 private:
  struct Impl;
  Config(std::string source, std::unique_ptr<Impl> impl);
  const void* lookup(const std::string& key);  // the toml node (or null); marks it read
  std::string source_;
  std::unique_ptr<Impl> impl_;
  std::set<std::string> read_, overridden_;
};

}  // namespace lockstep::io
