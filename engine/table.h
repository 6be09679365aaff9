#pragma once
// A table of named columns of text cells (what a CSV holds), with typed access
// that names the file, column and row of a bad cell.
#include <string>
#include <vector>

namespace lockstep {

struct ColumnTable {
  std::string source;  // file name, for messages
  std::vector<std::string> names;
  std::vector<std::vector<std::string>> cells;  // [column][row]
  std::vector<size_t> lines;                    // file line of each row
  size_t rows() const { return lines.size(); }
  bool has(const std::string& name) const;
  // The column as doubles (parsed exactly with from_chars). InputError if the
  // column is missing or a cell is not a number.
  std::vector<double> numbers(const std::string& name) const;
  const std::vector<std::string>& text(const std::string& name) const;
};

}  // namespace lockstep
