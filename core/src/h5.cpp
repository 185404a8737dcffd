#include "core/h5.hpp"

#include <fmt/format.h>

#include <cstring>
#include <filesystem>
#include <numeric>

#include "core/error.hpp"

namespace hopper {
namespace {

// Before the library's first use: no HDF5 exit handler. A file whose close failed (a full disk)
// stays open inside HDF5, and its exit handler would close it again and crash (segfault in
// H5F__close_cb, HDF5 1.10); every file of ours is closed explicitly, so there is nothing left for
// the handler to do. Then HDF5's own error printing is switched off.
struct SilenceHdf5 {
  SilenceHdf5() {
    H5dont_atexit();
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  }
};
void Silence() { static SilenceHdf5 once; }

struct Space {
  hid_t id;
  explicit Space(hid_t h) : id(h) {}
  ~Space() {
    if (id >= 0) H5Sclose(id);
  }
};
struct Attr {
  hid_t id;
  explicit Attr(hid_t h) : id(h) {}
  ~Attr() {
    if (id >= 0) H5Aclose(id);
  }
};
struct Obj {
  hid_t id;
  explicit Obj(hid_t h) : id(h) {}
  ~Obj() {
    if (id >= 0) H5Oclose(id);
  }
};
struct Type {
  hid_t id;
  explicit Type(hid_t h) : id(h) {}
  ~Type() {
    if (id >= 0) H5Tclose(id);
  }
};
struct Plist {
  hid_t id;
  explicit Plist(hid_t h) : id(h) {}
  ~Plist() {
    if (id >= 0) H5Pclose(id);
  }
};

std::string FileName(hid_t loc) {
  ssize_t n = H5Fget_name(loc, nullptr, 0);
  if (n <= 0) return "(hdf5)";
  std::string s(static_cast<std::size_t>(n), '\0');
  H5Fget_name(loc, s.data(), s.size() + 1);
  return s;
}

[[noreturn]] void Fail(hid_t loc, const std::string& what) {
  throw InputError(fmt::format("{}: HDF5: {}", FileName(loc), what));
}

hid_t CreateLinkPlist() {
  hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  return lcpl;
}

template <typename T>
void WriteDataset(hid_t file, const std::string& path, const T* data, std::size_t count, const std::vector<hsize_t>& dims,
                  hid_t file_type, hid_t mem_type, const std::string& unit) {
  Silence();
  const hsize_t total = std::accumulate(dims.begin(), dims.end(), hsize_t{1}, std::multiplies<>());
  HOPPER_CHECK(total == count) << path << ": dims do not match data size " << count;
  Space space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr));
  Plist lcpl(CreateLinkPlist());
  Obj ds(H5Dcreate2(file, path.c_str(), file_type, space.id, lcpl.id, H5P_DEFAULT, H5P_DEFAULT));
  if (ds.id < 0) Fail(file, fmt::format("cannot create dataset {}", path));
  if (count > 0 && H5Dwrite(ds.id, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
    Fail(file, fmt::format("cannot write dataset {}", path));
  if (!unit.empty()) H5SetAttribute(file, path, "unit", unit);
}

template <typename T>
std::vector<T> ReadDataset(hid_t file, const std::string& path, hid_t mem_type, std::vector<hsize_t>* dims) {
  Silence();
  Obj ds(H5Dopen2(file, path.c_str(), H5P_DEFAULT));
  if (ds.id < 0) Fail(file, fmt::format("no dataset {}", path));
  Space space(H5Dget_space(ds.id));
  const int rank = H5Sget_simple_extent_ndims(space.id);
  std::vector<hsize_t> d(static_cast<std::size_t>(std::max(rank, 0)));
  H5Sget_simple_extent_dims(space.id, d.data(), nullptr);
  const hsize_t total = std::accumulate(d.begin(), d.end(), hsize_t{1}, std::multiplies<>());
  std::vector<T> out(total);
  if (total > 0 && H5Dread(ds.id, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0)
    Fail(file, fmt::format("cannot read dataset {}", path));
  if (dims) *dims = d;
  return out;
}

Attr OpenOrCreateAttr(hid_t file, const std::string& object, const std::string& name, hid_t type, hid_t space, Obj& obj) {
  if (H5Aexists(obj.id, name.c_str()) > 0) H5Adelete(obj.id, name.c_str());
  Attr a(H5Acreate2(obj.id, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT));
  if (a.id < 0) Fail(file, fmt::format("cannot create attribute {} on {}", name, object));
  return a;
}

}  // namespace

H5File H5File::Create(const std::string& path) {
  Silence();
  hid_t id = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (id < 0) throw InputError(fmt::format("{}: cannot create HDF5 file", path));
  return H5File(id, path);
}

H5File H5File::OpenRead(const std::string& path) {
  Silence();
  if (!std::filesystem::exists(path)) throw InputError(fmt::format("{}: no such file", path));
  if (H5Fis_hdf5(path.c_str()) <= 0) throw InputError(fmt::format("{}: not an HDF5 file", path));
  hid_t id = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (id < 0) throw InputError(fmt::format("{}: cannot open HDF5 file", path));
  return H5File(id, path);
}

H5File::H5File(H5File&& other) noexcept : id_(other.id_), path_(std::move(other.path_)) { other.id_ = -1; }
H5File& H5File::operator=(H5File&& other) noexcept {
  if (this != &other) {
    if (id_ >= 0) H5Fclose(id_);
    id_ = other.id_;
    path_ = std::move(other.path_);
    other.id_ = -1;
  }
  return *this;
}
H5File::~H5File() {
  if (id_ >= 0) H5Fclose(id_);  // failures here have no one to report to (Close() reports them)
  id_ = -1;
}
void H5File::Close() {
  if (id_ < 0) return;
  // Flush first: a full disk shows here. If flushing fails the file is closed all the same
  // (H5F_CLOSE_STRONG semantics are not needed: our objects are closed by then), and HDF5 has
  // nothing left to write at exit.
  const herr_t flushed = H5Fflush(id_, H5F_SCOPE_LOCAL);
  const herr_t closed = H5Fclose(id_);
  id_ = -1;
  if (flushed < 0 || closed < 0)
    throw InputError(fmt::format("{}: HDF5: cannot write the file (disk full or the file system failed)", path_));
}

bool H5Exists(hid_t file, const std::string& path) {
  Silence();
  if (path == "/") return true;
  // Check each component so that a missing parent is not an error.
  std::size_t pos = 0;
  while ((pos = path.find('/', pos + 1)) != std::string::npos) {
    if (H5Lexists(file, path.substr(0, pos).c_str(), H5P_DEFAULT) <= 0) return false;
  }
  return H5Lexists(file, path.c_str(), H5P_DEFAULT) > 0;
}

void H5EnsureGroup(hid_t file, const std::string& path) {
  Silence();
  if (H5Exists(file, path)) return;
  Plist lcpl(CreateLinkPlist());
  Obj g(H5Gcreate2(file, path.c_str(), lcpl.id, H5P_DEFAULT, H5P_DEFAULT));
  if (g.id < 0) Fail(file, fmt::format("cannot create group {}", path));
}

void H5WriteDoubles(hid_t file, const std::string& path, const std::vector<double>& data, const std::vector<hsize_t>& dims,
                    const std::string& unit) {
  WriteDataset(file, path, data.data(), data.size(), dims, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, unit);
}

void H5WriteInts(hid_t file, const std::string& path, const std::vector<std::int64_t>& data, const std::vector<hsize_t>& dims,
                 const std::string& unit) {
  WriteDataset(file, path, data.data(), data.size(), dims, H5T_STD_I64LE, H5T_NATIVE_INT64, unit);
}

void H5WriteStrings(hid_t file, const std::string& path, const std::vector<std::string>& data) {
  Silence();
  std::vector<const char*> ptrs;
  for (const auto& s : data) ptrs.push_back(s.c_str());
  Type type(H5Tcopy(H5T_C_S1));
  H5Tset_size(type.id, H5T_VARIABLE);
  H5Tset_cset(type.id, H5T_CSET_UTF8);
  const hsize_t n = data.size();
  Space space(H5Screate_simple(1, &n, nullptr));
  Plist lcpl(CreateLinkPlist());
  Obj ds(H5Dcreate2(file, path.c_str(), type.id, space.id, lcpl.id, H5P_DEFAULT, H5P_DEFAULT));
  if (ds.id < 0) Fail(file, fmt::format("cannot create dataset {}", path));
  if (n > 0 && H5Dwrite(ds.id, type.id, H5S_ALL, H5S_ALL, H5P_DEFAULT, ptrs.data()) < 0)
    Fail(file, fmt::format("cannot write dataset {}", path));
}

void H5WriteString(hid_t file, const std::string& path, const std::string& value) {
  Silence();
  Type type(H5Tcopy(H5T_C_S1));
  H5Tset_size(type.id, std::max<std::size_t>(value.size(), 1));
  H5Tset_strpad(type.id, H5T_STR_NULLPAD);
  H5Tset_cset(type.id, H5T_CSET_UTF8);
  Space space(H5Screate(H5S_SCALAR));
  Plist lcpl(CreateLinkPlist());
  Obj ds(H5Dcreate2(file, path.c_str(), type.id, space.id, lcpl.id, H5P_DEFAULT, H5P_DEFAULT));
  if (ds.id < 0) Fail(file, fmt::format("cannot create dataset {}", path));
  const std::string padded = value.empty() ? std::string(1, '\0') : value;
  if (H5Dwrite(ds.id, type.id, H5S_ALL, H5S_ALL, H5P_DEFAULT, padded.data()) < 0)
    Fail(file, fmt::format("cannot write dataset {}", path));
}

std::string H5ReadString(hid_t file, const std::string& path) {
  Silence();
  Obj ds(H5Dopen2(file, path.c_str(), H5P_DEFAULT));
  if (ds.id < 0) Fail(file, fmt::format("no dataset {}", path));
  Type type(H5Dget_type(ds.id));
  if (H5Tget_class(type.id) != H5T_STRING || H5Tis_variable_str(type.id) > 0)
    Fail(file, fmt::format("dataset {} is not a fixed-length string", path));
  std::string out(H5Tget_size(type.id), '\0');
  if (H5Dread(ds.id, type.id, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0)
    Fail(file, fmt::format("cannot read dataset {}", path));
  out.resize(std::strlen(out.c_str()));
  return out;
}

std::string ReadProvenanceConfig(hid_t file) {
  if (H5Exists(file, kProvenanceConfigDataset)) return H5ReadString(file, kProvenanceConfigDataset);
  return H5HasAttribute(file, "/", "config") ? H5GetStringAttribute(file, "/", "config") : std::string();
}

std::vector<double> H5ReadDoubles(hid_t file, const std::string& path, std::vector<hsize_t>* dims) {
  return ReadDataset<double>(file, path, H5T_NATIVE_DOUBLE, dims);
}
std::vector<std::int64_t> H5ReadInts(hid_t file, const std::string& path, std::vector<hsize_t>* dims) {
  return ReadDataset<std::int64_t>(file, path, H5T_NATIVE_INT64, dims);
}

void H5SetAttribute(hid_t file, const std::string& object, const std::string& name, const std::string& value) {
  Silence();
  Obj obj(H5Oopen(file, object.c_str(), H5P_DEFAULT));
  if (obj.id < 0) Fail(file, fmt::format("no object {} for attribute {}", object, name));
  Type type(H5Tcopy(H5T_C_S1));
  H5Tset_size(type.id, std::max<std::size_t>(value.size(), 1));
  H5Tset_strpad(type.id, H5T_STR_NULLPAD);
  H5Tset_cset(type.id, H5T_CSET_UTF8);
  Space space(H5Screate(H5S_SCALAR));
  Attr a = OpenOrCreateAttr(file, object, name, type.id, space.id, obj);
  const std::string padded = value.empty() ? std::string(1, '\0') : value;
  if (H5Awrite(a.id, type.id, padded.data()) < 0) Fail(file, fmt::format("cannot write attribute {} on {}", name, object));
}

void H5SetAttribute(hid_t file, const std::string& object, const std::string& name, double value) {
  H5SetAttribute(file, object, name, std::vector<double>{value});
}

void H5SetAttribute(hid_t file, const std::string& object, const std::string& name, std::int64_t value) {
  Silence();
  Obj obj(H5Oopen(file, object.c_str(), H5P_DEFAULT));
  if (obj.id < 0) Fail(file, fmt::format("no object {} for attribute {}", object, name));
  Space space(H5Screate(H5S_SCALAR));
  Attr a = OpenOrCreateAttr(file, object, name, H5T_STD_I64LE, space.id, obj);
  if (H5Awrite(a.id, H5T_NATIVE_INT64, &value) < 0) Fail(file, fmt::format("cannot write attribute {} on {}", name, object));
}

void H5SetAttribute(hid_t file, const std::string& object, const std::string& name, const std::vector<double>& value) {
  Silence();
  Obj obj(H5Oopen(file, object.c_str(), H5P_DEFAULT));
  if (obj.id < 0) Fail(file, fmt::format("no object {} for attribute {}", object, name));
  const hsize_t n = value.size();
  Space space(n == 1 ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &n, nullptr));
  Attr a = OpenOrCreateAttr(file, object, name, H5T_IEEE_F64LE, space.id, obj);
  if (H5Awrite(a.id, H5T_NATIVE_DOUBLE, value.data()) < 0)
    Fail(file, fmt::format("cannot write attribute {} on {}", name, object));
}

bool H5HasAttribute(hid_t file, const std::string& object, const std::string& name) {
  Silence();
  Obj obj(H5Oopen(file, object.c_str(), H5P_DEFAULT));
  if (obj.id < 0) return false;
  return H5Aexists(obj.id, name.c_str()) > 0;
}

std::string H5GetStringAttribute(hid_t file, const std::string& object, const std::string& name) {
  Silence();
  Attr a(H5Aopen_by_name(file, object.c_str(), name.c_str(), H5P_DEFAULT, H5P_DEFAULT));
  if (a.id < 0) Fail(file, fmt::format("no attribute {} on {}", name, object));
  Type type(H5Aget_type(a.id));
  if (H5Tget_class(type.id) != H5T_STRING) Fail(file, fmt::format("attribute {} on {} is not a string", name, object));
  if (H5Tis_variable_str(type.id) > 0) {
    char* s = nullptr;
    Type mem(H5Tcopy(H5T_C_S1));
    H5Tset_size(mem.id, H5T_VARIABLE);
    if (H5Aread(a.id, mem.id, &s) < 0) Fail(file, fmt::format("cannot read attribute {} on {}", name, object));
    std::string out = s ? s : "";
    H5free_memory(s);
    return out;
  }
  const std::size_t size = H5Tget_size(type.id);
  std::string out(size, '\0');
  if (H5Aread(a.id, type.id, out.data()) < 0) Fail(file, fmt::format("cannot read attribute {} on {}", name, object));
  out.resize(std::strlen(out.c_str()));
  return out;
}

double H5GetDoubleAttribute(hid_t file, const std::string& object, const std::string& name) {
  Silence();
  Attr a(H5Aopen_by_name(file, object.c_str(), name.c_str(), H5P_DEFAULT, H5P_DEFAULT));
  if (a.id < 0) Fail(file, fmt::format("no attribute {} on {}", name, object));
  double v = 0;
  if (H5Aread(a.id, H5T_NATIVE_DOUBLE, &v) < 0) Fail(file, fmt::format("cannot read attribute {} on {}", name, object));
  return v;
}

void WriteProvenance(hid_t file, const Provenance& p) {
  H5SetAttribute(file, "/", "tool", p.tool);
  H5SetAttribute(file, "/", "version", p.version);
  H5SetAttribute(file, "/", "git_commit", p.git_commit);
  H5SetAttribute(file, "/", "command", p.command);
  // The scene text can exceed the 64 kB limit of an attribute: it goes to a dataset, and the
  // attribute says where it is.
  H5WriteString(file, kProvenanceConfigDataset, p.config_text);
  H5SetAttribute(file, "/", "config", fmt::format("{} bytes in the dataset {}", p.config_text.size(), kProvenanceConfigDataset));
  H5SetAttribute(file, "/", "config_path", p.config_path);
  H5SetAttribute(file, "/", "seed", static_cast<std::int64_t>(p.seed));
  H5SetAttribute(file, "/", "created_utc", p.created_utc);
  for (const auto& [name, version] : p.libraries) H5SetAttribute(file, "/", "library_" + name, version);
}

H5Appendable::H5Appendable(hid_t file, const std::string& path, const std::vector<hsize_t>& inner_dims,
                           const std::string& unit, bool integer, hsize_t chunk_rows)
    : inner_(inner_dims), path_(path) {
  Silence();
  std::vector<hsize_t> dims{0}, maxdims{H5S_UNLIMITED}, chunk;
  hsize_t row_size = 1;
  for (hsize_t d : inner_dims) {
    dims.push_back(d);
    maxdims.push_back(d);
    row_size *= d;
  }
  if (chunk_rows == 0) chunk_rows = std::max<hsize_t>(1, std::min<hsize_t>(1024, (1 << 16) / std::max<hsize_t>(row_size, 1)));
  chunk.push_back(chunk_rows);
  for (hsize_t d : inner_dims) chunk.push_back(std::max<hsize_t>(d, 1));
  Space space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), maxdims.data()));
  Plist dcpl(H5Pcreate(H5P_DATASET_CREATE));
  H5Pset_chunk(dcpl.id, static_cast<int>(chunk.size()), chunk.data());
  Plist lcpl(CreateLinkPlist());
  dataset_ = H5Dcreate2(file, path.c_str(), integer ? H5T_STD_I64LE : H5T_IEEE_F64LE, space.id, lcpl.id, dcpl.id, H5P_DEFAULT);
  if (dataset_ < 0) Fail(file, fmt::format("cannot create dataset {}", path));
  if (!unit.empty()) H5SetAttribute(file, path, "unit", unit);
}

H5Appendable::~H5Appendable() {
  if (dataset_ >= 0) H5Dclose(dataset_);
}

void H5Appendable::Append(const double* row) { AppendRaw(row, H5T_NATIVE_DOUBLE); }
void H5Appendable::Append(const std::int64_t* row) { AppendRaw(row, H5T_NATIVE_INT64); }

void H5Appendable::AppendRaw(const void* row, hid_t mem_type) {
  std::vector<hsize_t> size{rows_ + 1}, start{rows_}, count{1};
  for (hsize_t d : inner_) {
    size.push_back(d);
    start.push_back(0);
    count.push_back(d);
  }
  if (H5Dset_extent(dataset_, size.data()) < 0) Fail(dataset_, fmt::format("cannot extend {}", path_));
  Space file_space(H5Dget_space(dataset_));
  H5Sselect_hyperslab(file_space.id, H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr);
  Space mem_space(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr));
  if (H5Dwrite(dataset_, mem_type, mem_space.id, file_space.id, H5P_DEFAULT, row) < 0)
    Fail(dataset_, fmt::format("cannot append to {}", path_));
  ++rows_;
}

}  // namespace hopper
