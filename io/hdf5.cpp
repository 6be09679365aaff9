#include "io/hdf5.h"

#include <fcntl.h>
#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <stdexcept>
#include <string_view>

#include "engine/digest.h"
#include "engine/error.h"
#include "io/paths.h"

namespace lockstep::io {
namespace {

hid_t native_type(Dtype dtype) {
  switch (dtype) {
    case Dtype::Float32:
      return H5T_NATIVE_FLOAT;
    case Dtype::Float64:
      return H5T_NATIVE_DOUBLE;
    case Dtype::Int32:
      return H5T_NATIVE_INT32;
    case Dtype::Int64:
      return H5T_NATIVE_INT64;
    case Dtype::UInt8:
      return H5T_NATIVE_UINT8;
    case Dtype::UInt32:
      return H5T_NATIVE_UINT32;
    case Dtype::UInt64:
      return H5T_NATIVE_UINT64;
    case Dtype::Bool: {
      // h5py's bool: an 8-bit enum FALSE = 0, TRUE = 1 (made once, kept open).
      static const hid_t type = [] {
        const hid_t t = H5Tenum_create(H5T_NATIVE_INT8);
        int8_t value = 0;
        H5Tenum_insert(t, "FALSE", &value);
        value = 1;
        H5Tenum_insert(t, "TRUE", &value);
        return t;
      }();
      return type;
    }
  }
  return H5T_NATIVE_UINT8;
}

// The digest a dataset's bytes carry (H5Writer with digests) and H5Reader checks.
constexpr const char* kDigestAttribute = "xxh3_128";
std::string bytes_digest(const void* data, size_t bytes) {
  Hasher h;
  h.update(data, bytes);
  return h.finish().hex();
}

std::string join(const std::string& group, const std::string& name) {
  return group.empty() ? name : group + "/" + name;
}

// Silences HDF5's own error stack printing (errors become one InputError
// line). After H5open: initialising the library would turn printing back on.
// Per thread: Debian's libhdf5 is thread-safe and keeps one error stack each.
void quiet() {
  thread_local const bool done = [] {
    // No library clean-up at exit: after a failed write (disk full) HDF5's
    // own exit handler would close the broken file again and crash.
    H5dont_atexit();
    H5open();
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)done;
}

// Property lists that make the same content give the same bytes: no object
// modification times, link creation order not tracked.
hid_t dataset_properties() {
  const hid_t p = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_obj_track_times(p, 0);
  return p;
}
hid_t group_properties() {
  const hid_t p = H5Pcreate(H5P_GROUP_CREATE);
  H5Pset_obj_track_times(p, 0);
  return p;
}

// The seal: HDF5's user block (bytes HDF5 skips before its superblock)
// holds the XXH3-128 and length of every byte after it, in three text lines.
// H5Reader checks it before libhdf5 parses anything: libhdf5 1.10.8 crashes
// on some corrupted files, of the oldest format and of the 1.10 format whose
// metadata checksums catch the damage (fuzz_hdf5 found both; tests/data/bad/).
constexpr hsize_t kSealBytes = 512;  // HDF5's smallest user block
constexpr std::string_view kSealMagic = "lockstep HDF5 file\n";

// The digest and length of `fd`'s bytes after the seal; false on a read error.
bool sealed_digest(int fd, Digest128& digest, uint64_t& bytes) {
  std::vector<char> buffer(1 << 20);
  Hasher h;
  bytes = 0;
  while (true) {
    const ssize_t got =
        ::pread(fd, buffer.data(), buffer.size(), static_cast<off_t>(kSealBytes + bytes));
    if (got < 0) return false;
    if (got == 0) break;
    h.update(buffer.data(), static_cast<size_t>(got));
    bytes += static_cast<uint64_t>(got);
  }
  digest = h.finish();
  return true;
}

std::string seal_text(const Digest128& digest, uint64_t bytes) {
  std::string text = std::string(kSealMagic) + "xxh3_128 " + digest.hex() + "\nbytes " +
                     std::to_string(bytes) + "\n";
  text.resize(kSealBytes, '\0');
  return text;
}

// The digest and length a seal states; false unless `head` is one, exactly as
// seal_text writes it.
bool parse_seal(const std::string& head, Digest128& digest, uint64_t& bytes) {
  unsigned long long high = 0, low = 0, count = 0;
  if (!head.starts_with(kSealMagic) ||
      std::sscanf(head.c_str() + kSealMagic.size(), "xxh3_128 %16llx%16llx\nbytes %llu", &high,
                  &low, &count) != 3)
    return false;
  digest = {high, low};
  bytes = count;
  return head == seal_text(digest, bytes);
}

// Every error: HDF5's error stack cleared first (its records would stay
// allocated until the library shuts down, which it does not: H5dont_atexit).
[[noreturn]] void raise(const std::string& message) {
  H5Eclear2(H5E_DEFAULT);
  throw InputError(message);
}

}  // namespace

H5Writer::H5Writer(std::string path, bool durable, bool digests, H5Layout layout)
    : path_(std::move(path)),
      tmp_(create_temporary_beside(path_).string()),  // new and empty: ours to truncate
      durable_(durable),
      digests_(digests),
      layout_(layout) {
  quiet();
  // No data sieving: a write smaller than the sieve buffer would first read
  // that much of the file back (zeros, for a file being written) to merge into.
  const hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  H5Pset_sieve_buf_size(fapl, 0);
  // The 1.10 format: checksummed metadata, which H5Reader insists on. It gives
  // the root group a timestamped header unless told not to.
  H5Pset_libver_bounds(fapl, H5F_LIBVER_V110, H5F_LIBVER_V110);
  const hid_t fcpl = H5Pcreate(H5P_FILE_CREATE);
  H5Pset_obj_track_times(fcpl, 0);
  H5Pset_userblock(fcpl, kSealBytes);  // the seal's place, written by commit()
  file_ = H5Fcreate(tmp_.c_str(), H5F_ACC_TRUNC, fcpl, fapl);
  H5Pclose(fcpl);
  H5Pclose(fapl);
  if (file_ < 0) {
    std::remove(tmp_.c_str());  // the empty file create_temporary_beside made
    raise(tmp_ + ": cannot create HDF5 file (is the folder writable?)");
  }
}

H5Writer::~H5Writer() {
  if (file_ >= 0) {
    H5Fclose(file_);
    std::remove(tmp_.c_str());
  }
}

void H5Writer::create_parents(const std::string& path) {
  const size_t slash = path.rfind('/');
  if (slash != std::string::npos && slash > 0) create_group(path.substr(0, slash));
}

void H5Writer::create_group(const std::string& path) {
  // Parents first, each without timestamps.
  size_t slash = 0;
  while (true) {
    slash = path.find('/', slash + 1);
    const std::string prefix = path.substr(0, slash);
    if (H5Lexists(file_, prefix.c_str(), H5P_DEFAULT) <= 0) {
      const hid_t gcpl = group_properties();
      const hid_t g = H5Gcreate2(file_, prefix.c_str(), H5P_DEFAULT, gcpl, H5P_DEFAULT);
      H5Pclose(gcpl);
      if (g < 0) raise(tmp_ + ": cannot create group " + prefix);
      H5Gclose(g);
    }
    if (slash == std::string::npos) break;
  }
}

void H5Writer::write_array(const std::string& path, Dtype dtype, const void* data,
                           const std::vector<uint64_t>& dims, bool extendible) {
  put_array(path, dtype, data, dims, extendible ? Storage::Extendible : Storage::Contiguous);
}

void H5Writer::write_chunked(const std::string& path, Dtype dtype, const void* data,
                             const std::vector<uint64_t>& dims) {
  put_array(path, dtype, data, dims, Storage::Chunked);
}

void H5Writer::put_array(const std::string& path, Dtype dtype, const void* data,
                         const std::vector<uint64_t>& dims, Storage storage) {
  create_parents(path);
  std::vector<hsize_t> shape(dims.begin(), dims.end()), max = shape, chunk = shape;
  const hid_t dcpl = dataset_properties();
  // Datasets that will carry no attribute get HDF5's smallest object header.
  if (layout_.compact && !digests_) H5Pset_dset_no_attrs_hint(dcpl, 1);
  if (storage != Storage::Contiguous && !shape.empty()) {
    if (storage == Storage::Extendible) max[0] = H5S_UNLIMITED;
    // Chunks of at most about 64 KiB (extendible) or 1 MiB along the first
    // axis; small arrays are one chunk.
    hsize_t row = dtype_size(dtype);
    for (size_t k = 1; k < shape.size(); ++k) row *= std::max<hsize_t>(shape[k], 1);
    const hsize_t limit = storage == Storage::Extendible ? 65536 : 1 << 20;
    chunk[0] =
        std::clamp<hsize_t>(shape[0], 1, std::max<hsize_t>(limit / std::max<hsize_t>(row, 1), 1));
    for (size_t k = 1; k < chunk.size(); ++k) chunk[k] = std::max<hsize_t>(chunk[k], 1);
    H5Pset_chunk(dcpl, static_cast<int>(chunk.size()), chunk.data());
    if (layout_.deflate > 0) H5Pset_deflate(dcpl, static_cast<unsigned>(layout_.deflate));
  }
  const hid_t space = H5Screate_simple(static_cast<int>(shape.size()), shape.data(),
                                       storage == Storage::Extendible ? max.data() : nullptr);
  const hid_t type = native_type(dtype);
  const hid_t set = H5Dcreate2(file_, path.c_str(), type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  herr_t status = set < 0 ? -1 : 0;
  size_t count = 1;
  for (uint64_t d : dims) count *= d;
  if (set >= 0 && count > 0) status = H5Dwrite(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data);
  if (set >= 0) H5Dclose(set);
  H5Sclose(space);
  H5Pclose(dcpl);
  if (status < 0) raise(tmp_ + ": cannot write dataset " + path + " (disk full?)");
  if (digests_) attribute(path, kDigestAttribute, bytes_digest(data, count * dtype_size(dtype)));
}

int64_t H5Writer::begin_array(const std::string& path, Dtype dtype,
                              const std::vector<uint64_t>& dims) {
  create_parents(path);
  std::vector<hsize_t> shape(dims.begin(), dims.end());
  const hid_t dcpl = dataset_properties();
  const hid_t space = H5Screate_simple(static_cast<int>(shape.size()), shape.data(), nullptr);
  const hid_t set =
      H5Dcreate2(file_, path.c_str(), native_type(dtype), space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  H5Sclose(space);
  H5Pclose(dcpl);
  if (set < 0) raise(tmp_ + ": cannot create dataset " + path + " (disk full?)");
  return set;
}

void H5Writer::write_rows(int64_t array, Dtype memory, uint64_t first_row, uint64_t rows,
                          const void* data) {
  if (rows == 0) return;
  const hid_t file_space = H5Dget_space(array);
  const int rank = H5Sget_simple_extent_ndims(file_space);
  if (rank < 1 || rank > 8) {
    H5Sclose(file_space);
    raise(tmp_ + ": write_rows on a dataset of rank " + std::to_string(rank));
  }
  hsize_t count[8] = {}, start[8] = {};
  H5Sget_simple_extent_dims(file_space, count, nullptr);
  start[0] = first_row;
  count[0] = rows;
  H5Sselect_hyperslab(file_space, H5S_SELECT_SET, start, nullptr, count, nullptr);
  const hid_t memory_space = H5Screate_simple(rank, count, nullptr);
  const herr_t status =
      H5Dwrite(array, native_type(memory), memory_space, file_space, H5P_DEFAULT, data);
  H5Sclose(memory_space);
  H5Sclose(file_space);
  if (status < 0) raise(tmp_ + ": cannot write rows (disk full?)");
}

int64_t H5Writer::begin_rows(const std::string& path, Dtype dtype,
                             const std::vector<uint64_t>& row_dims, uint64_t chunk_rows) {
  create_parents(path);
  std::vector<hsize_t> shape = {0}, max = {H5S_UNLIMITED},
                       chunk = {std::max<hsize_t>(chunk_rows, 1)};
  for (uint64_t d : row_dims) {
    shape.push_back(d);
    max.push_back(d);
    chunk.push_back(std::max<hsize_t>(d, 1));
  }
  const hid_t dcpl = dataset_properties();
  H5Pset_chunk(dcpl, static_cast<int>(chunk.size()), chunk.data());
  if (layout_.deflate > 0) H5Pset_deflate(dcpl, static_cast<unsigned>(layout_.deflate));
  const hid_t space = H5Screate_simple(static_cast<int>(shape.size()), shape.data(), max.data());
  const hid_t set =
      H5Dcreate2(file_, path.c_str(), native_type(dtype), space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  H5Sclose(space);
  H5Pclose(dcpl);
  if (set < 0) raise(tmp_ + ": cannot create dataset " + path + " (disk full?)");
  return set;
}

void H5Writer::append_rows(int64_t array, Dtype memory, uint64_t rows, const void* data) {
  quiet();  // the export appends from a thread of its own: one error line there too
  if (rows == 0) return;
  const hid_t file_space = H5Dget_space(array);
  hsize_t dims[8] = {};
  const int rank = H5Sget_simple_extent_ndims(file_space);
  H5Sget_simple_extent_dims(file_space, dims, nullptr);
  H5Sclose(file_space);
  if (rank < 1 || rank > 8)
    raise(tmp_ + ": append_rows on a dataset of rank " + std::to_string(rank));
  const uint64_t first = dims[0];
  dims[0] += rows;
  if (H5Dset_extent(array, dims) < 0) raise(tmp_ + ": cannot extend a dataset (disk full?)");
  write_rows(array, memory, first, rows, data);
}

// A scalar dataset at `path` (groups created as needed) of `type`, holding `value`.
void H5Writer::scalar_dataset(const std::string& path, int64_t type, const void* value) {
  create_parents(path);
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t dcpl = dataset_properties();
  const hid_t set = H5Dcreate2(file_, path.c_str(), type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  const herr_t status = set < 0 ? -1 : H5Dwrite(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, value);
  if (set >= 0) H5Dclose(set);
  H5Pclose(dcpl);
  H5Sclose(space);
  if (status < 0) raise(tmp_ + ": cannot write dataset " + path);
}

void H5Writer::scalar(const std::string& path, const std::string& value) {
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, value.empty() ? 1 : value.size());
  H5Tset_cset(type, H5T_CSET_UTF8);
  scalar_dataset(path, type, value.empty() ? "" : value.data());
  H5Tclose(type);
}

void H5Writer::scalar(const std::string& path, int64_t value) {
  scalar_dataset(path, H5T_NATIVE_INT64, &value);
}

void H5Writer::end_array(int64_t array) {
  if (H5Dclose(array) < 0) raise(tmp_ + ": cannot close a dataset (disk full?)");
}

void H5Writer::write(const std::string& group, const BufferView& b) {
  const std::vector<uint64_t> dims = dims_of(b);
  uint64_t elements = 1;
  for (uint64_t d : dims) elements *= d;
  if (elements != b.count)
    throw std::logic_error("state buffer " + b.name + ": its shape does not hold its " +
                           std::to_string(b.count) + " elements");
  write_array(join(group, b.name), b.dtype, b.data, dims, false);
}

void H5Writer::write(const std::string& group, const std::vector<BufferView>& buffers) {
  for (const BufferView& b : buffers) write(group, b);
}

// A scalar attribute `name` of `type` on the root or an object.
void H5Writer::scalar_attribute(const std::string& object, const std::string& name, int64_t type,
                                const void* value) {
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t attr = H5Acreate_by_name(file_, object.empty() ? "/" : object.c_str(), name.c_str(),
                                       type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  const herr_t status = attr < 0 ? -1 : H5Awrite(attr, type, value);
  if (attr >= 0) H5Aclose(attr);
  H5Sclose(space);
  if (status < 0) raise(tmp_ + ": cannot write attribute " + name);
}

void H5Writer::attribute(const std::string& object, const std::string& name,
                         const std::string& value) {
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, value.empty() ? 1 : value.size());
  H5Tset_cset(type, H5T_CSET_UTF8);
  scalar_attribute(object, name, type, value.empty() ? "" : value.data());
  H5Tclose(type);
}

void H5Writer::attribute(const std::string& object, const std::string& name, int64_t value) {
  scalar_attribute(object, name, H5T_NATIVE_INT64, &value);
}

void H5Writer::attribute(const std::string& object, const std::string& name, double value) {
  scalar_attribute(object, name, H5T_NATIVE_DOUBLE, &value);
}

void H5Writer::commit() {
  const bool flushed = H5Fflush(file_, H5F_SCOPE_GLOBAL) >= 0;
  const bool closed = H5Fclose(file_) >= 0;
  file_ = -1;  // closed either way: the destructor must not close it again
  if (!flushed || !closed) {
    std::remove(tmp_.c_str());
    raise(tmp_ + ": cannot flush HDF5 file (disk full?)");
  }
  // The seal, then the bytes reach the disk before the name does.
  const int fd = ::open(tmp_.c_str(), O_RDWR | O_CLOEXEC);
  Digest128 digest;
  uint64_t bytes = 0;
  bool sealed = fd >= 0 && sealed_digest(fd, digest, bytes);
  if (sealed) {
    const std::string text = seal_text(digest, bytes);
    sealed = ::pwrite(fd, text.data(), text.size(), 0) == static_cast<ssize_t>(text.size()) &&
             (!durable_ || ::fsync(fd) == 0);
  }
  if (fd >= 0) ::close(fd);
  if (!sealed) {
    std::remove(tmp_.c_str());
    raise(tmp_ + ": cannot seal the written file (disk full?)");
  }
  std::error_code error;
  std::filesystem::rename(tmp_, path_, error);
  if (error) {
    std::remove(tmp_.c_str());
    raise(path_ + ": cannot rename the written file into place: " + error.message());
  }
}

H5Reader::H5Reader(std::string path) : path_(std::move(path)) {
  quiet();
  if (!std::filesystem::exists(path_)) raise(path_ + ": no such file");
  // A FIFO or device would block the signature read; a folder is not a file.
  if (!std::filesystem::is_regular_file(path_)) raise(path_ + ": not a regular file");
  check_seal();
  if (H5Fis_hdf5(path_.c_str()) <= 0) raise(path_ + ": not an HDF5 file");
  file_ = H5Fopen(path_.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file_ < 0) raise(path_ + ": cannot open HDF5 file (corrupt?)");
}

void H5Reader::check_seal() const {
  const int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) raise(path_ + ": cannot open (permissions?)");
  std::string head(kSealBytes, '\0');
  const bool whole_head =
      ::pread(fd, head.data(), head.size(), 0) == static_cast<ssize_t>(head.size());
  const off_t size = ::lseek(fd, 0, SEEK_END);
  Digest128 stated, digest;
  uint64_t stated_bytes = 0, bytes = 0;
  const bool sealed = whole_head && parse_seal(head, stated, stated_bytes);
  // The length first: a truncated file is not hashed.
  const bool same_length =
      sealed && size >= 0 && static_cast<uint64_t>(size) == kSealBytes + stated_bytes;
  const bool read = same_length && sealed_digest(fd, digest, bytes);
  ::close(fd);
  if (!sealed) {
    const bool hdf5 = head.starts_with(std::string_view("\x89HDF\r\n\x1a\n", 8));
    raise(path_ + ": not a file lockstep wrote (" +
          (hdf5 ? "an HDF5 file without lockstep's seal: from another program, or lockstep 0.1; "
           : head.starts_with(kSealMagic) ? "its lockstep header is damaged; "
                                          : "no lockstep header; ") +
          "lockstep opens only the HDF5 files it sealed, each checked whole before HDF5 reads "
          "it)");
  }
  if (!same_length)
    raise(path_ + ": truncated or extended (" + std::to_string(size) + " bytes; its header says " +
          std::to_string(kSealBytes + stated_bytes) + ")");
  if (!read) raise(path_ + ": cannot read");
  // Compared as numbers, not text: a fuzzer that watches string comparisons
  // would learn the digest it must forge from them.
  if (!(digest == stated) || bytes != stated_bytes)
    raise(path_ + ": corrupt (its bytes do not match the digest in its header)");
}

H5Reader::~H5Reader() {
  if (file_ >= 0) H5Fclose(file_);
}

bool H5Reader::has(const std::string& object) const {
  // Every intermediate link must exist before H5Lexists may ask for the next.
  size_t slash = 0;
  while ((slash = object.find('/', slash + 1)) != std::string::npos)
    if (H5Lexists(file_, object.substr(0, slash).c_str(), H5P_DEFAULT) <= 0) return false;
  return H5Lexists(file_, object.c_str(), H5P_DEFAULT) > 0;
}

std::vector<uint64_t> H5Reader::dims(const std::string& dataset) const {
  if (!has(dataset)) raise(path_ + ": missing dataset '" + dataset + "'");
  const hid_t set = H5Dopen2(file_, dataset.c_str(), H5P_DEFAULT);
  if (set < 0) raise(path_ + ": '" + dataset + "' is not a readable dataset");
  const hid_t space = H5Dget_space(set);
  const int rank = H5Sget_simple_extent_ndims(space);
  std::vector<hsize_t> d(static_cast<size_t>(std::max(rank, 0)));
  if (rank > 0) H5Sget_simple_extent_dims(space, d.data(), nullptr);
  H5Sclose(space);
  H5Dclose(set);
  if (rank < 0) raise(path_ + ": cannot read the shape of '" + dataset + "'");
  return {d.begin(), d.end()};
}

void H5Reader::read_raw(const std::string& name, Dtype dtype, void* out, size_t count) const {
  if (!has(name)) raise(path_ + ": missing dataset '" + name + "'");
  const hid_t set = H5Dopen2(file_, name.c_str(), H5P_DEFAULT);
  if (set < 0) raise(path_ + ": cannot open dataset '" + name + "'");
  const hid_t space = H5Dget_space(set);
  const hssize_t have = H5Sget_simple_extent_npoints(space);
  const hid_t file_type = H5Dget_type(set);
  const bool same_type = H5Tequal(file_type, native_type(dtype)) > 0;
  H5Tclose(file_type);
  H5Sclose(space);
  if (!same_type || have != static_cast<hssize_t>(count)) {
    H5Dclose(set);
    raise(path_ + ": dataset '" + name + "' has " + std::to_string(have) + " elements" +
          (same_type ? "" : " of another type") + ", expected " + std::to_string(count) + " of " +
          dtype_name(dtype) + " (a checkpoint of another config?)");
  }
  const herr_t status =
      count ? H5Dread(set, native_type(dtype), H5S_ALL, H5S_ALL, H5P_DEFAULT, out) : 0;
  H5Dclose(set);
  if (status < 0) raise(path_ + ": cannot read dataset '" + name + "' (corrupt?)");
  if (has_attribute(name, kDigestAttribute) &&
      attribute(name, kDigestAttribute) != bytes_digest(out, count * dtype_size(dtype)))
    raise(path_ + ": dataset '" + name + "' is corrupt (its bytes do not match their digest)");
}

void H5Reader::read(const std::string& group, const std::vector<BufferView>& buffers) const {
  auto text = [](const std::vector<uint64_t>& dims) {
    std::string s;
    for (uint64_t d : dims) s += (s.empty() ? "" : " x ") + std::to_string(d);
    return "[" + s + "]";
  };
  for (const BufferView& b : buffers) {
    const std::string name = join(group, b.name);
    read_raw(name, b.dtype, b.data, b.count);
    const std::vector<uint64_t> want = dims_of(b), have = dims(name);
    if (have != want)
      raise(path_ + ": dataset '" + name + "' has shape " + text(have) + ", expected " +
            text(want) + " (a checkpoint of another config?)");
  }
}

bool H5Reader::has_attribute(const std::string& object, const std::string& name) const {
  return H5Aexists_by_name(file_, object.empty() ? "/" : object.c_str(), name.c_str(),
                           H5P_DEFAULT) > 0;
}

std::string H5Reader::attribute(const std::string& object, const std::string& name) const {
  const char* where = object.empty() ? "/" : object.c_str();
  if (!has_attribute(object, name))
    raise(path_ + ": missing attribute '" + name + "'" +
          (object.empty() ? "" : " of '" + object + "'"));
  const hid_t attr = H5Aopen_by_name(file_, where, name.c_str(), H5P_DEFAULT, H5P_DEFAULT);
  const hid_t type = H5Aget_type(attr);
  std::string value;
  herr_t status = -1;
  const hid_t space = H5Aget_space(attr);
  const bool scalar = H5Sget_simple_extent_npoints(space) == 1;
  H5Sclose(space);
  if (H5Tget_class(type) == H5T_STRING && scalar && H5Tis_variable_str(type) > 0) {
    // h5py's default for a str attribute: a variable-length string.
    const hid_t mem = H5Tcopy(H5T_C_S1);
    H5Tset_size(mem, H5T_VARIABLE);
    H5Tset_cset(mem, H5Tget_cset(type));
    char* text = nullptr;
    status = H5Aread(attr, mem, &text);
    if (status >= 0 && text) value = text;
    if (text) H5free_memory(text);
    H5Tclose(mem);
  } else if (H5Tget_class(type) == H5T_STRING && scalar) {
    // Read as null-padded, so a full-length NULLPAD or SPACEPAD string keeps
    // its last character (a null-terminated read would drop it).
    const size_t size = H5Tget_size(type);
    value.assign(size, '\0');
    const hid_t mem = H5Tcopy(H5T_C_S1);
    H5Tset_size(mem, size);
    H5Tset_strpad(mem, H5T_STR_NULLPAD);
    H5Tset_cset(mem, H5Tget_cset(type));
    status = H5Aread(attr, mem, value.data());
    H5Tclose(mem);
    while (!value.empty() && value.back() == '\0') value.pop_back();
  } else if (!scalar) {
    status = -1;  // an array attribute: not one value
  } else if (H5Tget_class(type) == H5T_INTEGER) {
    int64_t v = 0;
    status = H5Aread(attr, H5T_NATIVE_INT64, &v);
    value = std::to_string(v);
  }
  H5Tclose(type);
  H5Aclose(attr);
  if (status < 0) raise(path_ + ": cannot read attribute '" + name + "'");
  return value;
}

std::vector<H5Reader::Member> H5Reader::tree() const {
  std::vector<Member> out;
  std::map<haddr_t, std::string> seen;  // object address -> the first path that reached it
  const std::function<void(const std::string&, int)> walk = [&](const std::string& group,
                                                                int depth) {
    const hid_t g = H5Gopen2(file_, group.empty() ? "/" : group.c_str(), H5P_DEFAULT);
    if (g < 0) raise(path_ + ": cannot open group '" + group + "'");
    H5G_info_t info;
    if (H5Gget_info(g, &info) < 0) {
      H5Gclose(g);
      raise(path_ + ": cannot read group '" + group + "'");
    }
    for (hsize_t k = 0; k < info.nlinks; ++k) {
      const ssize_t size =
          H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, k, nullptr, 0, H5P_DEFAULT);
      if (size < 0) continue;
      std::string name(static_cast<size_t>(size) + 1, '\0');
      H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, k, name.data(), name.size(),
                         H5P_DEFAULT);
      name.resize(static_cast<size_t>(size));
      const std::string path = group.empty() ? name : group + "/" + name;
      H5L_info_t link;
      if (H5Lget_info(g, name.c_str(), &link, H5P_DEFAULT) < 0 || link.type != H5L_TYPE_HARD) {
        out.push_back({path, "link", depth});
        continue;
      }
      H5O_info_t object;
      if (H5Oget_info_by_name(g, name.c_str(), &object, H5P_DEFAULT) < 0) {
        out.push_back({path, "unreadable", depth});
        continue;
      }
      const auto [first, inserted] = seen.emplace(object.addr, path);
      if (!inserted) {
        out.push_back({path, "hard link to " + first->second, depth});
        continue;
      }
      const bool is_group = object.type == H5O_TYPE_GROUP;
      out.push_back({path, is_group ? "group" : "dataset", depth});
      if (is_group) walk(path, depth + 1);
    }
    H5Gclose(g);
  };
  H5O_info_t root;
  if (H5Oget_info_by_name(file_, "/", &root, H5P_DEFAULT) >= 0) seen.emplace(root.addr, "/");
  walk("", 0);
  return out;
}

}  // namespace lockstep::io
