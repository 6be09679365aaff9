#include "io/config_fields.h"

#include <charconv>
#include <cstdio>
#include <map>

namespace lockstep::io {

std::string toml_value(double v) {
  char text[40];
  const auto result = std::to_chars(text, text + sizeof text, v);  // shortest round trip
  std::string s(text, result.ptr);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}
std::string toml_value(uint64_t v) {
  return std::to_string(v);
}
std::string toml_value(int v) {
  return std::to_string(v);
}
std::string toml_value(bool v) {
  return v ? "true" : "false";
}
std::string toml_value(const std::string& v) {
  std::string out = "\"";
  for (const unsigned char c : v) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c < 0x20 || c == 0x7f) {
      char escaped[8];
      std::snprintf(escaped, sizeof escaped, "\\u%04x", c);
      out += escaped;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out + "\"";
}
std::string toml_value(const std::vector<uint64_t>& v) {
  std::string out = "[";
  for (size_t k = 0; k < v.size(); ++k) out += (k ? ", " : "") + std::to_string(v[k]);
  return out + "]";
}
std::string toml_value(const std::vector<double>& v) {
  std::string out = "[";
  for (size_t k = 0; k < v.size(); ++k) out += (k ? ", " : "") + toml_value(v[k]);
  return out + "]";
}
std::string toml_value(const std::vector<std::pair<int, int>>& v) {
  std::string out = "[";
  for (size_t k = 0; k < v.size(); ++k)
    out +=
        (k ? ", [" : "[") + std::to_string(v[k].first) + ", " + std::to_string(v[k].second) + "]";
  return out + "]";
}

std::string ConfigWriter::text() const {
  std::string top;
  std::vector<std::string> tables;
  std::map<std::string, std::string> body;
  for (const auto& [key, value] : entries_) {
    const size_t dot = key.find('.');
    if (dot == std::string::npos) {
      top += key + " = " + value + "\n";
      continue;
    }
    const std::string table = key.substr(0, dot);
    if (!body.count(table)) tables.push_back(table);
    body[table] += key.substr(dot + 1) + " = " + value + "\n";
  }
  for (const std::string& table : tables) top += "\n[" + table + "]\n" + body[table];
  return top;
}

void ConfigHelp::add(const std::string& key, const std::string& value, const char* doc,
                     const std::string& check) {
  rows_.push_back({key, value, doc, check});
}

std::string ConfigHelp::text() const {
  std::string out;
  for (const auto& row : rows_) {
    out += row[0] + " = " + row[1] + "\n    " + row[2];
    if (!row[3].empty()) out += " (" + row[3] + ")";
    out += "\n";
  }
  return out;
}

}  // namespace lockstep::io
