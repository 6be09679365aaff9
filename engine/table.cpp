#include "engine/table.h"

#include <charconv>

#include "engine/error.h"

namespace lockstep {

bool ColumnTable::has(const std::string& name) const {
  for (const auto& n : names)
    if (n == name) return true;
  return false;
}

const std::vector<std::string>& ColumnTable::text(const std::string& name) const {
  for (size_t c = 0; c < names.size(); ++c)
    if (names[c] == name) return cells[c];
  throw InputError(source + ": missing column '" + name + "'");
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
                       cell + "' is not a number");
  }
  return values;
}

}  // namespace lockstep
