// The tables that `hopper fit` takes (the campaign table of `hopper rate`, a simulated sweep,
// any table whose columns are chosen by name) are read by the project's one CSV reader,
// core/csv_read.hpp (format, quoting and the error texts are described there):
//   campaign.csv:7: column "Q_grains_per_s": "4O1.2" is not a finite number
// These are its names in the fit namespace, for the fit commands and their tests.
//
//   hopper::fit::CsvTable t = hopper::fit::ReadCsvTable("campaign.csv");
//   int col = t.Column("D_mm");                  // InputError listing the columns if absent
//   double d = t.Number(row, col);               // InputError naming file:line:column:value
#pragma once

#include <string>

#include "core/csv_read.hpp"

namespace hopper::fit {

using CsvTable = ::hopper::CsvInput;

inline CsvTable ReadCsvTable(const std::string& path) { return ReadCsvInput(path); }
inline CsvTable ParseCsvTable(const std::string& text, const std::string& name) { return ParseCsvInput(text, name); }

}  // namespace hopper::fit
