#include "engine/table.h"

#include <charconv>
#include <cmath>

#include "engine/error.h"

namespace lockstep {

bool ColumnTable::has(const std::string& name) const {
  for (const auto& n : names)
    if (n == name) return true;
  return false;
}

std::string excerpt(const std::string& text) {
  std::string out;
  for (unsigned char c : text.substr(0, 40)) out += c < 0x20 || c == 0x7f ? '?' : char(c);
  return text.size() > 40 ? out + "... (" + std::to_string(text.size()) + " characters)" : out;
}

const std::vector<std::string>& ColumnTable::text(const std::string& name) const {
  for (size_t c = 0; c < names.size(); ++c)
    if (names[c] == name) {
      used_.insert(name);
      return cells[c];
    }
  throw InputError(source + ": missing column '" + excerpt(name) + "'");
}

void ColumnTable::require_all_used() const {
  for (const std::string& name : names)
    if (!used_.count(name)) throw InputError(source + ": unknown column '" + excerpt(name) + "'");
}

std::vector<double> ColumnTable::counts(const std::string& name, bool flag) const {
  std::vector<double> values = numbers(name);
  for (size_t r = 0; r < values.size(); ++r)
    if (!(values[r] >= 0 && values[r] == std::floor(values[r]) && values[r] < 9e15) ||
        (flag && values[r] > 1))
      throw InputError(source + ":" + std::to_string(lines[r]) + ": column '" + name + "': '" +
                       excerpt(text(name)[r]) + "' is not " +
                       (flag ? "0 or 1" : "a non-negative whole number"));
  return values;
}

std::vector<double> ColumnTable::numbers(const std::string& name) const {
  const auto& column = text(name);
  std::vector<double> values(column.size());
  for (size_t r = 0; r < column.size(); ++r) {
    const std::string& cell = column[r];
    const char* first = cell.data();
    const char* last = first + cell.size();
    if (first != last && *first == '+') ++first;
    auto [end, ec] = std::from_chars(first, last, values[r]);
    if (ec != std::errc() || end != last || cell.empty())
      throw InputError(source + ":" + std::to_string(lines[r]) + ": column '" + name + "': '" +
                       excerpt(cell) + "' is not a number");
  }
  return values;
}

}  // namespace lockstep
