// Campaign processing (see campaign.hpp): manifest reading (TOML and CSV forms, one reader of
// the per-run keys, ReadEntry), per-run analysis with errors kept per file, per-configuration
// statistics (Student t interval, leave-one-out outliers) and the JSON / CSV / HDF5 outputs.
// Units at the boundary: mm, g, g/s, grains/s; SI inside.
#include "exp/loadcell/campaign.hpp"

#include <fmt/format.h>
#include <gsl/gsl_cdf.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <tuple>

#include "core/campaign_columns.hpp"
#include "core/config.hpp"
#include "core/csv_read.hpp"
#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/log.hpp"
#include "core/units.hpp"
#include "core/numbers.hpp"

namespace hopper::loadcell {
namespace {

constexpr double kDefaultDensity_kg_m3 = 7800.0;  // steel beads (the source study's)

std::string ResolvePath(const std::string& manifest_path, const std::string& file) {
  std::filesystem::path p(file);
  if (p.is_absolute()) return p.string();
  return (std::filesystem::path(manifest_path).parent_path() / p).lexically_normal().string();
}

// One manifest entry (a TOML [[run]] table with its [defaults], or a CSV row) as the two forms
// give it to ReadEntry(). The geometry and grain keys are read, checked and converted the same
// way for both forms; what the forms word differently (a missing or non-positive outlet, the
// repeat number, the window) stays with the form.
struct EntryKeys {
  std::string where;  // "manifest.toml:12" / "manifest.csv:4": the location in messages
  std::string file;   // the log file as written in the entry
  // The number under `key` (NaN and *present = false when the entry does not give it); throws
  // the form's InputError for a value that is not a number.
  std::function<double(const std::string& key, bool* present)> number;
  // Throws the form's InputError when outlet_mm is missing or not > 0.
  std::function<void(double outlet_mm, bool present)> check_outlet;
  // Sets c->repeat and c->window_s, checked in the form's words.
  std::function<void(RunConfiguration* c)> repeat_and_window;
  // The entry's time_unit and mass_unit ("" when not given) and where each is written.
  std::string time_unit, mass_unit, time_unit_where, mass_unit_where;
};

// Checks a run's unit words against the reader's vocabulary.
void CheckRunUnits(const EntryKeys& keys) {
  double f = 0.0;
  if (!keys.time_unit.empty() && !TimeUnitToSeconds(keys.time_unit, &f))
    throw InputError(fmt::format("{}: time_unit = \"{}\" is not one of s, ms, us, min", keys.time_unit_where, keys.time_unit));
  if (!keys.mass_unit.empty() && !MassUnitToKilograms(keys.mass_unit, kStandardGravity_m_s2, &f))
    throw InputError(fmt::format("{}: mass_unit = \"{}\" is not one of g, kg, mg, N, mN", keys.mass_unit_where, keys.mass_unit));
}

// The configuration of one entry: outlet, baffle / width, grain diameter, density and mass in the
// order both forms have always checked them.
RunConfiguration ReadEntry(const std::string& manifest_path, const EntryKeys& keys) {
  RunConfiguration c;
  c.where = keys.where;
  c.file = ResolvePath(manifest_path, keys.file);
  c.name = std::filesystem::path(c.file).stem().string();
  bool has_outlet, has_baffle, has_width, has_d, has_rho, has_mass;
  const double outlet_mm = keys.number("outlet_mm", &has_outlet);
  const double baffle_mm = keys.number("baffle_mm", &has_baffle);
  const double width_mm = keys.number("width_mm", &has_width);
  const double d_mm = keys.number("grain_diameter_mm", &has_d);
  const double rho = keys.number("grain_density_kg_m3", &has_rho);
  const double mass_g = keys.number("grain_mass_g", &has_mass);
  keys.check_outlet(outlet_mm, has_outlet);
  c.outlet_m = MmToM(outlet_mm);
  c.baffle_m = has_baffle ? MmToM(baffle_mm) : kNaN;
  c.width_m = has_width ? MmToM(width_mm) : kNaN;
  c.grain_diameter_m = has_d ? MmToM(d_mm) : 2e-3;
  c.grain_mass_kg = has_mass ? mass_g * kGram_kg : 0.0;
  if (has_d && !(d_mm > 0)) throw InputError(fmt::format("{}: grain_diameter_mm = {} violates grain_diameter_mm > 0", c.where, d_mm));
  if (has_mass && !(mass_g > 0)) throw InputError(fmt::format("{}: grain_mass_g = {} violates grain_mass_g > 0", c.where, mass_g));
  if (has_rho && !(rho > 0)) throw InputError(fmt::format("{}: grain_density_kg_m3 = {} violates grain_density_kg_m3 > 0", c.where, rho));
  keys.repeat_and_window(&c);
  CheckRunUnits(keys);
  c.time_unit = keys.time_unit;
  c.mass_unit = keys.mass_unit;
  CompleteConfiguration(&c, has_rho ? rho : kDefaultDensity_kg_m3, has_baffle, has_width);
  return c;
}

Manifest ReadTomlManifest(const std::string& path, const ReadOptions& base) {
  ConfigFile file = ConfigFile::Load(path);
  Manifest m;
  m.path = path;
  m.text = file.text();
  m.read = base;
  ConfigTable root = file.Root();
  ConfigTable read = root.Table("read");
  m.read.has_header = read.Bool("has_header", m.read.has_header);
  m.read.time_column = read.String("time_column", m.read.time_column);
  m.read.mass_column = read.String("mass_column", m.read.mass_column);
  if (read.Has("delimiter")) m.read.delimiter = CsvDelimiterFromWord(read.String("delimiter"), read.Where("delimiter") + ": delimiter");
  if (read.Has("decimal")) m.read.decimal = CsvDecimalFromWord(read.String("decimal"), read.Where("decimal") + ": decimal");
  m.read.time_unit = read.String("time_unit", m.read.time_unit);
  m.read.mass_unit = read.String("mass_unit", m.read.mass_unit);
  m.read.gravity_m_s2 = read.Double("gravity_m_s2", m.read.gravity_m_s2);
  std::string why;
  if (!m.read.Validate(&why)) throw InputError(fmt::format("{}: [read]: {}", read.Where(""), why));

  ConfigTable defaults = root.Table("defaults");
  const std::vector<ConfigTable> runs = root.TableArray("run");
  if (runs.empty()) throw InputError(fmt::format("{}: no [[run]] entries (each names a log file and its configuration)", path));
  for (const ConfigTable& run : runs) {
    EntryKeys keys;
    keys.where = run.Where("file");
    keys.file = run.String("file");
    // A key of the run, else of [defaults].
    keys.number = [&](const std::string& key, bool* present) {
      if (run.Has(key)) {
        *present = true;
        return run.Double(key);
      }
      *present = defaults.Has(key);
      return defaults.Double(key, kNaN);
    };
    keys.check_outlet = [&](double outlet_mm, bool present) {
      if (!present) throw InputError(fmt::format("{}: {}: missing outlet_mm (in the run or in [defaults])", run.Where("file"), run.path()));
      run.Check("outlet_mm", outlet_mm > 0, "outlet_mm > 0");
      defaults.Check("outlet_mm", outlet_mm > 0, "outlet_mm > 0");
    };
    for (const auto& [key, value, where] : {std::tuple{"time_unit", &keys.time_unit, &keys.time_unit_where},
                                            std::tuple{"mass_unit", &keys.mass_unit, &keys.mass_unit_where}}) {
      const ConfigTable& from = run.Has(key) ? run : defaults;
      *value = from.String(key, "");
      *where = from.Where(key);
    }
    keys.repeat_and_window = [&](RunConfiguration* c) {
      const std::int64_t repeat = run.Int("repeat", 0);
      run.Check("repeat", repeat >= 0, "repeat >= 0");
      c->repeat = static_cast<int>(repeat);
      if (run.Has("window_s")) {
        const std::vector<double> w = run.DoubleArray("window_s");
        run.Check("window_s", w.size() == 2 && w[0] < w[1], "window_s = [start, end] with start < end");
        c->window_s = std::make_pair(w[0], w[1]);
      }
    };
    m.runs.push_back(ReadEntry(path, keys));
  }
  file.RejectUnknownKeys();
  return m;
}

Manifest ReadCsvManifest(const std::string& path, const ReadOptions& base) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(fmt::format("{}: cannot open the manifest for reading", path));
  std::stringstream ss;
  ss << in.rdbuf();
  Manifest m;
  m.path = path;
  m.text = ss.str();
  m.read = base;
  std::string text = m.text;
  if (text.size() >= 3 && text.compare(0, 3, "\xEF\xBB\xBF") == 0) text.erase(0, 3);
  std::istringstream lines(text);
  std::string line;
  std::int64_t line_number = 0;
  std::vector<std::string> header;
  const std::set<std::string> known = {"file", "outlet_mm", "baffle_mm", "width_mm", "repeat", "grain_diameter_mm",
                                       "grain_density_kg_m3", "grain_mass_g", "window_start_s", "window_end_s",
                                       "time_unit", "mass_unit"};
  while (std::getline(lines, line)) {
    ++line_number;
    const std::string_view t = TrimBlanks(line);
    if (t.empty() || t[0] == '#') continue;
    std::vector<std::string> f = SplitCsvLine(t, fmt::format("{}:{}", path, line_number));
    if (header.empty()) {
      header = f;
      for (const std::string& h : header)
        if (!known.count(h)) {
          std::string list;
          for (const std::string& k : known) list += (list.empty() ? "" : ", ") + k;
          throw InputError(fmt::format("{}:{}: unknown column \"{}\"; valid columns: {}", path, line_number, h, list));
        }
      if (std::find(header.begin(), header.end(), "file") == header.end())
        throw InputError(fmt::format("{}:{}: the header has no \"file\" column", path, line_number));
      continue;
    }
    if (f.size() > header.size())
      throw InputError(fmt::format("{}:{}: {} cells, but the header has {} columns", path, line_number, f.size(), header.size()));
    std::map<std::string, std::string> cell;
    for (std::size_t i = 0; i < header.size(); ++i) cell[header[i]] = i < f.size() ? f[i] : "";
    const std::string where = fmt::format("{}:{}", path, line_number);
    auto parse = [&](const std::string& key, bool* present) {
      const std::string& v = cell[key];
      *present = !v.empty();
      if (v.empty()) return kNaN;
      std::size_t used = 0;
      double x = kNaN;
      try {
        x = std::stod(v, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != v.size() || !std::isfinite(x))
        throw InputError(fmt::format("{}: column \"{}\": \"{}\" is not a number", where, key, v));
      return x;
    };
    if (cell["file"].empty()) throw InputError(fmt::format("{}: column \"file\" is empty", where));
    // Every number cell is parsed before any value is checked (a cell that is not a number is
    // reported first, whatever else the row gets wrong).
    std::map<std::string, std::pair<double, bool>> number;  // key -> (value, present)
    for (const char* key : {"outlet_mm", "baffle_mm", "width_mm", "grain_diameter_mm", "grain_density_kg_m3", "grain_mass_g", "repeat",
                            "window_start_s", "window_end_s"}) {
      bool present = false;
      const double x = parse(key, &present);
      number[key] = {x, present};
    }
    EntryKeys keys;
    keys.where = where;
    keys.file = cell["file"];
    keys.time_unit = cell["time_unit"];
    keys.mass_unit = cell["mass_unit"];
    keys.time_unit_where = keys.mass_unit_where = where;
    keys.number = [&](const std::string& key, bool* present) {
      *present = number.at(key).second;
      return number.at(key).first;
    };
    keys.check_outlet = [&](double outlet_mm, bool present) {
      if (!present || !(outlet_mm > 0))
        throw InputError(fmt::format("{}: column \"outlet_mm\" = \"{}\" violates outlet_mm > 0", where, cell["outlet_mm"]));
    };
    keys.repeat_and_window = [&](RunConfiguration* c) {
      const auto [repeat, has_r] = number.at("repeat");
      const auto [w0, has_w0] = number.at("window_start_s");
      const auto [w1, has_w1] = number.at("window_end_s");
      if (has_r && !(repeat >= 0 && repeat == std::floor(repeat)))
        throw InputError(fmt::format("{}: repeat = {} violates repeat = 0, 1, 2, ...", where, cell["repeat"]));
      if (has_w0 != has_w1 || (has_w0 && !(w0 < w1)))
        throw InputError(fmt::format("{}: window_start_s = \"{}\", window_end_s = \"{}\" violates start < end (both or neither)",
                                     where, cell["window_start_s"], cell["window_end_s"]));
      c->repeat = has_r ? static_cast<int>(repeat) : 0;
      if (has_w0) c->window_s = std::make_pair(w0, w1);
    };
    m.runs.push_back(ReadEntry(path, keys));
  }
  if (m.runs.empty()) throw InputError(fmt::format("{}: no runs (a header row and one row per log file expected)", path));
  return m;
}

double RoundKey(double x_m) { return std::round(x_m * 1e9); }  // configurations equal to 1 nm / 1 ng

}  // namespace

void CompleteConfiguration(RunConfiguration* c, double grain_density_kg_m3, bool has_baffle, bool has_width) {
  if (!has_baffle && !has_width)
    throw InputError(fmt::format("{}: give baffle_mm (W_B) or width_mm (W = D + 2 W_B) for run \"{}\"", c->where, c->file));
  if (has_baffle && !(c->baffle_m >= 0))
    throw InputError(fmt::format("{}: baffle_mm = {} violates baffle_mm >= 0", c->where, MToMm(c->baffle_m)));
  if (has_baffle && has_width) {
    const double expected = c->outlet_m + 2.0 * c->baffle_m;
    if (std::abs(expected - c->width_m) > 1e-6)
      throw InputError(fmt::format("{}: width_mm = {} but outlet_mm + 2 baffle_mm = {} (W = D + 2 W_B)", c->where,
                                   MToMm(c->width_m), MToMm(expected)));
  } else if (has_baffle) {
    c->width_m = c->outlet_m + 2.0 * c->baffle_m;
  } else {
    if (!(c->width_m >= c->outlet_m))
      throw InputError(fmt::format("{}: width_mm = {} violates width_mm >= outlet_mm = {}", c->where, MToMm(c->width_m),
                                   MToMm(c->outlet_m)));
    c->baffle_m = 0.5 * (c->width_m - c->outlet_m);
  }
  if (c->grain_mass_kg <= 0.0) c->grain_mass_kg = SphereMass_kg(c->grain_diameter_m, grain_density_kg_m3);
}

void CheckDistinctOutputNames(const std::vector<RunConfiguration>& runs) {
  std::map<std::string, const RunConfiguration*> seen;
  for (const RunConfiguration& c : runs) {
    const auto [it, inserted] = seen.emplace(c.name, &c);
    if (!inserted)
      throw InputError(fmt::format("{}: {} and {} (listed at {}) would both write files/{}.json (per-file outputs are "
                                   "named after the file name; rename one of them)",
                                   c.where, it->second->file, c.file, it->second->where, c.name));
  }
}

Manifest ReadManifest(const std::string& path, const ReadOptions& base) {
  const std::string ext = std::filesystem::path(path).extension().string();
  Manifest m;
  if (ext == ".toml") m = ReadTomlManifest(path, base);
  else if (ext == ".csv") m = ReadCsvManifest(path, base);
  else throw InputError(fmt::format("{}: a manifest is a .toml or .csv file (extension \"{}\")", path, ext));
  CheckDistinctOutputNames(m.runs);
  return m;
}

namespace {

ReadOptions RunReadOptions(const RunConfiguration& config, const ReadOptions& read) {
  ReadOptions run_read = read;
  if (!config.time_unit.empty()) run_read.time_unit = config.time_unit;
  if (!config.mass_unit.empty()) run_read.mass_unit = config.mass_unit;
  return run_read;
}

}  // namespace

void CheckRunHeaders(const Manifest& manifest) {
  std::vector<std::string> errors;
  for (const RunConfiguration& c : manifest.runs) {
    ReadOptions header = RunReadOptions(c, manifest.read);
    header.header_only = true;
    try {
      ReadLoadcellLog(c.file, header);
    } catch (const InputError& e) {
      errors.push_back(fmt::format("{} (listed at {})", e.what(), c.where));
    }
  }
  if (errors.empty()) return;
  std::string text;
  for (const std::string& e : errors) text += "\n  " + e;
  throw InputError(fmt::format("{} of {} log(s) cannot be read as given (nothing was analysed):{}", errors.size(),
                               manifest.runs.size(), text));
}

RunOutcome ProcessRun(const RunConfiguration& config, const ReadOptions& read, const FlowRateOptions& flow) {
  RunOutcome out;
  out.config = config;
  try {
    const LoadcellLog log = ReadLoadcellLog(config.file, RunReadOptions(config, read));
    FlowRateOptions f = flow;
    if (config.window_s) f.window_s = config.window_s;
    out.result = EstimateFlowRate(log, f);
    out.time_column = log.time_column;
    out.mass_column = log.mass_column;
    out.time_unit = log.time_unit;
    out.mass_unit = log.mass_unit;
    out.n_gaps = log.n_gaps;
    out.n_dropped_samples = log.n_dropped_samples;
    out.longest_gap_s = log.longest_gap_s;
    out.ok = true;
  } catch (const InputError& e) {
    out.error = e.what();
    out.error_status = kExitBadInput;
  } catch (const NumericalError& e) {
    out.error = e.what();
    out.error_status = kExitNumerical;
  }
  return out;
}

std::vector<RunOutcome> ProcessRuns(const Manifest& manifest, const FlowRateOptions& flow,
                                    const std::function<void(std::size_t, std::size_t)>& progress) {
  std::vector<RunOutcome> out;
  out.reserve(manifest.runs.size());
  for (std::size_t k = 0; k < manifest.runs.size(); ++k) {
    out.push_back(ProcessRun(manifest.runs[k], manifest.read, flow));
    if (!out.back().ok) LogError("{} (listed at {}): skipped: {}", manifest.runs[k].file, manifest.runs[k].where, out.back().error);
    if (progress) progress(k + 1, manifest.runs.size());
  }
  return out;
}

std::vector<ConfigurationSummary> SummariseCampaign(const std::vector<RunOutcome>& runs, const CampaignOptions& options) {
  using Key = std::tuple<double, double, double, double, double>;
  std::map<Key, std::vector<const RunOutcome*>> groups;
  for (const RunOutcome& r : runs) {
    const RunConfiguration& c = r.config;
    groups[Key{RoundKey(c.outlet_m), RoundKey(c.baffle_m), RoundKey(c.width_m), RoundKey(c.grain_diameter_m),
               std::round(c.grain_mass_kg * 1e12)}]
        .push_back(&r);
  }
  std::vector<ConfigurationSummary> table;
  for (const auto& [key, members] : groups) {
    ConfigurationSummary s;
    const RunConfiguration& c = members.front()->config;
    s.outlet_m = c.outlet_m;
    s.baffle_m = c.baffle_m;
    s.width_m = c.width_m;
    s.grain_diameter_m = c.grain_diameter_m;
    s.grain_mass_kg = c.grain_mass_kg;
    s.n_repeats = static_cast<int>(members.size());
    std::vector<const RunOutcome*> ok;
    for (const RunOutcome* r : members) {
      if (!r->ok) {
        s.flags.push_back(fmt::format("skipped_repeat_{}", r->config.repeat));
        continue;
      }
      ok.push_back(r);
      const auto& fl = r->result.flags;
      if (std::find(fl.begin(), fl.end(), "pause") != fl.end()) s.flags.push_back(fmt::format("pause_repeat_{}", r->config.repeat));
    }
    // Outliers: leave-one-out prediction test. Repeat i is an outlier when
    // |Q_i - mean_others| / sqrt(sd_others^2 (1 + 1/(n-1)) + se_i^2) exceeds the Student t
    // quantile (n - 2 degrees of freedom) at the Bonferroni level outlier_alpha / n.
    std::vector<const RunOutcome*> used = ok;
    if (ok.size() >= 4) {
      const std::size_t n_ok = ok.size();
      const double t_crit = gsl_cdf_tdist_Qinv(0.5 * options.outlier_alpha / static_cast<double>(n_ok),
                                               static_cast<double>(n_ok) - 2.0);
      used.clear();
      for (std::size_t k = 0; k < n_ok; ++k) {
        double mean = 0.0;
        for (std::size_t j = 0; j < n_ok; ++j)
          if (j != k) mean += ok[j]->result.q_kg_s;
        mean /= static_cast<double>(n_ok - 1);
        double ss = 0.0;
        for (std::size_t j = 0; j < n_ok; ++j)
          if (j != k) ss += std::pow(ok[j]->result.q_kg_s - mean, 2);
        const double var_others = ss / static_cast<double>(n_ok - 2);
        const double scale = std::sqrt(var_others * (1.0 + 1.0 / static_cast<double>(n_ok - 1)) +
                                       std::pow(ok[k]->result.q_se_kg_s, 2));
        if (std::abs(ok[k]->result.q_kg_s - mean) > t_crit * scale) {
          s.outlier_repeats.push_back(ok[k]->config.repeat);
          s.flags.push_back(fmt::format("outlier_repeat_{}", ok[k]->config.repeat));
          if (options.keep_outliers) used.push_back(ok[k]);
        } else {
          used.push_back(ok[k]);
        }
      }
      if (!s.outlier_repeats.empty()) {
        std::string list;
        for (int r : s.outlier_repeats) list += fmt::format(" {}", r);
        LogWarning("configuration D = {} mm, W_B = {} mm: outlier repeat(s){} {}", MToMm(s.outlet_m), MToMm(s.baffle_m),
                   list, options.keep_outliers ? "kept in the mean" : "left out of the mean");
      }
    }
    s.n_used = static_cast<int>(used.size());
    const double m_g = s.grain_mass_kg;
    if (used.empty()) {
      s.q_kg_s = s.q_se_kg_s = s.q_grains_s = s.q_se_grains_s = s.q_sd_grains_s = kNaN;
      s.q_ci95_low_grains_s = s.q_ci95_high_grains_s = kNaN;
      s.flags.push_back("no_valid_repeat");
    } else if (used.size() == 1) {
      const FlowRateResult& r = used.front()->result;
      s.q_kg_s = r.q_kg_s;
      s.q_se_kg_s = r.q_se_kg_s;
      s.q_sd_grains_s = kNaN;
      s.q_ci95_low_grains_s = r.q_ci95_low_kg_s / m_g;
      s.q_ci95_high_grains_s = r.q_ci95_high_kg_s / m_g;
      s.flags.push_back("single_repeat");
    } else {
      const double n = static_cast<double>(used.size());
      double mean = 0.0;
      for (const RunOutcome* r : used) mean += r->result.q_kg_s;
      mean /= n;
      double ss = 0.0;
      for (const RunOutcome* r : used) ss += std::pow(r->result.q_kg_s - mean, 2);
      const double sd = std::sqrt(ss / (n - 1.0));
      s.q_kg_s = mean;
      s.q_se_kg_s = sd / std::sqrt(n);
      s.q_sd_grains_s = sd / m_g;
      const double t = gsl_cdf_tdist_Pinv(0.975, n - 1.0);
      s.q_ci95_low_grains_s = (mean - t * s.q_se_kg_s) / m_g;
      s.q_ci95_high_grains_s = (mean + t * s.q_se_kg_s) / m_g;
      if (used.size() < 3) s.flags.push_back("few_repeats");
    }
    s.q_grains_s = s.q_kg_s / m_g;
    s.q_se_grains_s = s.q_se_kg_s / m_g;
    table.push_back(s);
  }
  return table;
}

FlowRate RunFlowRate(const RunOutcome& run) {
  HOPPER_CHECK(run.ok) << "RunFlowRate of a skipped run";
  const FlowRateResult& r = run.result;
  const double m = run.config.grain_mass_kg;
  FlowRate q;
  q.status = ResultStatus::kSteady;  // a log without a steady part is an error, not a result
  q.q_grains_s = r.q_kg_s / m;
  q.se_grains_s = r.q_se_kg_s / m;
  q.ci95_low_grains_s = r.q_ci95_low_kg_s / m;
  q.ci95_high_grains_s = r.q_ci95_high_kg_s / m;
  q.dof = r.error_batches - 1.0;
  q.method = "batch_sandwich";
  q.window_start_s = r.window_start_s;
  q.window_end_s = r.window_end_s;
  q.grain_mass_kg = m;
  return q;
}

nlohmann::json RunToJson(const RunOutcome& run, const Provenance& provenance) {
  HOPPER_CHECK(run.ok) << "RunToJson of a skipped run";
  const FlowRateResult& r = run.result;
  const RunConfiguration& c = run.config;
  const double m = c.grain_mass_kg;
  nlohmann::json segments = nlohmann::json::array();
  for (const TimeInterval& s : r.segments) segments.push_back({s.start_s, s.end_s});
  nlohmann::json interruptions = nlohmann::json::array();
  for (const Interruption& in : r.interruptions)
    interruptions.push_back({{"start_s", in.start_s}, {"end_s", in.end_s}, {"stopped_s", in.stopped_s},
                             {"min_rate_g_per_s", JsonNumber(in.min_rate_kg_s * 1e3)}, {"kind", in.kind}});
  nlohmann::json j;
  j["file"] = c.file;
  j["configuration"] = {{"D_mm", MToMm(c.outlet_m)},           {"W_B_mm", MToMm(c.baffle_m)},
                        {"W_mm", MToMm(c.width_m)},            {"d_mm", MToMm(c.grain_diameter_m)},
                        {"grain_mass_g", m / kGram_kg},        {"repeat", c.repeat},
                        {"manifest_entry", c.where}};
  AddFlowRateJson(RunFlowRate(run), &j);  // status, Q, σ_Q, dof, method, 95 % interval, window (docs/formats.md)
  j["Q_se_naive_g_per_s"] = r.q_se_naive_kg_s * 1e3;
  j["Q_reference_g_per_s"] = r.q_reference_kg_s * 1e3;
  j["ci95_definition"] = fmt::format("Q +- t(0.975, {}) SE = Q +- {:.4g} SE (SE from the batch sandwich variance over {} batches of {:g} s{})", r.error_batches - 1, r.ci_t_quantile, r.error_batches, r.error_batch_used_s,
                                     r.trend_allowance ? ", and the change of the local rate across the steady part added to the half-width in quadrature" : "");
  j["user_window"] = r.user_window;
  j["segments_s"] = segments;
  j["steady_duration_s"] = r.steady_duration_s;
  j["interruptions"] = interruptions;
  j["n_samples"] = r.n_samples;
  j["n_used"] = r.n_used;
  j["n_spikes"] = r.n_spikes;
  j["n_spikes_in_window"] = r.n_spikes_in_window;
  j["n_downweighted"] = r.n_downweighted;
  j["residual_rms_g"] = r.residual_rms_kg * 1e3;
  j["residual_lag1_correlation"] = r.residual_lag1_correlation;
  j["noise_ar_order"] = r.noise_ar_order;
  j["error_batches"] = r.error_batches;
  j["error_batch_s"] = r.error_batch_used_s;
  j["error_variance_ratio"] = r.error_variance_ratio;
  j["rate_change_g_per_s"] = r.rate_change_kg_s * 1e3;
  j["rate_change_z"] = r.rate_change_z;
  j["rate_change_in_interval"] = r.trend_allowance;
  j["wander_g2_per_s"] = r.wander_kg2_per_s * 1e6;
  j["wander_se_g_per_s"] = r.wander_se_kg_s * 1e3;
  j["wander_in_error"] = r.wander_in_error;
  j["reading_resolution_g"] = r.reading_quantum_kg * 1e3;
  j["ci_t_quantile"] = r.ci_t_quantile;
  j["tare_g"] = JsonNumber(r.tare_kg * 1e3);
  j["tare_se_g"] = JsonNumber(r.tare_se_kg * 1e3);
  j["discharged_mass_g"] = JsonNumber(r.discharged_mass_kg * 1e3);
  j["discharged_mass_se_g"] = JsonNumber(r.discharged_mass_se_kg * 1e3);
  j["gaps"] = {{"count", run.n_gaps}, {"dropped_samples", run.n_dropped_samples}, {"longest_s", run.longest_gap_s}};
  j["input"] = {{"time_column", run.time_column}, {"time_unit", run.time_unit},
                {"mass_column", run.mass_column}, {"mass_unit", run.mass_unit}};
  j["flags"] = r.flags;
  j["provenance"] = ToJson(provenance);
  return j;
}

namespace {

// A configuration's row of the campaign table (core/campaign_columns.hpp), in its units.
CampaignRow ToCampaignRow(const ConfigurationSummary& s) {
  CampaignRow r;
  r.outlet_mm = MToMm(s.outlet_m);
  r.baffle_mm = MToMm(s.baffle_m);
  r.width_mm = MToMm(s.width_m);
  r.diameter_mm = MToMm(s.grain_diameter_m);
  r.n_repeats = s.n_repeats;
  r.n_used = s.n_used;
  r.q_grains_s = s.q_grains_s;
  r.q_se_grains_s = s.q_se_grains_s;
  r.q_sd_grains_s = s.q_sd_grains_s;
  r.q_ci95_low_grains_s = s.q_ci95_low_grains_s;
  r.q_ci95_high_grains_s = s.q_ci95_high_grains_s;
  r.q_g_s = s.q_kg_s * 1e3;
  r.q_se_g_s = s.q_se_kg_s * 1e3;
  r.flags = s.flags;
  return r;
}

}  // namespace

CsvTable CampaignCsv(const std::vector<ConfigurationSummary>& table, const Provenance& provenance) {
  CsvTable t;
  t.comments = ToCsvComments(provenance);
  t.comments.push_back("hopperflow load-cell campaign: one row per configuration (D, W_B, W, d)");
  t.comments.push_back("units: lengths mm; Q in grains/s and g/s; se = sd/sqrt(n_used); ci95 = mean +- t(0.975, n_used-1) se");
  t.comments.push_back("flags: ';'-separated words (skipped_repeat_R, outlier_repeat_R, pause_repeat_R, single_repeat, few_repeats, no_valid_repeat)");
  t.columns = CampaignColumnNames();
  for (const ConfigurationSummary& s : table) t.rows.push_back(CampaignCells(ToCampaignRow(s), MissingCell::kNan));
  return t;
}

void WriteCampaignH5(const std::string& path, const std::vector<ConfigurationSummary>& table,
                     const std::vector<RunOutcome>& runs, const Provenance& provenance) {
  H5File f = H5File::Create(path);
  WriteProvenance(f.id(), provenance);
  std::vector<CampaignRow> rows;
  for (const ConfigurationSummary& s : table) rows.push_back(ToCampaignRow(s));
  WriteCampaignColumnsH5(f.id(), rows);
  std::vector<double> grain_mass_g;
  for (const ConfigurationSummary& s : table) grain_mass_g.push_back(s.grain_mass_kg * 1e3);
  H5WriteDoubles(f.id(), "/campaign/grain_mass_g", grain_mass_g, {table.size()}, "g");

  // Per-run results (processed runs only; skipped ones are listed with their message).
  H5EnsureGroup(f.id(), "/runs");
  std::vector<std::string> file, skipped, skip_msg;
  std::vector<double> d, wb, w, q, qse, qnaive, t0, t1, rms;
  std::vector<std::int64_t> rep, nused;
  for (const RunOutcome& r : runs) {
    if (!r.ok) {
      skipped.push_back(r.config.file);
      skip_msg.push_back(r.error);
      continue;
    }
    file.push_back(r.config.file);
    d.push_back(MToMm(r.config.outlet_m));
    wb.push_back(MToMm(r.config.baffle_m));
    w.push_back(MToMm(r.config.width_m));
    rep.push_back(r.config.repeat);
    q.push_back(r.result.q_kg_s * 1e3);
    qse.push_back(r.result.q_se_kg_s * 1e3);
    qnaive.push_back(r.result.q_se_naive_kg_s * 1e3);
    t0.push_back(r.result.window_start_s);
    t1.push_back(r.result.window_end_s);
    rms.push_back(r.result.residual_rms_kg * 1e3);
    nused.push_back(r.result.n_used);
  }
  const hsize_t m = file.size();
  if (m > 0) {
    H5WriteStrings(f.id(), "/runs/file", file);
    H5WriteDoubles(f.id(), "/runs/D_mm", d, {m}, "mm");
    H5WriteDoubles(f.id(), "/runs/W_B_mm", wb, {m}, "mm");
    H5WriteDoubles(f.id(), "/runs/W_mm", w, {m}, "mm");
    H5WriteInts(f.id(), "/runs/repeat", rep, {m}, "1");
    H5WriteDoubles(f.id(), "/runs/Q_g_per_s", q, {m}, "g/s");
    H5WriteDoubles(f.id(), "/runs/Q_se_g_per_s", qse, {m}, "g/s");
    H5WriteDoubles(f.id(), "/runs/Q_se_naive_g_per_s", qnaive, {m}, "g/s");
    H5WriteDoubles(f.id(), "/runs/window_start_s", t0, {m}, "s");
    H5WriteDoubles(f.id(), "/runs/window_end_s", t1, {m}, "s");
    H5WriteDoubles(f.id(), "/runs/residual_rms_g", rms, {m}, "g");
    H5WriteInts(f.id(), "/runs/n_used", nused, {m}, "1");
  }
  if (!skipped.empty()) {
    H5WriteStrings(f.id(), "/runs/skipped_file", skipped);
    H5WriteStrings(f.id(), "/runs/skipped_reason", skip_msg);
  }
  f.Close();
}

}  // namespace hopper::loadcell
