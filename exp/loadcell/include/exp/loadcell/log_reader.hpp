// Load-cell logs: reading a CSV/TSV file of mass (or force) against time into SI columns.
//
// Stage 1 of exp/loadcell (read -> steady window -> flow rate; see docs/loadcell.md).
// Accepted input:
//   - a header row (or ReadOptions::has_header = false and column numbers), '#' comment lines
//     anywhere, a UTF-8 byte-order mark, CRLF line ends, blank lines (also trailing ones);
//   - the delimiter ',', ';', tab or runs of blanks, detected from the first row or given;
//   - the decimal separator '.' or ',' (',' only when the delimiter is not ','), detected or given;
//   - units declared in the header: `time_s`, `t [ms]`, `time (min)`, `mass_g`, `mass [kg]`,
//     `weight/mg`, `force_N` (a force F is converted to the mass F/g, g = gravity_m_s2), or by
//     ReadOptions::time_unit / mass_unit. A column without a unit is an error, never a guess.
//   - a last line without a line end (the logger stopped, or is still writing, mid-line) is not
//     read: the log is read up to its last complete line, with a warning.
//   - a unit option that contradicts a unit the header declares is an error naming both.
// Validation (each an InputError "file:line: ..." naming the column, the value and the rule):
// non-numeric fields, empty fields, NaN/Inf, time stamps that repeat or go backwards, too few
// samples. Gaps (dropped samples: an interval > 1.5 median intervals) are accepted and counted;
// the reader logs one warning with their count, the number of missing samples and the longest gap.
//
//   hopper::loadcell::ReadOptions options;            // header, auto delimiter/decimal/units
//   hopper::loadcell::LoadcellLog log = hopper::loadcell::ReadLoadcellLog("run1.csv", options);
//   // log.time_s[i] in s, log.mass_kg[i] in kg, log.line[i] the 1-based line number in the file
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/units.hpp"

namespace hopper::loadcell {

// Mass against time, SI, in file order (time strictly increasing).
struct LoadcellLog {
  std::string source;                 // file name used in messages
  std::vector<double> time_s;
  std::vector<double> mass_kg;        // force columns already divided by g
  std::vector<std::int64_t> line;     // 1-based line of each sample in `source`
  // How the file was read (recorded in the results).
  std::string time_column, mass_column;  // header names (or "column N")
  std::string time_unit, mass_unit;      // "s"/"ms"/"min", "g"/"kg"/"mg"/"N"
  char delimiter = ',';
  char decimal = '.';
  // Sampling and gaps.
  double median_interval_s = 0.0;
  std::int64_t n_gaps = 0;             // intervals longer than 1.5 median intervals
  std::int64_t n_dropped_samples = 0;  // sum over gaps of round(dt / median) - 1
  double longest_gap_s = 0.0;
  // Line number of a last line without a line end (cut mid-write), which was not read; 0 if none.
  std::int64_t incomplete_last_line = 0;
  std::size_t size() const { return time_s.size(); }
};

struct ReadOptions {
  bool has_header = true;
  // Column by header name (case-insensitive, with or without its unit) or by number (1 = first).
  // Empty: the first column named time/t/timestamp/elapsed, resp. mass/weight/m/load/force/f;
  // without a header, columns 1 and 2.
  std::string time_column;
  std::string mass_column;
  char delimiter = 0;  // ',', ';', '\t', ' ' (runs of blanks); 0 = detect
  char decimal = 0;    // '.', ','; 0 = detect
  // Units for columns whose header declares none; an option that contradicts a declared unit is
  // an InputError naming both (a header unit that is not understood is replaced, with a warning).
  std::string time_unit;  // "s", "ms", "us", "min"; empty = from the header
  std::string mass_unit;  // "g", "kg", "mg", "N", "mN"; empty = from the header
  double gravity_m_s2 = kStandardGravity_m_s2;  // converts a force column to mass (standard gravity, as scales do)
  std::int64_t min_samples = 100;
  // Read only the header (columns and units, checked as above) and return a log without samples:
  // the check of every file of a campaign before any is analysed.
  bool header_only = false;

  // False with a reason ("delimiter '|' is not one of , ; tab space") for invalid settings.
  bool Validate(std::string* why) const;
};

// Reads a log file. Throws InputError (file:line, column, value, rule) for every problem above.
LoadcellLog ReadLoadcellLog(const std::string& path, const ReadOptions& options);
// Same from text in memory; `source` names it in messages.
LoadcellLog ParseLoadcellLog(const std::string& text, const std::string& source, const ReadOptions& options);

// Following logs that are still being written (hopper rate --follow): the files are watched
// (size and modification time, every poll_s) until none has changed for idle_s, so that the
// analysis reads each up to the logger's last complete line. A file that is missing or
// disappears is an InputError; so is one still changing after timeout_s (0: wait as long as it takes).
//   hopper::loadcell::FollowOptions f;  f.idle_s = 5.0;
//   hopper::loadcell::FollowLogsUntilIdle({"run1.csv"}, f);  // then ReadLoadcellLog("run1.csv", ...)
struct FollowOptions {
  double idle_s = 5.0;     // unchanged for this long: the logger has stopped [s]
  double poll_s = 0.25;    // interval between looks [s]
  double timeout_s = 0.0;  // give up after this long (0: never) [s]

  bool Validate(std::string* why) const;
};
struct FollowReport {
  double waited_s = 0.0;              // from the call to the return
  std::vector<std::uintmax_t> bytes;  // final size of each file
  int changes = 0;                    // looks that saw a file change
};
FollowReport FollowLogsUntilIdle(const std::vector<std::string>& paths, const FollowOptions& options);

// Parses "s", "ms", "us", "min" (also sec, seconds, msec, minutes, ...) -> seconds per unit;
// "g", "kg", "mg", "N", "mN" (also grams, newtons, ...) -> mass per unit (N uses g).
// Return false for an unknown spelling.
bool TimeUnitToSeconds(const std::string& unit, double* seconds);
bool MassUnitToKilograms(const std::string& unit, double gravity_m_s2, double* kilograms);

// Splits a header name into its base and unit: "t [ms]" -> ("t", "ms"), "mass_g" -> ("mass", "g"),
// "force (N)" -> ("force", "N"), "weight/kg" -> ("weight", "kg"), "time" -> ("time", "").
// Only known unit spellings are split off a `_` suffix ("flow_rate" stays whole).
void SplitNameAndUnit(const std::string& name, std::string* base, std::string* unit);

}  // namespace hopper::loadcell
