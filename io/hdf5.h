#pragma once
// The one HDF5 layer of lockstep: a file of named, typed buffers (the
// engine's BufferView) in groups, plus string attributes. Writes go to a
// temporary file that is flushed and renamed on commit(), so a crash never
// leaves a half-written file under the final name.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "engine/state.h"

namespace lockstep::io {

class H5Writer {
 public:
  explicit H5Writer(std::string path);  // creates path + ".tmp"
  ~H5Writer();                          // without commit(): the temporary is removed
  H5Writer(const H5Writer&) = delete;
  H5Writer& operator=(const H5Writer&) = delete;

  // Writes each buffer as dataset group/name (groups are created as needed).
  void write(const std::string& group, const std::vector<BufferView>& buffers);
  void write(const std::string& group, const BufferView& buffer);
  void attribute(const std::string& name, const std::string& value);  // on the root
  // Flushes, closes and renames the temporary file to the final path.
  void commit();

 private:
  std::string path_, tmp_;
  int64_t file_ = -1;
};

class H5Reader {
 public:
  explicit H5Reader(std::string path);  // InputError naming the file if missing or not HDF5
  ~H5Reader();
  H5Reader(const H5Reader&) = delete;
  H5Reader& operator=(const H5Reader&) = delete;

  bool has(const std::string& dataset) const;
  // Reads group/name into each buffer; the dataset must exist with the
  // buffer's dtype and element count (InputError naming file and dataset).
  void read(const std::string& group, const std::vector<BufferView>& buffers) const;
  std::string attribute(const std::string& name) const;

 private:
  std::string path_;
  int64_t file_ = -1;
};

}  // namespace lockstep::io
