// Reading CSV: the one reader of the project's input tables (the campaign table of `hopper rate`
// that `hopper fit` takes, a simulated sweep, the grains CSV of a scene, a load-cell manifest
// in CSV form), its cell splitter and trimming, and the one vocabulary of delimiter and decimal
// words ("comma", "semicolon", "tab", "space", "point", "auto") of the manifests and the command
// line. Writing CSV is core/output.hpp (`CsvTable`, `WriteCsvAtomic`): `CsvTable` is a table to
// write, `CsvInput` (here) a table as read, with the file line of every row.
//
// The format read: '#' comment lines first (kept), then one header row of column names, then
// data rows; blank lines and later '#' lines are skipped; cells are separated by commas and may
// be double-quoted ("a,b"; "" inside quotes is one quote); cells are trimmed of blanks. Every
// error names the file, the line, the column and the value found, and what was expected:
//   campaign.csv:7: column "Q_grains_per_s": "4O1.2" is not a finite number
//
//   hopper::CsvInput t = hopper::ReadCsvInput("campaign.csv");
//   int col = t.Column("D_mm");                  // InputError listing the columns if absent
//   double d = t.Number(row, col);               // InputError naming file:line:column:value
//   char delimiter = hopper::CsvDelimiterFromWord("semicolon", "manifest.toml:4: read.delimiter");
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace hopper {

// `s` without the blanks (space, tab, CR, LF) at either end.
inline std::string_view TrimBlanks(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r' || s.front() == '\n')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r' || s.back() == '\n')) s.remove_suffix(1);
  return s;
}

// Splits one line at `delimiter` outside double quotes; "" inside quotes is a literal quote;
// cells trimmed. "a," gives two cells ("a" and ""). `where` ("file:line") prefixes the error
// of an unterminated quote.
std::vector<std::string> SplitCsvLine(std::string_view line, std::string_view where, char delimiter = ',');

// A CSV table as read (see the top of this file).
struct CsvInput {
  std::string path;
  std::vector<std::string> comments;           // '#' lines before the header, without the '#'
  std::vector<std::string> columns;
  std::vector<std::vector<std::string>> rows;  // trimmed cells
  std::vector<int> lines;                      // 1-based file line of each row
  int header_line = 0;                         // 1-based file line of the header

  int Column(const std::string& name) const;         // throws InputError if absent
  bool HasColumn(const std::string& name) const;
  bool IsEmpty(int row, int column) const;           // "", "nan", "NaN", "NA"
  double Number(int row, int column) const;          // throws InputError if not a finite number
};

// Throws InputError if the file is missing or unreadable, has no header, a header cell is
// empty, or a row has a different number of cells than the header.
CsvInput ReadCsvInput(const std::string& path);
// The same from text already in memory (`name` stands for the path in messages).
CsvInput ParseCsvInput(const std::string& text, const std::string& name);

// The delimiter and decimal-separator words: "comma" or ",", "semicolon" or ";", "tab" or a
// tab, "space", "blank" or " "; decimal "point" or ".", "comma" or ","; "auto" or "" give 0
// (detect from the file). Anything else: InputError "`where` = "word" is not one of: ...".
char CsvDelimiterFromWord(const std::string& word, const std::string& where);
char CsvDecimalFromWord(const std::string& word, const std::string& where);
// A delimiter as messages name it: "tab", "blanks", "','".
std::string CsvDelimiterName(char delimiter);

}  // namespace hopper
