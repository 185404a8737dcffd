// Thin RAII helpers over the HDF5 C API: files, groups, whole datasets with a unit attribute,
// attributes, appendable (chunked, extendible) datasets for streams such as H5MD trajectories,
// and the provenance attributes every output carries. Errors become InputError naming the file
// and the object; HDF5's own error printing is switched off.
//
//   hopper::H5File f = hopper::H5File::Create(out.temp_path());
//   hopper::WriteProvenance(f.id(), provenance);
//   hopper::H5WriteDoubles(f.id(), "/results/Q_grains_per_s", {q}, {1}, "1/s");
//   hopper::H5Appendable pos(f.id(), "/particles/all/position/value", {n, 2});   // shape (t, n, 2)
//   pos.Append(xy.data());
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <string>
#include <vector>

#include "core/provenance.hpp"

namespace hopper {

class H5File {
 public:
  static H5File Create(const std::string& path);    // truncates
  static H5File OpenRead(const std::string& path);  // InputError if missing or not HDF5
  H5File(H5File&& other) noexcept;
  H5File& operator=(H5File&& other) noexcept;
  ~H5File();
  hid_t id() const { return id_; }
  const std::string& path() const { return path_; }
  // Flushes and closes; InputError naming the file when that fails (a full disk). The destructor
  // closes without reporting.
  void Close();

 private:
  H5File(hid_t id, std::string path) : id_(id), path_(std::move(path)) {}
  hid_t id_ = -1;
  std::string path_;
};

// Creates the group and any missing parents ("/a/b/c"); returns nothing (reopen by path).
void H5EnsureGroup(hid_t file, const std::string& path);
bool H5Exists(hid_t file, const std::string& path);

// Whole datasets. `dims` multiply to data.size(); `unit` becomes the attribute "unit" (skipped if empty).
void H5WriteDoubles(hid_t file, const std::string& path, const std::vector<double>& data,
                    const std::vector<hsize_t>& dims, const std::string& unit);
void H5WriteInts(hid_t file, const std::string& path, const std::vector<std::int64_t>& data,
                 const std::vector<hsize_t>& dims, const std::string& unit = "");
void H5WriteStrings(hid_t file, const std::string& path, const std::vector<std::string>& data);
// One text of any length as a scalar fixed-length string dataset, and its reading.
void H5WriteString(hid_t file, const std::string& path, const std::string& value);
// GROUP/NAME, with one '/' between them whether or not GROUP ends with one.
inline std::string H5Path(const std::string& group, const std::string& name) {
  return !group.empty() && group.back() == '/' ? group + name : group + "/" + name;
}
std::string H5ReadString(hid_t file, const std::string& path);
std::vector<double> H5ReadDoubles(hid_t file, const std::string& path, std::vector<hsize_t>* dims = nullptr);
std::vector<std::int64_t> H5ReadInts(hid_t file, const std::string& path, std::vector<hsize_t>* dims = nullptr);

// Attributes on an object given by path ("/" for the file root).
void H5SetAttribute(hid_t file, const std::string& object, const std::string& name, const std::string& value);
void H5SetAttribute(hid_t file, const std::string& object, const std::string& name, double value);
void H5SetAttribute(hid_t file, const std::string& object, const std::string& name, std::int64_t value);
void H5SetAttribute(hid_t file, const std::string& object, const std::string& name, const std::vector<double>& value);
std::string H5GetStringAttribute(hid_t file, const std::string& object, const std::string& name);
double H5GetDoubleAttribute(hid_t file, const std::string& object, const std::string& name);
bool H5HasAttribute(hid_t file, const std::string& object, const std::string& name);

// Root attributes: tool, version, git_commit, command, config_path, seed, created_utc, and one
// "library_<name>" attribute per library; the full config text in the dataset /provenance/config
// (attributes are limited to 64 kB) and the attribute config saying so ("N bytes in the dataset
// /provenance/config").
inline constexpr const char* kProvenanceConfigDataset = "/provenance/config";
void WriteProvenance(hid_t file, const Provenance& p);
// The config text of a file written by WriteProvenance (older files: the config attribute).
std::string ReadProvenanceConfig(hid_t file);

// A dataset of shape (n_rows, inner...) grown one row at a time (chunked along the first axis).
// Type is double or int64 (`integer`).
class H5Appendable {
 public:
  H5Appendable(hid_t file, const std::string& path, const std::vector<hsize_t>& inner_dims,
               const std::string& unit = "", bool integer = false, hsize_t chunk_rows = 0);
  ~H5Appendable();
  H5Appendable(const H5Appendable&) = delete;
  H5Appendable& operator=(const H5Appendable&) = delete;
  // Appends one row of prod(inner_dims) values.
  void Append(const double* row);
  void Append(const std::int64_t* row);
  hsize_t rows() const { return rows_; }

 private:
  void AppendRaw(const void* row, hid_t mem_type);
  hid_t dataset_ = -1;
  std::vector<hsize_t> inner_;
  hsize_t rows_ = 0;
  std::string path_;
};

}  // namespace hopper
