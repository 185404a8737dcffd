// hopper rate: load-cell logs -> flow rates with uncertainties (exp/loadcell, docs/loadcell.md).
//
//   hopper rate --manifest data_samples/loadcell/manifest.toml --out DIR [--force]
//       -> DIR/campaign.csv, DIR/campaign.h5, DIR/files/<name>.json; a bad file is reported and
//          skipped, the others are processed; exit status 2 (3 for a numerical failure) if any
//          file was skipped.
//   hopper rate FILE.csv [FILE2.csv ...] [--window 2.0:12.5] [--time-col t] [--mass-col 2] ...
//       -> one summary line per file on stdout; with --out DIR also DIR/files/<name>.json.
//   hopper rate FILE.csv --follow [--follow-idle-s 5]
//       -> waits until the log (still being written) has not changed for 5 s, then as above.
// Before any analysis: two inputs that would write the same files/<name>.json are an error naming
// both, the output folder is created and test-written (an unwritable --out is an error), and the
// header of every log is read and checked (columns, units): all failures listed, exit 2.
#include <fmt/format.h>

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "commands.hpp"
#include "core/csv_read.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "core/output.hpp"
#include "command_provenance.hpp"
#include "core/provenance.hpp"
#include "core/units.hpp"
#include "exp/loadcell/campaign.hpp"
#include "progress.hpp"

namespace hopper::apps {
namespace {

struct RateOptions {
  std::vector<std::string> files;
  std::string manifest;
  std::string out;
  bool force = false;
  std::string window;  // "a:b" in s
  // Reading.
  bool no_header = false;
  std::string time_col, mass_col, delimiter, decimal, time_unit, mass_unit;
  double gravity_m_s2 = kStandardGravity_m_s2;
  // Configuration of single files.
  double outlet_mm = 0.0, baffle_mm = -1.0, width_mm = -1.0;
  double grain_diameter_mm = 2.0, grain_density_kg_m3 = 7800.0, grain_mass_g = 0.0;
  // Analysis.
  double rate_window_s = 1.0, edge_margin_s = 0.75, min_segment_s = 2.0, error_batch_s = 1.0;
  bool keep_outliers = false;
  // Logs still being written.
  bool follow = false;
  double follow_idle_s = 5.0, follow_timeout_s = 0.0;

  bool Validate(std::string* why) const {
    if (manifest.empty() && files.empty()) {
      *why = "give log files or --manifest FILE";
      return false;
    }
    if (!manifest.empty() && !files.empty()) {
      *why = "give either log files or --manifest, not both";
      return false;
    }
    if (!manifest.empty() && out.empty()) {
      *why = "--manifest needs --out DIR (campaign.csv, campaign.h5 and files/ are written there)";
      return false;
    }
    if (!(grain_diameter_mm > 0)) {
      *why = fmt::format("--grain-diameter-mm = {} violates > 0", grain_diameter_mm);
      return false;
    }
    if ((follow_idle_s != 5.0 || follow_timeout_s != 0.0) && !follow) {
      *why = "--follow-idle-s and --follow-timeout-s need --follow";
      return false;
    }
    if (!(grain_density_kg_m3 > 0)) {
      *why = fmt::format("--grain-density-kg-m3 = {} violates > 0", grain_density_kg_m3);
      return false;
    }
    return true;
  }
};

std::pair<double, double> ParseWindow(const std::string& text) {
  const std::size_t colon = text.find(':');
  double a = 0, b = 0;
  bool ok = colon != std::string::npos;
  if (ok) {
    try {
      std::size_t ua = 0, ub = 0;
      const std::string sa = text.substr(0, colon), sb = text.substr(colon + 1);
      a = std::stod(sa, &ua);
      b = std::stod(sb, &ub);
      ok = ua == sa.size() && ub == sb.size() && a < b;
    } catch (const std::exception&) {
      ok = false;
    }
  }
  if (!ok) throw InputError(fmt::format("--window \"{}\" is not START:END in seconds with START < END (e.g. 2.0:12.5)", text));
  return {a, b};
}

// Creates `folder` (and its parents) and writes and removes a probe file in it, so that an
// output location that cannot be written is an InputError before the analysis, not after it.
void ProbeWritableFolder(const std::string& folder) {
  std::error_code ec;
  std::filesystem::create_directories(folder, ec);
  if (ec || !std::filesystem::is_directory(folder))
    throw InputError(fmt::format("--out: cannot create the output folder {}: {}", folder,
                                 ec ? ec.message() : "a file of that name exists"));
  const std::string probe = fmt::format("{}/.hopper-write-probe-{}", folder, ::getpid());
  {
    std::ofstream f(probe, std::ios::binary);
    f << "probe\n";
    f.flush();
    if (!f) {
      std::remove(probe.c_str());
      throw InputError(fmt::format("--out: cannot write into the output folder {} (permissions, or a read-only or full "
                                   "file system)", folder));
    }
  }
  std::remove(probe.c_str());
}

std::string Summary(const loadcell::RunOutcome& r) {
  const auto& q = r.result;
  std::string flags;
  for (const auto& f : q.flags) flags += (flags.empty() ? "" : ",") + f;
  return fmt::format("{}: Q = {:.4f} +- {:.4f} g/s = {:.2f} +- {:.2f} grains/s, window {:.2f}..{:.2f} s, {} samples, rms {:.3f} g{}{}",
                     r.config.file, q.q_kg_s * 1e3, q.q_se_kg_s * 1e3, q.q_kg_s / r.config.grain_mass_kg,
                     q.q_se_kg_s / r.config.grain_mass_kg, q.window_start_s, q.window_end_s, q.n_used,
                     q.residual_rms_kg * 1e3, flags.empty() ? "" : ", flags ", flags);
}

void Run(const RateOptions& o, AppContext& context) {
  std::string why;
  if (!o.Validate(&why)) throw InputError("hopper rate: " + why);
  loadcell::ReadOptions read;
  read.has_header = !o.no_header;
  read.time_column = o.time_col;
  read.mass_column = o.mass_col;
  read.delimiter = CsvDelimiterFromWord(o.delimiter, "--delimiter");
  read.decimal = CsvDecimalFromWord(o.decimal, "--decimal");
  read.time_unit = o.time_unit;
  read.mass_unit = o.mass_unit;
  read.gravity_m_s2 = o.gravity_m_s2;
  if (!read.Validate(&why)) throw InputError("hopper rate: " + why);
  loadcell::FlowRateOptions flow;
  flow.rate_window_s = o.rate_window_s;
  flow.edge_margin_s = o.edge_margin_s;
  flow.min_segment_s = o.min_segment_s;
  flow.error_batch_s = o.error_batch_s;
  if (!o.window.empty()) flow.window_s = ParseWindow(o.window);
  if (!flow.Validate(&why)) throw InputError("hopper rate: " + why);

  loadcell::Manifest manifest;
  if (!o.manifest.empty()) {
    manifest = loadcell::ReadManifest(o.manifest, read);
  } else {
    manifest.read = read;
    for (const std::string& f : o.files) {
      loadcell::RunConfiguration c;
      c.file = f;
      c.name = std::filesystem::path(f).stem().string();
      c.where = "command line";
      c.outlet_m = MmToM(o.outlet_mm);
      c.grain_diameter_m = MmToM(o.grain_diameter_mm);
      c.grain_mass_kg = o.grain_mass_g > 0 ? o.grain_mass_g * kGram_kg : 0.0;
      // Without --baffle-mm and --width-mm the geometry is recorded as W_B = 0.
      const bool has_width = o.width_mm >= 0;
      const bool has_baffle = o.baffle_mm >= 0 || !has_width;
      c.baffle_m = o.baffle_mm >= 0 ? MmToM(o.baffle_mm) : 0.0;
      c.width_m = has_width ? MmToM(o.width_mm) : 0.0;
      loadcell::CompleteConfiguration(&c, o.grain_density_kg_m3, has_baffle, has_width);
      manifest.runs.push_back(c);
    }
  }

  // Refuse to overwrite, and find an output that cannot be written, before doing any work.
  const std::string out_dir = o.out;
  if (!out_dir.empty()) {
    loadcell::CheckDistinctOutputNames(manifest.runs);
    if (!o.manifest.empty()) {
      CheckOutputWritable(out_dir + "/campaign.csv", o.force);
      CheckOutputWritable(out_dir + "/campaign.h5", o.force);
    }
    for (const auto& c : manifest.runs) CheckOutputWritable(out_dir + "/files/" + c.name + ".json", o.force);
    ProbeWritableFolder(out_dir + "/files");
  }
  // Logs still being written: wait until none has changed for --follow-idle-s, then read each up
  // to its last complete line.
  if (o.follow) {
    loadcell::FollowOptions follow;
    follow.idle_s = o.follow_idle_s;
    follow.poll_s = std::min(0.25, 0.5 * o.follow_idle_s);
    follow.timeout_s = o.follow_timeout_s;
    std::vector<std::string> paths;
    for (const auto& c : manifest.runs) paths.push_back(c.file);
    LogInfo("hopper rate --follow: waiting until {} log(s) have not changed for {:g} s", paths.size(), follow.idle_s);
    const loadcell::FollowReport report = loadcell::FollowLogsUntilIdle(paths, follow);
    LogInfo("hopper rate --follow: the logs stopped changing after {:.3g} s ({} changes seen)", report.waited_s, report.changes);
  }
  // Every log's header (columns, units) is checked before any file is analysed.
  loadcell::CheckRunHeaders(manifest);

  const Provenance provenance = CommandProvenance(manifest.path, manifest.text);

  Progress progress("rate", static_cast<double>(manifest.runs.size()), "files", context.quiet);
  const std::vector<loadcell::RunOutcome> runs =
      loadcell::ProcessRuns(manifest, flow, [&](std::size_t done, std::size_t) { progress.Update(static_cast<double>(done)); });
  progress.Finish();

  int status = kExitOk;
  int skipped = 0;
  for (const auto& r : runs) {
    if (!r.ok) {
      ++skipped;
      status = std::max(status, r.error_status);
      continue;
    }
    std::printf("%s\n", Summary(r).c_str());
    if (!out_dir.empty()) WriteJsonAtomic(out_dir + "/files/" + r.config.name + ".json", loadcell::RunToJson(r, provenance), o.force);
  }
  if (!o.manifest.empty()) {
    loadcell::CampaignOptions co;
    co.keep_outliers = o.keep_outliers;
    const auto table = loadcell::SummariseCampaign(runs, co);
    WriteCsvAtomic(out_dir + "/campaign.csv", loadcell::CampaignCsv(table, provenance), o.force);
    {
      AtomicOutput h5(out_dir + "/campaign.h5", o.force);
      loadcell::WriteCampaignH5(h5.temp_path(), table, runs, provenance);
      h5.Commit();
    }
    for (const auto& s : table) {
      std::string flags;
      for (const auto& f : s.flags) flags += (flags.empty() ? "" : ";") + f;
      std::printf("D = %g mm, W_B = %g mm: Q = %.2f +- %.2f grains/s (95 %% CI %.2f..%.2f, %d/%d repeats)%s%s\n",
                  MToMm(s.outlet_m), MToMm(s.baffle_m), s.q_grains_s, s.q_se_grains_s, s.q_ci95_low_grains_s,
                  s.q_ci95_high_grains_s, s.n_used, s.n_repeats, flags.empty() ? "" : " flags ", flags.c_str());
    }
  }
  if (skipped > 0) {
    LogError("hopper rate: {} of {} file(s) skipped (see the messages above); exit status {}", skipped, runs.size(), status);
    context.exit_status = std::max(context.exit_status, status);
  }
}

}  // namespace

void RegisterRate(CLI::App& app, AppContext& context) {
  auto o = std::make_shared<RateOptions>();
  CLI::App* cmd = app.add_subcommand(
      "rate",
      "load-cell logs (mass against time) -> flow rate Q with its standard error; a whole campaign with --manifest "
      "(docs/loadcell.md)");
  cmd->add_option("files", o->files, "log files (CSV/TSV with a header: time_s, mass_g, 't [ms]', 'mass [kg]', force_N, ...)");
  cmd->add_option("--manifest", o->manifest, "TOML or CSV manifest mapping log files to D, W_B or W, repeat, grains");
  cmd->add_option("--out", o->out, "output folder: campaign.csv, campaign.h5, files/<name>.json");
  cmd->add_flag("--force", o->force, "overwrite existing outputs");
  cmd->add_option("--window", o->window, "fit only START:END (s), instead of the automatic steady window");
  cmd->add_flag("--no-header", o->no_header, "the file has no header row (give columns by number and the units)");
  cmd->add_option("--time-col", o->time_col, "time column: header name or number (1 = first); default: time/t/timestamp");
  cmd->add_option("--mass-col", o->mass_col, "mass column: header name or number; default: mass/weight/m/load/force");
  cmd->add_option("--delimiter", o->delimiter, "auto (default), comma, semicolon, tab, space");
  cmd->add_option("--decimal", o->decimal, "auto (default), point, comma");
  cmd->add_option("--time-unit", o->time_unit,
                  "s, ms, us or min, for a time column whose header declares no unit (contradicting the header is "
                  "an error)");
  cmd->add_option("--mass-unit", o->mass_unit,
                  "g, kg, mg, N or mN, for a mass column whose header declares no unit (force is divided by "
                  "--gravity-m-s2; contradicting the header is an error)");
  cmd->add_option("--gravity-m-s2", o->gravity_m_s2, "g used to turn a force into a mass")->capture_default_str();
  cmd->add_option("--outlet-mm", o->outlet_mm, "single files: outlet width D [mm] (recorded in the JSON)");
  cmd->add_option("--baffle-mm", o->baffle_mm, "single files: baffle length W_B [mm]");
  cmd->add_option("--width-mm", o->width_mm, "single files: hopper width W = D + 2 W_B [mm]");
  cmd->add_option("--grain-diameter-mm", o->grain_diameter_mm, "grain diameter d [mm]")->capture_default_str();
  cmd->add_option("--grain-density-kg-m3", o->grain_density_kg_m3, "grain density [kg/m^3]")->capture_default_str();
  cmd->add_option("--grain-mass-g", o->grain_mass_g, "grain mass [g] (instead of d and density)");
  cmd->add_option("--rate-window-s", o->rate_window_s, "span of the local rate used to find the steady window [s]")->capture_default_str();
  cmd->add_option("--edge-margin-s", o->edge_margin_s, "removed at both ends of every steady run [s]")->capture_default_str();
  cmd->add_option("--min-segment-s", o->min_segment_s, "shortest steady run that is fitted [s]")->capture_default_str();
  cmd->add_option("--error-batch-s", o->error_batch_s, "batch length of the standard error [s]")->capture_default_str();
  cmd->add_flag("--follow", o->follow,
                "logs still being written: wait until every log has not changed for --follow-idle-s, then analyse "
                "each up to its last complete line");
  cmd->add_option("--follow-idle-s", o->follow_idle_s, "with --follow: a log unchanged this long has stopped [s]")
      ->capture_default_str();
  cmd->add_option("--follow-timeout-s", o->follow_timeout_s,
                  "with --follow: give up (exit 2) when a log still changes after this long; 0 = wait as long as it "
                  "takes [s]")
      ->capture_default_str();
  cmd->add_flag("--keep-outliers", o->keep_outliers, "keep outlier repeats in the configuration means (they stay flagged)");
  cmd->callback([o, &context] { Run(*o, context); });
}

}  // namespace hopper::apps
