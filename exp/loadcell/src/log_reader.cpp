// Reading load-cell logs (see log_reader.hpp): tokenising, unit parsing, validation, gap count.
// Every rejected input names the file, the line, the column, the value and what was expected.
#include "exp/loadcell/log_reader.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string_view>
#include <thread>

#include "core/csv_read.hpp"
#include "core/error.hpp"
#include "core/log.hpp"

namespace hopper::loadcell {
namespace {

std::string LowerLogText(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// A field or header cell without blanks at either end and without one pair of enclosing quotes
// ("12.5" or '12.5').
std::string_view UnquoteLogField(std::string_view s) {
  s = TrimBlanks(s);
  if (s.size() >= 2 && ((s.front() == '"' && s.back() == '"') || (s.front() == '\'' && s.back() == '\''))) {
    s.remove_prefix(1);
    s.remove_suffix(1);
  }
  return s;
}

// Splits one line into fields (views into `line`).
void SplitLogFields(std::string_view line, char delimiter, std::vector<std::string_view>* fields) {
  fields->clear();
  if (delimiter == ' ') {
    std::size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
      if (i >= line.size()) break;
      std::size_t j = i;
      while (j < line.size() && line[j] != ' ' && line[j] != '\t') ++j;
      fields->push_back(UnquoteLogField(line.substr(i, j - i)));
      i = j;
    }
    return;
  }
  std::size_t start = 0;
  while (true) {
    const std::size_t pos = line.find(delimiter, start);
    if (pos == std::string_view::npos) {
      fields->push_back(UnquoteLogField(line.substr(start)));
      return;
    }
    fields->push_back(UnquoteLogField(line.substr(start, pos - start)));
    start = pos + 1;
  }
}

bool IsLogCommentOrBlank(std::string_view line) {
  std::string_view t = UnquoteLogField(line);
  return t.empty() || t.front() == '#';
}

char DetectLogDelimiter(std::string_view first_row) {
  if (first_row.find('\t') != std::string_view::npos) return '\t';
  if (first_row.find(';') != std::string_view::npos) return ';';
  if (first_row.find(',') != std::string_view::npos) return ',';
  return ' ';
}

// Parses a number; `decimal` ',' is accepted by mapping it to '.'. Returns false if the whole
// field is not a number.
bool ParseLogNumber(std::string_view field, char decimal, double* value) {
  char buffer[64];
  if (field.size() >= sizeof buffer) return false;
  std::size_t n = 0;
  for (char c : field) {
    if (decimal == ',' && c == ',') c = '.';
    else if (decimal == ',' && c == '.') return false;  // '.' is not the decimal point of this file
    buffer[n++] = c;
  }
  const char* begin = buffer;
  const char* end = buffer + n;
  if (begin != end && *begin == '+') ++begin;
  const auto [ptr, ec] = std::from_chars(begin, end, *value);
  return ec == std::errc() && ptr == end;
}

bool LooksNonFiniteLogValue(std::string_view field) {
  const std::string f = LowerLogText(std::string(field));
  return f == "nan" || f == "-nan" || f == "+nan" || f == "inf" || f == "-inf" || f == "+inf" || f == "infinity" ||
         f == "-infinity" || f == "na" || f == "n/a" || f == "null";
}

struct LogColumn {
  std::size_t index = 0;  // 0-based
  std::string name;       // as in the header, or "column N"
  std::string unit;       // from the header or the option
};

// Resolves a column given by name or number; `kind` is "time" or "mass" for messages.
LogColumn ResolveLogColumn(const std::string& source, std::int64_t header_line, const std::vector<std::string>& header,
                     const std::string& requested, const std::vector<std::string>& default_names, bool has_header,
                     std::size_t default_number, const char* kind, const char* option) {
  LogColumn c;
  auto list_columns = [&] {
    std::string s;
    for (std::size_t i = 0; i < header.size(); ++i) s += (i ? ", " : "") + fmt::format("\"{}\"", header[i]);
    return s;
  };
  if (!requested.empty() && std::all_of(requested.begin(), requested.end(), [](char ch) { return std::isdigit(static_cast<unsigned char>(ch)); })) {
    const long number = std::stol(requested);
    if (number < 1) throw InputError(fmt::format("{} {} = {} violates column number >= 1", option, kind, requested));
    c.index = static_cast<std::size_t>(number - 1);
    if (has_header) {
      if (c.index >= header.size())
        throw InputError(fmt::format("{}:{}: {} {} asks for column {} but the header has {} columns ({})", source,
                                     header_line, option, kind, number, header.size(), list_columns()));
      c.name = header[c.index];
    } else {
      c.name = fmt::format("column {}", number);
    }
  } else if (!has_header) {
    if (!requested.empty())
      throw InputError(fmt::format("{} \"{}\": a file without a header needs a column number (1 = first)", option, requested));
    c.index = default_number - 1;
    c.name = fmt::format("column {}", default_number);
  } else {
    bool found = false;
    for (std::size_t i = 0; i < header.size() && !found; ++i) {
      std::string base, unit;
      SplitNameAndUnit(header[i], &base, &unit);
      const std::string lb = LowerLogText(base);
      if (!requested.empty()) {
        found = LowerLogText(header[i]) == LowerLogText(requested) || lb == LowerLogText(requested);
      } else {
        found = std::find(default_names.begin(), default_names.end(), lb) != default_names.end();
      }
      if (found) c.index = i;
    }
    if (!found) {
      if (requested.empty())
        throw InputError(fmt::format("{}:{}: no {} column found among {} (name one with {})", source, header_line, kind,
                                     list_columns(), option));
      throw InputError(fmt::format("{}:{}: {} {} = \"{}\" is not a column of the header ({})", source, header_line,
                                   option, kind, requested, list_columns()));
    }
    c.name = header[c.index];
  }
  if (has_header) {
    std::string base;
    SplitNameAndUnit(c.name, &base, &c.unit);
  }
  return c;
}

}  // namespace

bool TimeUnitToSeconds(const std::string& unit, double* seconds) {
  const std::string u = LowerLogText(unit);
  if (u == "s" || u == "sec" || u == "secs" || u == "second" || u == "seconds") *seconds = 1.0;
  else if (u == "ms" || u == "msec" || u == "millisecond" || u == "milliseconds") *seconds = 1e-3;
  else if (u == "us" || u == "\xC2\xB5s" || u == "\xCE\xBCs" || u == "microsecond" || u == "microseconds") *seconds = 1e-6;
  else if (u == "min" || u == "minute" || u == "minutes") *seconds = 60.0;
  else return false;
  return true;
}

bool MassUnitToKilograms(const std::string& unit, double gravity_m_s2, double* kilograms) {
  const std::string u = LowerLogText(unit);
  if (u == "g" || u == "gram" || u == "grams") *kilograms = 1e-3;
  else if (u == "kg" || u == "kilogram" || u == "kilograms") *kilograms = 1.0;
  else if (u == "mg" || u == "milligram" || u == "milligrams") *kilograms = 1e-6;
  else if (u == "n" || u == "newton" || u == "newtons") *kilograms = 1.0 / gravity_m_s2;
  else if (u == "mn" || u == "millinewton" || u == "millinewtons") *kilograms = 1e-3 / gravity_m_s2;
  else return false;
  return true;
}

void SplitNameAndUnit(const std::string& name, std::string* base, std::string* unit) {
  const std::string n(UnquoteLogField(name));
  auto known = [](const std::string& u) {
    double f;
    return TimeUnitToSeconds(u, &f) || MassUnitToKilograms(u, kStandardGravity_m_s2, &f);
  };
  for (const auto& [open, close] : {std::pair{'[', ']'}, std::pair{'(', ')'}}) {
    const std::size_t a = n.rfind(open);
    if (a != std::string::npos && !n.empty() && n.back() == close) {
      *base = std::string(UnquoteLogField(std::string_view(n).substr(0, a)));
      *unit = std::string(UnquoteLogField(std::string_view(n).substr(a + 1, n.size() - a - 2)));
      return;
    }
  }
  const std::size_t slash = n.rfind('/');
  if (slash != std::string::npos && slash + 1 < n.size()) {
    *base = std::string(UnquoteLogField(std::string_view(n).substr(0, slash)));
    *unit = std::string(UnquoteLogField(std::string_view(n).substr(slash + 1)));
    return;
  }
  const std::size_t underscore = n.rfind('_');
  if (underscore != std::string::npos && underscore + 1 < n.size() && known(n.substr(underscore + 1))) {
    *base = n.substr(0, underscore);
    *unit = n.substr(underscore + 1);
    return;
  }
  *base = n;
  unit->clear();
}

bool ReadOptions::Validate(std::string* why) const {
  if (delimiter != 0 && delimiter != ',' && delimiter != ';' && delimiter != '\t' && delimiter != ' ') {
    *why = fmt::format("delimiter '{}' is not one of ',' ';' tab blank", delimiter);
    return false;
  }
  if (decimal != 0 && decimal != '.' && decimal != ',') {
    *why = fmt::format("decimal separator '{}' is not one of '.' ','", decimal);
    return false;
  }
  if (decimal == ',' && delimiter == ',') {
    *why = "decimal separator ',' needs a delimiter other than ','";
    return false;
  }
  double f;
  if (!time_unit.empty() && !TimeUnitToSeconds(time_unit, &f)) {
    *why = fmt::format("time unit \"{}\" is not one of s, ms, us, min", time_unit);
    return false;
  }
  if (!mass_unit.empty() && !MassUnitToKilograms(mass_unit, kStandardGravity_m_s2, &f)) {
    *why = fmt::format("mass unit \"{}\" is not one of g, kg, mg, N, mN", mass_unit);
    return false;
  }
  if (!(gravity_m_s2 > 0.0) || !std::isfinite(gravity_m_s2)) {
    *why = fmt::format("gravity_m_s2 = {} violates gravity_m_s2 > 0", gravity_m_s2);
    return false;
  }
  if (min_samples < 3) {
    *why = fmt::format("min_samples = {} violates min_samples >= 3", min_samples);
    return false;
  }
  return true;
}

bool FollowOptions::Validate(std::string* why) const {
  if (!(std::isfinite(idle_s) && idle_s > 0.0)) {
    *why = fmt::format("follow idle time {} s violates > 0", idle_s);
    return false;
  }
  if (!(std::isfinite(poll_s) && poll_s > 0.0 && poll_s <= idle_s)) {
    *why = fmt::format("follow poll interval {} s violates 0 < poll <= idle time {} s", poll_s, idle_s);
    return false;
  }
  if (!(timeout_s >= 0.0)) {
    *why = fmt::format("follow timeout {} s violates >= 0", timeout_s);
    return false;
  }
  return true;
}

FollowReport FollowLogsUntilIdle(const std::vector<std::string>& paths, const FollowOptions& options) {
  std::string why;
  if (!options.Validate(&why)) throw InputError("--follow: " + why);
  using Clock = std::chrono::steady_clock;
  struct State {
    std::uintmax_t size = 0;
    std::filesystem::file_time_type mtime;
    Clock::time_point changed;
  };
  auto look = [](const std::string& path, State* s) {
    std::error_code ec;
    const std::uintmax_t size = std::filesystem::file_size(path, ec);
    if (ec) throw InputError(fmt::format("{}: cannot follow the load-cell log: {}", path, ec.message()));
    const auto mtime = std::filesystem::last_write_time(path, ec);
    if (ec) throw InputError(fmt::format("{}: cannot follow the load-cell log: {}", path, ec.message()));
    const bool changed = size != s->size || mtime != s->mtime;
    s->size = size;
    s->mtime = mtime;
    return changed;
  };
  const Clock::time_point start = Clock::now();
  std::vector<State> states(paths.size());
  for (std::size_t k = 0; k < paths.size(); ++k) {
    look(paths[k], &states[k]);
    states[k].changed = start;
  }
  FollowReport report;
  const auto seconds = [](Clock::duration d) { return std::chrono::duration<double>(d).count(); };
  for (;;) {
    const Clock::time_point now = Clock::now();
    double idle = std::numeric_limits<double>::infinity();
    std::size_t busiest = 0;
    for (std::size_t k = 0; k < paths.size(); ++k) {
      if (look(paths[k], &states[k])) {
        states[k].changed = now;
        ++report.changes;
        LogDebug("{}: {} bytes, still growing", paths[k], states[k].size);
      }
      const double quiet = seconds(now - states[k].changed);
      if (quiet < idle) idle = quiet, busiest = k;
    }
    if (idle >= options.idle_s) break;
    if (options.timeout_s > 0.0 && seconds(now - start) > options.timeout_s)
      throw InputError(fmt::format("{}: still changing after --follow-timeout-s {} s (last change {:.3g} s ago)",
                                   paths[busiest], options.timeout_s, idle));
    std::this_thread::sleep_for(std::chrono::duration<double>(std::min(options.poll_s, options.idle_s - idle)));
  }
  report.waited_s = seconds(Clock::now() - start);
  for (const State& s : states) report.bytes.push_back(s.size);
  return report;
}

LoadcellLog ReadLoadcellLog(const std::string& path, const ReadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(fmt::format("{}: cannot open the load-cell log for reading", path));
  if (options.header_only) {
    // The header and the first rows (for the delimiter and decimal separator) are enough.
    std::string head(64 * 1024, '\0');
    in.read(head.data(), static_cast<std::streamsize>(head.size()));
    head.resize(static_cast<std::size_t>(in.gcount()));
    const std::size_t last_nl = head.rfind('\n');
    if (in.gcount() == 64 * 1024 && last_nl != std::string::npos) head.resize(last_nl + 1);
    return ParseLoadcellLog(head, path, options);
  }
  std::stringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw InputError(fmt::format("{}: read error", path));
  return ParseLoadcellLog(ss.str(), path, options);
}

namespace {

// The steps of ParseLoadcellLog, in their order.

// Removes a UTF-8 byte-order mark, and a last line without a line end: that line was cut while
// the logger wrote it (it stopped, or is still writing), so it is not read, even when what is
// there parses ("12.340,1" may be the start of "12.340,153"). A complete log ends every row with
// a line end. Returns the number of the line dropped, 0 if none.
std::int64_t StripLogBomAndCutLine(std::string_view* all, const std::string& source) {
  if (all->size() >= 3 && static_cast<unsigned char>((*all)[0]) == 0xEF && static_cast<unsigned char>((*all)[1]) == 0xBB &&
      static_cast<unsigned char>((*all)[2]) == 0xBF)
    all->remove_prefix(3);
  const std::size_t last_nl = all->rfind('\n');
  if (last_nl == std::string_view::npos || last_nl + 1 >= all->size() || IsLogCommentOrBlank(all->substr(last_nl + 1))) return 0;
  const std::int64_t incomplete_line = 1 + static_cast<std::int64_t>(std::count(all->begin(), all->begin() + last_nl + 1, '\n'));
  LogWarning("{}:{}: the last line has no line end (the logger stopped, or is still writing, in the middle of "
             "it): \"{}\" is not read; the log is read up to line {}",
             source, incomplete_line, all->substr(last_nl + 1, 40), incomplete_line - 1);
  *all = all->substr(0, last_nl + 1);
  return incomplete_line;
}

// Iterates over the content lines (not comments, not blank) with their 1-based numbers.
struct LogLineCursor {
  std::string_view all;
  std::size_t pos = 0;
  std::int64_t number = 0;
  bool Next(std::string_view* line) {
    while (pos < all.size()) {
      std::size_t end = all.find('\n', pos);
      if (end == std::string_view::npos) end = all.size();
      std::string_view l = all.substr(pos, end - pos);
      if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
      ++number;
      pos = end + 1;
      if (!IsLogCommentOrBlank(l)) {
        *line = l;
        return true;
      }
    }
    return false;
  }
};

// Pass 1: the delimiter from the first content row, the decimal separator from the first 20
// data rows (',' in a field of a file not delimited by ',') — unless the options give them.
void DetectLogSeparators(std::string_view all, const ReadOptions& options, char* delimiter, char* decimal) {
  *delimiter = options.delimiter;
  *decimal = options.decimal;
  LogLineCursor cursor{all};
  std::string_view line;
  std::vector<std::string_view> fields;
  int data_rows = 0;
  bool first = true;
  bool saw_comma = false;
  while (cursor.Next(&line)) {
    if (*delimiter == 0) *delimiter = DetectLogDelimiter(line);
    if (first && options.has_header) {
      first = false;
      continue;
    }
    first = false;
    SplitLogFields(line, *delimiter, &fields);
    for (std::string_view f : fields)
      if (f.find(',') != std::string_view::npos) saw_comma = true;
    if (++data_rows >= 20) break;
  }
  if (*delimiter == 0) *delimiter = ',';
  if (*decimal == 0) *decimal = (*delimiter != ',' && saw_comma) ? ',' : '.';
}

// The time and mass columns of a log and the factors to seconds and kilograms.
struct LogColumns {
  LogColumn time, mass;
  double time_factor = 0.0, mass_factor = 0.0;
};

// A unit option may supply a unit the header does not declare (or spells in a way not
// understood), never contradict one it declares.
void ApplyLogUnitOption(const std::string& source, std::int64_t header_line, const ReadOptions& options, LogColumn* col,
                        const std::string& option_unit, const char* option, bool is_time) {
  if (option_unit.empty()) return;
  if (!col->unit.empty()) {
    double header_factor = 0.0, option_factor = 0.0;
    const bool header_known = is_time ? TimeUnitToSeconds(col->unit, &header_factor)
                                      : MassUnitToKilograms(col->unit, options.gravity_m_s2, &header_factor);
    const bool option_known = is_time ? TimeUnitToSeconds(option_unit, &option_factor)
                                      : MassUnitToKilograms(option_unit, options.gravity_m_s2, &option_factor);
    if (header_known && option_known && std::abs(header_factor - option_factor) > 1e-12 * header_factor)
      throw InputError(fmt::format("{}:{}: {} {} contradicts the unit \"{}\" that column \"{}\" declares in the "
                                   "header (drop the option, or correct the header)",
                                   source, header_line, option, option_unit, col->unit, col->name));
    if (!header_known)
      LogWarning("{}:{}: column \"{}\": header unit \"{}\" is not understood; using {} {}", source, header_line, col->name,
                 col->unit, option, option_unit);
  }
  col->unit = option_unit;
}

// The time and mass columns from the header (or the options), with their units and factors.
LogColumns ResolveLogColumns(const std::string& source, std::int64_t header_line, const std::vector<std::string>& header,
                             const ReadOptions& options) {
  const std::vector<std::string> time_names = {"time", "t", "timestamp", "elapsed", "elapsed_time"};
  const std::vector<std::string> mass_names = {"mass", "weight", "m", "load", "force", "f", "reading"};
  LogColumns c;
  c.time = ResolveLogColumn(source, header_line, header, options.time_column, time_names, options.has_header, 1, "time",
                            "--time-col");
  c.mass = ResolveLogColumn(source, header_line, header, options.mass_column, mass_names, options.has_header, 2, "mass",
                            "--mass-col");
  if (c.time.index == c.mass.index)
    throw InputError(fmt::format("{}:{}: the time and mass columns are the same column ({})", source, header_line, c.time.name));
  ApplyLogUnitOption(source, header_line, options, &c.time, options.time_unit, "--time-unit", true);
  ApplyLogUnitOption(source, header_line, options, &c.mass, options.mass_unit, "--mass-unit", false);
  if (c.time.unit.empty())
    throw InputError(fmt::format("{}:{}: time column \"{}\" declares no unit (expected e.g. time_s, \"t [ms]\" or --time-unit s|ms|min)",
                                 source, header_line, c.time.name));
  if (c.mass.unit.empty())
    throw InputError(fmt::format("{}:{}: mass column \"{}\" declares no unit (expected e.g. mass_g, \"mass [kg]\", force_N or --mass-unit g|kg|mg|N)",
                                 source, header_line, c.mass.name));
  if (!TimeUnitToSeconds(c.time.unit, &c.time_factor))
    throw InputError(fmt::format("{}:{}: time column \"{}\": unit \"{}\" is not one of s, ms, us, min", source, header_line,
                                 c.time.name, c.time.unit));
  if (!MassUnitToKilograms(c.mass.unit, options.gravity_m_s2, &c.mass_factor))
    throw InputError(fmt::format("{}:{}: mass column \"{}\": unit \"{}\" is not one of g, kg, mg, N, mN", source, header_line,
                                 c.mass.name, c.mass.unit));
  return c;
}

// Pass 2, per data row: the two fields, converted to SI, checked (a number, finite, time
// increasing strictly) and appended to the log.
class LogRowReader {
 public:
  LogRowReader(const std::string& source, char delimiter, char decimal, const LogColumns& columns, LoadcellLog* log)
      : source_(source), delimiter_(delimiter), decimal_(decimal), c_(columns), log_(log),
        need_(std::max(columns.time.index, columns.mass.index) + 1) {}

  void Add(std::string_view row, std::int64_t ln) {
    SplitLogFields(row, delimiter_, &fields_);
    if (fields_.size() < need_) {
      const LogColumn& missing = fields_.size() <= c_.time.index ? c_.time : c_.mass;
      throw InputError(fmt::format("{}:{}: {} field(s), but column \"{}\" is number {} (delimiter {})", source_, ln,
                                   fields_.size(), missing.name, missing.index + 1, CsvDelimiterName(delimiter_)));
    }
    const double t = Number(fields_[c_.time.index], c_.time, ln) * c_.time_factor;
    const double m = Number(fields_[c_.mass.index], c_.mass, ln) * c_.mass_factor;
    if (!log_->time_s.empty()) {
      const double previous = log_->time_s.back();
      if (t == previous)
        throw InputError(fmt::format("{}:{}: column \"{}\": time stamp {} repeats line {} (time must increase strictly)",
                                     source_, ln, c_.time.name, fields_[c_.time.index], log_->line.back()));
      if (t < previous)
        throw InputError(fmt::format("{}:{}: column \"{}\": time stamp {} is earlier than line {} (time must increase strictly)",
                                     source_, ln, c_.time.name, fields_[c_.time.index], log_->line.back()));
    }
    log_->time_s.push_back(t);
    log_->mass_kg.push_back(m);
    log_->line.push_back(ln);
  }

 private:
  double Number(std::string_view field, const LogColumn& col, std::int64_t ln) const {
    if (field.empty())
      throw InputError(fmt::format("{}:{}: column \"{}\": empty value (expected a number)", source_, ln, col.name));
    double v;
    if (!ParseLogNumber(field, decimal_, &v)) {
      if (LooksNonFiniteLogValue(field))
        throw InputError(fmt::format("{}:{}: column \"{}\": \"{}\" is not a finite number", source_, ln, col.name, field));
      throw InputError(fmt::format("{}:{}: column \"{}\": \"{}\" is not a number (decimal point is '{}', delimiter {})",
                                   source_, ln, col.name, field, decimal_, CsvDelimiterName(delimiter_)));
    }
    if (!std::isfinite(v))
      throw InputError(fmt::format("{}:{}: column \"{}\": \"{}\" is not a finite number", source_, ln, col.name, field));
    return v;
  }

  const std::string& source_;
  const char delimiter_, decimal_;
  const LogColumns& c_;
  LoadcellLog* log_;
  const std::size_t need_;
  std::vector<std::string_view> fields_;
};

// Gaps: intervals longer than 1.5 median intervals (dropped samples); needs >= 2 samples.
void CountLogGaps(LoadcellLog* log) {
  std::vector<double> dt(log->size() - 1);
  for (std::size_t i = 1; i < log->size(); ++i) dt[i - 1] = log->time_s[i] - log->time_s[i - 1];
  std::vector<double> sorted = dt;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  log->median_interval_s = sorted[sorted.size() / 2];
  for (double d : dt) {
    if (d > 1.5 * log->median_interval_s) {
      ++log->n_gaps;
      log->n_dropped_samples += std::max<std::int64_t>(1, std::llround(d / log->median_interval_s) - 1);
      log->longest_gap_s = std::max(log->longest_gap_s, d);
    }
  }
}

}  // namespace

LoadcellLog ParseLoadcellLog(const std::string& text, const std::string& source, const ReadOptions& options) {
  std::string why;
  if (!options.Validate(&why)) throw InputError(fmt::format("{}: {}", source, why));
  std::string_view all(text);
  LoadcellLog log;
  log.source = source;
  log.incomplete_last_line = StripLogBomAndCutLine(&all, source);
  // Pre-size: one sample per ~12 bytes is typical.
  log.time_s.reserve(all.size() / 12 + 1);
  log.mass_kg.reserve(all.size() / 12 + 1);
  log.line.reserve(all.size() / 12 + 1);
  DetectLogSeparators(all, options, &log.delimiter, &log.decimal);

  // Pass 2: header, then every data row.
  LogLineCursor cursor{all};
  std::string_view line;
  std::int64_t header_line = 0;
  std::vector<std::string> header;
  if (options.has_header) {
    if (!cursor.Next(&line))
      throw InputError(fmt::format("{}: no header and no data (the file is empty or only comments)", source));
    header_line = cursor.number;
    std::vector<std::string_view> fields;
    SplitLogFields(line, log.delimiter, &fields);
    for (std::string_view f : fields) header.emplace_back(f);
  }
  const LogColumns columns = ResolveLogColumns(source, header_line, header, options);
  log.time_column = columns.time.name;
  log.mass_column = columns.mass.name;
  log.time_unit = columns.time.unit;
  log.mass_unit = columns.mass.unit;
  if (options.header_only) return log;
  LogRowReader rows(source, log.delimiter, log.decimal, columns, &log);
  while (cursor.Next(&line)) rows.Add(line, cursor.number);

  if (log.time_s.size() < static_cast<std::size_t>(options.min_samples))
    throw InputError(fmt::format("{}: {} samples, expected at least {} (too few samples to measure a flow rate)", source,
                                 log.time_s.size(), options.min_samples));
  CountLogGaps(&log);
  if (log.n_gaps > 0)
    LogWarning("{}: {} gap(s) in the time stamps, about {} dropped sample(s) (median interval {:.4g} s, longest gap {:.4g} s)",
               source, log.n_gaps, log.n_dropped_samples, log.median_interval_s, log.longest_gap_s);
  return log;
}

}  // namespace hopper::loadcell
