#include "io/hdf5.h"

#include <hdf5.h>

#include <cstdio>
#include <filesystem>

#include "engine/error.h"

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
  }
  return H5T_NATIVE_UINT8;
}

std::string join(const std::string& group, const std::string& name) {
  return group.empty() ? name : group + "/" + name;
}

// Silences HDF5's own error stack printing: errors become one InputError line.
struct QuietErrors {
  QuietErrors() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }
};
const QuietErrors quiet;

}  // namespace

H5Writer::H5Writer(std::string path) : path_(std::move(path)), tmp_(path_ + ".tmp") {
  file_ = H5Fcreate(tmp_.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (file_ < 0) throw InputError(tmp_ + ": cannot create HDF5 file");
}

H5Writer::~H5Writer() {
  if (file_ >= 0) {
    H5Fclose(file_);
    std::remove(tmp_.c_str());
  }
}

void H5Writer::write(const std::string& group, const BufferView& b) {
  const std::string name = join(group, b.name);
  const hid_t links = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(links, 1);
  const hsize_t dims[1] = {static_cast<hsize_t>(b.count)};
  const hid_t space = H5Screate_simple(1, dims, nullptr);
  const hid_t type = native_type(b.dtype);
  const hid_t set = H5Dcreate2(file_, name.c_str(), type, space, links, H5P_DEFAULT, H5P_DEFAULT);
  herr_t status = set < 0 ? -1 : 0;
  if (set >= 0 && b.count > 0) status = H5Dwrite(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, b.data);
  if (set >= 0) H5Dclose(set);
  H5Sclose(space);
  H5Pclose(links);
  if (status < 0) throw std::runtime_error(tmp_ + ": cannot write dataset " + name);
}

void H5Writer::write(const std::string& group, const std::vector<BufferView>& buffers) {
  for (const BufferView& b : buffers) write(group, b);
}

void H5Writer::attribute(const std::string& name, const std::string& value) {
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, value.empty() ? 1 : value.size());
  H5Tset_cset(type, H5T_CSET_UTF8);
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t attr = H5Acreate2(file_, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT);
  const herr_t status = attr < 0 ? -1 : H5Awrite(attr, type, value.empty() ? "" : value.data());
  if (attr >= 0) H5Aclose(attr);
  H5Sclose(space);
  H5Tclose(type);
  if (status < 0) throw std::runtime_error(tmp_ + ": cannot write attribute " + name);
}

void H5Writer::commit() {
  if (H5Fflush(file_, H5F_SCOPE_GLOBAL) < 0 || H5Fclose(file_) < 0)
    throw std::runtime_error(tmp_ + ": cannot flush HDF5 file");
  file_ = -1;
  std::filesystem::rename(tmp_, path_);
}

H5Reader::H5Reader(std::string path) : path_(std::move(path)) {
  if (!std::filesystem::exists(path_)) throw InputError(path_ + ": no such file");
  if (H5Fis_hdf5(path_.c_str()) <= 0) throw InputError(path_ + ": not an HDF5 file");
  file_ = H5Fopen(path_.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file_ < 0) throw InputError(path_ + ": cannot open HDF5 file");
}

H5Reader::~H5Reader() {
  if (file_ >= 0) H5Fclose(file_);
}

bool H5Reader::has(const std::string& dataset) const {
  // Every intermediate link must exist before H5Lexists may ask for the next.
  size_t slash = 0;
  while ((slash = dataset.find('/', slash + 1)) != std::string::npos)
    if (H5Lexists(file_, dataset.substr(0, slash).c_str(), H5P_DEFAULT) <= 0) return false;
  return H5Lexists(file_, dataset.c_str(), H5P_DEFAULT) > 0;
}

void H5Reader::read(const std::string& group, const std::vector<BufferView>& buffers) const {
  for (const BufferView& b : buffers) {
    const std::string name = join(group, b.name);
    if (!has(name)) throw InputError(path_ + ": missing dataset '" + name + "'");
    const hid_t set = H5Dopen2(file_, name.c_str(), H5P_DEFAULT);
    const hid_t space = H5Dget_space(set);
    const hssize_t count = H5Sget_simple_extent_npoints(space);
    const hid_t file_type = H5Dget_type(set);
    const bool same_type = H5Tequal(file_type, native_type(b.dtype)) > 0;
    H5Tclose(file_type);
    H5Sclose(space);
    if (!same_type || count != static_cast<hssize_t>(b.count)) {
      H5Dclose(set);
      throw InputError(path_ + ": dataset '" + name + "' has " + std::to_string(count) +
                       " elements" + (same_type ? "" : " of another type") + ", expected " +
                       std::to_string(b.count) + " of " + dtype_name(b.dtype));
    }
    const herr_t status =
        b.count ? H5Dread(set, native_type(b.dtype), H5S_ALL, H5S_ALL, H5P_DEFAULT, b.data) : 0;
    H5Dclose(set);
    if (status < 0) throw InputError(path_ + ": cannot read dataset '" + name + "'");
  }
}

std::string H5Reader::attribute(const std::string& name) const {
  if (H5Aexists(file_, name.c_str()) <= 0)
    throw InputError(path_ + ": missing attribute '" + name + "'");
  const hid_t attr = H5Aopen(file_, name.c_str(), H5P_DEFAULT);
  const hid_t type = H5Aget_type(attr);
  const size_t size = H5Tget_size(type);
  std::string value(size, '\0');
  const hid_t mem = H5Tcopy(H5T_C_S1);
  H5Tset_size(mem, size);
  const herr_t status = H5Aread(attr, mem, value.data());
  H5Tclose(mem);
  H5Tclose(type);
  H5Aclose(attr);
  if (status < 0) throw InputError(path_ + ": cannot read attribute '" + name + "'");
  while (!value.empty() && value.back() == '\0') value.pop_back();
  return value;
}

}  // namespace lockstep::io
