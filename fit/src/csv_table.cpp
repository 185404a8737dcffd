// CSV reading for `hopper fit` (see fit/csv_table.hpp for the format and the error texts).
#include "fit/csv_table.hpp"

#include <fmt/format.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "core/error.hpp"

namespace hopper::fit {

namespace {

std::string Trim(const std::string& s) {
  const auto begin = s.find_first_not_of(" \t\r\n");
  if (begin == std::string::npos) return "";
  const auto end = s.find_last_not_of(" \t\r\n");
  return s.substr(begin, end - begin + 1);
}

// Splits one line at commas outside double quotes; "" inside quotes is a literal quote.
std::vector<std::string> SplitCsvLine(const std::string& line, const std::string& name, int line_number) {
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
    } else if (c == ',') {
      cells.push_back(Trim(cell));
      cell.clear();
    } else {
      cell += c;
    }
  }
  if (quoted) throw InputError(fmt::format("{}:{}: unterminated double quote", name, line_number));
  cells.push_back(Trim(cell));
  return cells;
}

std::string JoinColumns(const std::vector<std::string>& columns) {
  std::string s;
  for (const auto& c : columns) s += (s.empty() ? "" : ", ") + c;
  return s;
}

}  // namespace

CsvTable ParseCsvTable(const std::string& text, const std::string& name) {
  CsvTable table;
  table.path = name;
  std::istringstream in(text);
  std::string line;
  int line_number = 0;
  bool have_header = false;
  while (std::getline(in, line)) {
    ++line_number;
    const std::string trimmed = Trim(line);
    if (trimmed.empty()) continue;
    if (trimmed[0] == '#') {
      if (!have_header) table.comments.push_back(Trim(trimmed.substr(1)));
      continue;
    }
    std::vector<std::string> cells = SplitCsvLine(trimmed, name, line_number);
    if (!have_header) {
      table.columns = std::move(cells);
      for (std::size_t i = 0; i < table.columns.size(); ++i) {
        if (table.columns[i].empty())
          throw InputError(fmt::format("{}:{}: header cell {} is empty (expected a column name)", name, line_number,
                                       i + 1));
      }
      have_header = true;
      continue;
    }
    if (cells.size() != table.columns.size())
      throw InputError(fmt::format("{}:{}: {} cells, expected {} as in the header ({})", name, line_number,
                                   cells.size(), table.columns.size(), JoinColumns(table.columns)));
    table.rows.push_back(std::move(cells));
    table.lines.push_back(line_number);
  }
  if (!have_header) throw InputError(fmt::format("{}: no header row (expected a CSV table with named columns)", name));
  return table;
}

CsvTable ReadCsvTable(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(fmt::format("{}: cannot open for reading ({})", path, std::strerror(errno)));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw InputError(fmt::format("{}: read error", path));
  return ParseCsvTable(text.str(), path);
}

bool CsvTable::HasColumn(const std::string& name) const {
  for (const auto& c : columns)
    if (c == name) return true;
  return false;
}

int CsvTable::Column(const std::string& name) const {
  for (std::size_t i = 0; i < columns.size(); ++i)
    if (columns[i] == name) return static_cast<int>(i);
  throw InputError(fmt::format("{}: no column \"{}\" (columns are: {})", path, name, JoinColumns(columns)));
}

bool CsvTable::IsEmpty(int row, int column) const {
  const std::string& s = rows.at(row).at(column);
  return s.empty() || s == "nan" || s == "NaN" || s == "NA";
}

double CsvTable::Number(int row, int column) const {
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

}  // namespace hopper::fit
