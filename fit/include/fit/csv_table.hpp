// Reading the numeric CSV tables that `hopper fit` takes (the campaign table of `hopper rate`,
// a simulated sweep, any table whose columns are chosen by name): '#' comment lines first, then
// one header row, then data rows. Cells may be double-quoted ("a,b"). Every error names the file,
// the line, the column and the value found, and what was expected:
//   campaign.csv:7: column "Q_grains_per_s": "4O1.2" is not a number
//
//   hopper::fit::CsvTable t = hopper::fit::ReadCsvTable("campaign.csv");
//   int col = t.Column("D_mm");                  // InputError listing the columns if absent
//   double d = t.Number(row, col);               // InputError naming file:line:column:value
#pragma once

#include <string>
#include <vector>

namespace hopper::fit {

struct CsvTable {
  std::string path;
  std::vector<std::string> comments;           // '#' lines without the '#'
  std::vector<std::string> columns;
  std::vector<std::vector<std::string>> rows;  // trimmed cells
  std::vector<int> lines;                      // 1-based file line of each row

  int Column(const std::string& name) const;         // throws InputError if absent
  bool HasColumn(const std::string& name) const;
  bool IsEmpty(int row, int column) const;           // "", "nan", "NaN", "NA"
  double Number(int row, int column) const;          // throws InputError if not a finite number
};

// Throws InputError if the file is missing or unreadable, has no header, or a row has a
// different number of cells than the header.
CsvTable ReadCsvTable(const std::string& path);
// The same from text already in memory (`name` stands for the path in messages).
CsvTable ParseCsvTable(const std::string& text, const std::string& name);

}  // namespace hopper::fit
