#include "core/output.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "core/error.hpp"

namespace hopper {

void CheckOutputWritable(const std::string& path, bool force) {
  std::error_code ec;
  if (!force && std::filesystem::exists(path, ec))
    throw InputError(fmt::format("{}: output exists already; use --force to overwrite it", path));
  if (std::filesystem::is_directory(path, ec))
    throw InputError(fmt::format("{}: output path is a directory, expected a file name", path));
}

void CreateParentDirectories(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  if (parent.empty()) return;
  std::error_code ec;
  std::filesystem::create_directories(parent, ec);
  if (ec) throw InputError(fmt::format("{}: cannot create directory {}: {}", path, parent.string(), ec.message()));
}

AtomicOutput::AtomicOutput(std::string path, bool force) : path_(std::move(path)) {
  CheckOutputWritable(path_, force);
  CreateParentDirectories(path_);
  const std::filesystem::path p(path_);
  temp_path_ = (p.parent_path() / ("." + p.filename().string() + fmt::format(".tmp-{}", ::getpid()))).string();
}

AtomicOutput::~AtomicOutput() {
  if (!committed_) std::remove(temp_path_.c_str());
}

void AtomicOutput::Commit() {
  std::error_code ec;
  std::filesystem::rename(temp_path_, path_, ec);
  if (ec) throw InputError(fmt::format("{}: cannot rename {} into place: {}", path_, temp_path_, ec.message()));
  committed_ = true;
}

void WriteTextAtomic(const std::string& path, const std::string& text, bool force) {
  AtomicOutput out(path, force);
  {
    std::ofstream f(out.temp_path(), std::ios::binary);
    if (!f) throw InputError(fmt::format("{}: cannot open for writing", out.temp_path()));
    f << text;
    f.flush();
    if (!f) throw InputError(fmt::format("{}: write failed (disk full?)", out.temp_path()));
  }
  out.Commit();
}

void WriteJsonAtomic(const std::string& path, const nlohmann::json& value, bool force) {
  WriteTextAtomic(path, value.dump(2) + "\n", force);
}

std::string CsvNumber(double value) { return fmt::format("{:.10g}", value); }

void WriteCsvAtomic(const std::string& path, const CsvTable& table, bool force) {
  std::string text;
  for (const auto& c : table.comments) text += "# " + c + "\n";
  for (std::size_t i = 0; i < table.columns.size(); ++i) text += (i ? "," : "") + table.columns[i];
  text += "\n";
  for (const auto& row : table.rows) {
    HOPPER_CHECK(row.size() == table.columns.size()) << "row has " << row.size() << " cells";
    for (std::size_t i = 0; i < row.size(); ++i) text += (i ? "," : "") + row[i];
    text += "\n";
  }
  WriteTextAtomic(path, text, force);
}

}  // namespace hopper
