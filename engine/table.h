#pragma once
// A table of named columns of text cells (what a CSV holds), with typed access
// that names the file, column and row of a bad cell.
#include <set>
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
  // A column that must hold non-negative whole numbers (or, with `flag`, 0 and 1 only).
  std::vector<double> counts(const std::string& name, bool flag = false) const;
  const std::vector<std::string>& text(const std::string& name) const;
  // InputError naming the first column no reader asked for (a typo, or a
  // file of another format).
  void require_all_used() const;

 private:
  mutable std::set<std::string> used_;
};

// A cell as an error message shows it: at most 40 characters, control
// characters as '?' (a 10 MB cell must not become a 10 MB error line).
std::string excerpt(const std::string& text);

}  // namespace lockstep
