#pragma once
// The pieces of JSON lockstep writes (summaries, reports, Minari metadata).
#include <string>

namespace lockstep::io {

// Shortest round-trip decimal, as Python's repr of a float ("1.0", "0.1");
// not finite: null, or with `python` Infinity / -Infinity / NaN, which
// Python's json module reads (Minari's metadata has infinite Box bounds).
std::string json_number(double v, bool python = false);
// A quoted string; quotes, backslashes and control characters escaped.
std::string json_string(const std::string& s);

}  // namespace lockstep::io
