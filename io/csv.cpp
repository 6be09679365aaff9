#include "io/csv.h"

#include <zlib.h>

#include <fstream>
#include <memory>
#include <sstream>

#include "engine/error.h"

namespace lockstep::io {
namespace {

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> cells;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    cells.push_back(
        line.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return cells;
}

ColumnTable read_table(std::istream& in, const std::string& path) {
  ColumnTable table;
  table.source = path;
  std::string line;
  size_t line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (line_number == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);  // a UTF-8 BOM
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::string where = path + ":" + std::to_string(line_number) + ": ";
    if (line.find('\0') != std::string::npos)
      throw InputError(where + "a NUL byte (not a text file?)");
    if (line.find('\r') != std::string::npos)
      throw InputError(where + "a carriage return inside a line (CR-only line endings? use LF)");
    if (line.empty()) continue;
    std::vector<std::string> cells = split(line);
    if (table.names.empty()) {
      for (size_t c = 0; c < cells.size(); ++c)
        for (size_t k = 0; k < c; ++k)
          if (cells[c] == cells[k])
            throw InputError(where + "column '" + excerpt(cells[c]) + "' appears twice");
      table.names = std::move(cells);
      table.cells.resize(table.names.size());
      continue;
    }
    if (cells.size() != table.names.size())
      throw InputError(path + ":" + std::to_string(line_number) + ": " +
                       std::to_string(cells.size()) + " cells, but the header has " +
                       std::to_string(table.names.size()));
    for (size_t c = 0; c < cells.size(); ++c) table.cells[c].push_back(std::move(cells[c]));
    table.lines.push_back(line_number);
  }
  if (table.names.empty()) throw InputError(path + ": empty file (no header row)");
  return table;
}

// A gzip file's whole text (golden files are kept compressed in tests/data).
std::string read_gzip(const std::string& path) {
  const std::unique_ptr<gzFile_s, int (*)(gzFile)> file(gzopen(path.c_str(), "rb"), gzclose);
  if (!file) throw InputError(path + ": cannot open file");
  std::string text;
  char buffer[1 << 16];
  while (true) {
    const int got = gzread(file.get(), buffer, sizeof buffer);
    if (got < 0) throw InputError(path + ": not a valid gzip file");
    if (got == 0) break;
    text.append(buffer, static_cast<size_t>(got));
  }
  return text;
}

}  // namespace

ColumnTable read_csv(const std::string& path) {
  if (path.size() > 3 && path.compare(path.size() - 3, 3, ".gz") == 0)
    return parse_csv(read_gzip(path), path);
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open file");
  return read_table(in, path);
}

ColumnTable parse_csv(const std::string& text, const std::string& source) {
  std::istringstream in(text);
  return read_table(in, source);
}

}  // namespace lockstep::io
