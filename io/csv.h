#pragma once
#include <string>

#include "engine/table.h"

namespace lockstep::io {

// Reads a CSV file with a header row (no quoting: golden files have none).
// InputError naming the file and line for a missing file, an empty file or a
// row whose cell count differs from the header's. A name ending in .gz is
// read through zlib.
ColumnTable read_csv(const std::string& path);
// The same from text in memory; `source` names it in errors.
ColumnTable parse_csv(const std::string& text, const std::string& source);

}  // namespace lockstep::io
