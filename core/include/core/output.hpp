// Safe output files: written under a temporary name beside the target and renamed on success,
// so a crash or an error never leaves a half-written result; an existing result is not
// overwritten unless `force` is set; inputs are never opened for writing.
//
//   hopper::AtomicOutput out("run.h5", force);      // InputError if run.h5 exists and !force
//   WriteMyHdf5(out.temp_path());                   // write everything to the temporary name
//   out.Commit();                                   // rename; without Commit the temp file is removed
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace hopper {

class AtomicOutput {
 public:
  AtomicOutput(std::string path, bool force);
  ~AtomicOutput();  // removes the temporary file if Commit() was not called
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return temp_path_; }
  void Commit();

 private:
  std::string path_;
  std::string temp_path_;
  bool committed_ = false;
};

// Throws InputError when `path` exists and !force (call before starting long work).
void CheckOutputWritable(const std::string& path, bool force);
// Creates the parent directories of `path` if needed.
void CreateParentDirectories(const std::string& path);

void WriteTextAtomic(const std::string& path, const std::string& text, bool force);
void WriteJsonAtomic(const std::string& path, const nlohmann::json& value, bool force);

// A CSV table with '#' comment lines first (units, provenance), then a header row.
struct CsvTable {
  std::vector<std::string> comments;          // written as "# ..." lines
  std::vector<std::string> columns;           // names with units, e.g. "Q_grains_per_s"
  std::vector<std::vector<std::string>> rows;  // already formatted cells
};
void WriteCsvAtomic(const std::string& path, const CsvTable& table, bool force);
// Formats a double with 10 significant digits (round-trip enough for results tables).
std::string CsvNumber(double value);

}  // namespace hopper
