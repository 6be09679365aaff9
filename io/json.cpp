#include "io/json.h"

#include <charconv>
#include <cmath>
#include <cstdio>

namespace lockstep::io {

std::string json_number(double v, bool python) {
  if (!std::isfinite(v)) {
    if (!python) return "null";
    return std::isnan(v) ? "NaN" : v > 0 ? "Infinity" : "-Infinity";
  }
  char text[32];
  const auto result = std::to_chars(text, text + sizeof text, v);
  std::string s(text, result.ptr);
  if (s.find_first_of(".eE") == std::string::npos) s += ".0";
  return s;
}

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char escape[8];
      std::snprintf(escape, sizeof escape, "\\u%04x", static_cast<unsigned>(c));
      out += escape;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

}  // namespace lockstep::io
