// The CSV reader, its splitter and the delimiter/decimal words (format and error texts in
// core/csv_read.hpp).
#include "core/csv_read.hpp"

#include <fmt/format.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

#include "core/error.hpp"

namespace hopper {
namespace {

std::string JoinCsvColumnNames(const std::vector<std::string>& columns) {
  std::string s;
  for (const auto& c : columns) s += (s.empty() ? "" : ", ") + c;
  return s;
}

}  // namespace

std::vector<std::string> SplitCsvLine(std::string_view line, std::string_view where, char delimiter) {
  std::vector<std::string> cells;
  std::string cell;
  bool quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        cell += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        cell += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == delimiter) {
      cells.emplace_back(TrimBlanks(cell));
      cell.clear();
    } else {
      cell += c;
    }
  }
  if (quoted) throw InputError(fmt::format("{}: unterminated double quote", where));
  cells.emplace_back(TrimBlanks(cell));
  return cells;
}

CsvInput ParseCsvInput(const std::string& text, const std::string& name) {
  CsvInput table;
  table.path = name;
  std::istringstream in(text);
  std::string line;
  int line_number = 0;
  bool have_header = false;
  while (std::getline(in, line)) {
    ++line_number;
    const std::string_view trimmed = TrimBlanks(line);
    if (trimmed.empty()) continue;
    if (trimmed[0] == '#') {
      if (!have_header) table.comments.emplace_back(TrimBlanks(trimmed.substr(1)));
      continue;
    }
    std::vector<std::string> cells = SplitCsvLine(trimmed, fmt::format("{}:{}", name, line_number));
    if (!have_header) {
      table.columns = std::move(cells);
      for (std::size_t i = 0; i < table.columns.size(); ++i) {
        if (table.columns[i].empty())
          throw InputError(fmt::format("{}:{}: header cell {} is empty (expected a column name)", name, line_number,
                                       i + 1));
      }
      table.header_line = line_number;
      have_header = true;
      continue;
    }
    if (cells.size() != table.columns.size())
      throw InputError(fmt::format("{}:{}: {} cells, expected {} as in the header ({})", name, line_number,
                                   cells.size(), table.columns.size(), JoinCsvColumnNames(table.columns)));
    table.rows.push_back(std::move(cells));
    table.lines.push_back(line_number);
  }
  if (!have_header) throw InputError(fmt::format("{}: no header row (expected a CSV table with named columns)", name));
  return table;
}

CsvInput ReadCsvInput(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(fmt::format("{}: cannot open for reading ({})", path, std::strerror(errno)));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw InputError(fmt::format("{}: read error", path));
  return ParseCsvInput(text.str(), path);
}

bool CsvInput::HasColumn(const std::string& name) const {
  for (const auto& c : columns)
    if (c == name) return true;
  return false;
}

int CsvInput::Column(const std::string& name) const {
  for (std::size_t i = 0; i < columns.size(); ++i)
    if (columns[i] == name) return static_cast<int>(i);
  throw InputError(fmt::format("{}: no column \"{}\" (columns are: {})", path, name, JoinCsvColumnNames(columns)));
}

bool CsvInput::IsEmpty(int row, int column) const {
  const std::string& s = rows.at(row).at(column);
  return s.empty() || s == "nan" || s == "NaN" || s == "NA";
}

double CsvInput::Number(int row, int column) const {
  const std::string& s = rows.at(row).at(column);
  char* end = nullptr;
  errno = 0;
  const double value = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size() || errno == ERANGE || !std::isfinite(value)) {
    const bool comma = s.find(',') != std::string::npos;
    throw InputError(fmt::format("{}:{}: column \"{}\": \"{}\" is not a finite number{}", path, lines.at(row),
                                 columns.at(column), s, comma ? " (decimal point is '.')" : ""));
  }
  return value;
}

char CsvDelimiterFromWord(const std::string& word, const std::string& where) {
  if (word == "auto" || word.empty()) return 0;
  if (word == "," || word == "comma") return ',';
  if (word == ";" || word == "semicolon") return ';';
  if (word == "\t" || word == "tab") return '\t';
  if (word == " " || word == "space" || word == "blank") return ' ';
  throw InputError(fmt::format("{} = \"{}\" is not one of: auto, comma, semicolon, tab, space", where, word));
}

char CsvDecimalFromWord(const std::string& word, const std::string& where) {
  if (word == "auto" || word.empty()) return 0;
  if (word == "." || word == "point") return '.';
  if (word == "," || word == "comma") return ',';
  throw InputError(fmt::format("{} = \"{}\" is not one of: auto, point ('.'), comma (',')", where, word));
}

std::string CsvDelimiterName(char delimiter) {
  switch (delimiter) {
    case '\t': return "tab";
    case ' ': return "blanks";
    default: return std::string("'") + delimiter + "'";
  }
}

}  // namespace hopper
