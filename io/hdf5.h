#pragma once
// The one HDF5 layer of lockstep: files of named, typed arrays (the engine's
// BufferView, or N-d row-major arrays) in groups, with string and integer
// attributes. Writes go to a temporary file that is flushed, synced and
// renamed on commit(), so a crash never leaves a half-written file under the
// final name. Object timestamps are off, so the same content gives the same
// bytes. Every file is sealed: its first 512 bytes (HDF5's user block, which
// h5py and every HDF5 reader skip) hold the XXH3-128 and length of the rest,
// and H5Reader checks them before libhdf5 parses anything, so a corrupted or
// truncated file is refused in one line (libhdf5 itself can crash on one),
// and a file lockstep did not write is not opened.
#include <cstdint>
#include <string>
#include <vector>

#include "engine/state.h"

namespace lockstep::io {

// How a file lays out its objects. Every file is in HDF5's 1.10 format, whose
// metadata (superblock, object headers, heaps, chunk indexes) carries
// checksums, so a corrupted file fails to open instead of being parsed; h5py
// and every HDF5 since 1.10 read it. Compact: datasets without attributes get
// HDF5's smallest object header, for datasets of many small arrays (exports).
// `deflate` 1-9: chunked datasets are gzip-compressed.
struct H5Layout {
  bool compact = false;
  int deflate = 0;
};

class H5Writer {
 public:
  // Creates a temporary beside path, unique to this process (io/paths.h). durable: fsync before the
  // rename (checkpoints); datasets that can be regenerated skip it. digests: every dataset written
  // whole (write, write_array) also gets an attribute "xxh3_128" of its bytes, which H5Reader
  // checks on every read, so a flipped bit is named instead of used (run files and checkpoints).
  explicit H5Writer(std::string path, bool durable = true, bool digests = false,
                    H5Layout layout = {});
  ~H5Writer();  // without commit(): the temporary is removed
  H5Writer(const H5Writer&) = delete;
  H5Writer& operator=(const H5Writer&) = delete;

  // Writes each buffer as a dataset group/name of its shape (groups created as needed).
  void write(const std::string& group, const std::vector<BufferView>& buffers);
  void write(const std::string& group, const BufferView& buffer);
  // An N-d row-major array at `path`; with `extendible`, chunked with an
  // unlimited first dimension (logs and datasets that grow).
  void write_array(const std::string& path, Dtype dtype, const void* data,
                   const std::vector<uint64_t>& dims, bool extendible);
  // ... or chunked at its own size (chunks of at most ~1 MiB along the first
  // axis; one chunk for a small array, which needs no chunk index): not
  // extendible, but compressible, and small arrays cost little beyond their bytes.
  void write_chunked(const std::string& path, Dtype dtype, const void* data,
                     const std::vector<uint64_t>& dims);
  void create_group(const std::string& path);
  // A fixed, contiguous N-d array filled in row ranges (first axis) from
  // memory of type `memory` (converted, e.g. float64 -> float32, if it
  // differs from the stored `dtype`): begin_array, write_rows..., end_array.
  int64_t begin_array(const std::string& path, Dtype dtype, const std::vector<uint64_t>& dims);
  void write_rows(int64_t array, Dtype memory, uint64_t first_row, uint64_t rows, const void* data);
  void end_array(int64_t array);
  // An array that grows by rows: created empty, chunked along its first axis
  // (`chunk_rows` rows a chunk), each append_rows adds rows at the end
  // (converted from `memory` as write_rows does); closed with end_array.
  int64_t begin_rows(const std::string& path, Dtype dtype, const std::vector<uint64_t>& row_dims,
                     uint64_t chunk_rows);
  void append_rows(int64_t array, Dtype memory, uint64_t rows, const void* data);
  // A scalar dataset (D4RL keeps its metadata so, where get_dataset reads it).
  void scalar(const std::string& path, const std::string& value);
  void scalar(const std::string& path, int64_t value);
  // Attributes on the root ("") or on a group or dataset.
  void attribute(const std::string& object, const std::string& name, const std::string& value);
  void attribute(const std::string& object, const std::string& name, int64_t value);
  void attribute(const std::string& object, const std::string& name, double value);
  void attribute(const std::string& name, const std::string& value) { attribute("", name, value); }
  // Flushes, closes, syncs and renames the temporary file to the final path.
  void commit();

 private:
  enum class Storage { Contiguous, Extendible, Chunked };
  void create_parents(const std::string& path);  // the groups above a dataset's path
  void scalar_dataset(const std::string& path, int64_t type, const void* value);
  void scalar_attribute(const std::string& object, const std::string& name, int64_t type,
                        const void* value);
  void put_array(const std::string& path, Dtype dtype, const void* data,
                 const std::vector<uint64_t>& dims, Storage storage);
  std::string path_, tmp_;
  bool durable_, digests_;
  H5Layout layout_;
  int64_t file_ = -1;
};

class H5Reader {
 public:
  explicit H5Reader(std::string path);  // InputError naming the file if missing or not HDF5
  ~H5Reader();
  H5Reader(const H5Reader&) = delete;
  H5Reader& operator=(const H5Reader&) = delete;

  const std::string& path() const { return path_; }
  bool has(const std::string& object) const;
  // Reads group/name into each buffer; the dataset must exist with the
  // buffer's dtype and element count (InputError naming file and dataset).
  // Every read of a dataset that carries an "xxh3_128" attribute checks it.
  void read(const std::string& group, const std::vector<BufferView>& buffers) const;
  std::vector<uint64_t> dims(const std::string& dataset) const;
  // A whole dataset as T (float, double, int32/64, uint8/32/64); InputError if
  // it is missing or of another type.
  template <class T>
  std::vector<T> read_all(const std::string& dataset) const;
  bool has_attribute(const std::string& object, const std::string& name) const;
  std::string attribute(const std::string& object, const std::string& name) const;
  std::string attribute(const std::string& name) const { return attribute("", name); }
  // Every object below the root, depth first, names sorted: its path, kind
  // ("group", "dataset", "link" for a soft or external link, which is not
  // followed) and depth. An object reached again by another hard link (a
  // cycle, or a shared dataset) is listed with kind "hard link to ..." and
  // not entered again, so the walk always ends.
  struct Member {
    std::string path, kind;
    int depth;
  };
  std::vector<Member> tree() const;

 private:
  void check_seal() const;  // the seal commit() wrote: InputError before libhdf5 reads a byte
  void read_raw(const std::string& dataset, Dtype dtype, void* out, size_t count) const;
  std::string path_;
  int64_t file_ = -1;
};

template <class T>
std::vector<T> H5Reader::read_all(const std::string& dataset) const {
  size_t count = 1;
  for (uint64_t d : dims(dataset)) count *= d;
  std::vector<T> values(count);
  read_raw(dataset, dtype_of<T>(), values.data(), count);
  return values;
}

}  // namespace lockstep::io
