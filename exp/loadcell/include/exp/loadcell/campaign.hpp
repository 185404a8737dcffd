// A campaign of load-cell runs: manifest -> per-file flow rates -> per-configuration table.
//
// Stage 3 of exp/loadcell. A manifest maps log files to their configuration (outlet D, baffle
// length W_B or hopper width W = D + 2 W_B, repeat number, grain diameter and density or grain
// mass). Two forms (docs/loadcell.md has full examples):
//   TOML:  [defaults] outlet_mm = 18.0, grain_diameter_mm = 2.0, grain_density_kg_m3 = 7800.0
//          [read]     time_column, mass_column, delimiter, decimal, time_unit, mass_unit, has_header
//          [[run]]    file = "D18_WB1_r1.csv", baffle_mm = 1.0, repeat = 1  (any default may be
//                     overridden per run; window_s = [a, b] overrides the automatic window;
//                     time_unit, mass_unit give the units of this run's log)
//   CSV:   header file,outlet_mm,baffle_mm,width_mm,repeat,grain_diameter_mm,grain_density_kg_m3,
//          grain_mass_g,window_start_s,window_end_s,time_unit,mass_unit (only file, outlet_mm, repeat and one of
//          baffle_mm / width_mm are required; empty cells mean "not given").
// Paths are relative to the manifest's folder.
//
// Per configuration (same D, W_B, W, d and grain mass): the mean of the used repeats, their
// standard deviation, the standard error sd / sqrt(n), the 95 % interval mean +- t_{0.975, n-1} se
// (Student t quantile, gsl_cdf_tdist_Pinv). A repeat is an outlier (needs >= 4 processed
// repeats) when its leave-one-out prediction error |Q_i - mean_others| exceeds
// t_{n-2}(1 - alpha/(2n)) sqrt(sd_others^2 (1 + 1/(n-1)) + se_i^2) (Bonferroni, alpha = 0.01);
// outliers are flagged and left out of the mean unless keep_outliers. (A median/MAD rule was
// tried first: with five repeats it flagged a third of honest configurations.)
//
//   hopper::loadcell::Manifest m = hopper::loadcell::ReadManifest("manifest.toml", read_options);
//   std::vector<hopper::loadcell::RunOutcome> runs = hopper::loadcell::ProcessRuns(m, flow_options, nullptr);
//   std::vector<hopper::loadcell::ConfigurationSummary> table = hopper::loadcell::SummariseCampaign(runs, {});
#pragma once

#include <nlohmann/json.hpp>

#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/flow_result.hpp"
#include "core/output.hpp"
#include "core/provenance.hpp"
#include "exp/loadcell/flow_rate.hpp"
#include "exp/loadcell/log_reader.hpp"

namespace hopper::loadcell {

// Geometry and grains of one run, SI.
struct RunConfiguration {
  std::string file;   // path as resolved (manifest folder + entry)
  std::string name;   // file stem, used for per-file outputs
  std::string where;  // "manifest.toml:12" for messages
  double outlet_m = 0.0;
  double baffle_m = 0.0;
  double width_m = 0.0;
  double grain_diameter_m = 2e-3;
  double grain_mass_kg = 0.0;
  int repeat = 0;
  std::optional<std::pair<double, double>> window_s;
  // Units of this run's log when its header declares none ("" = the manifest's [read] or the
  // command line); like those, they may not contradict a unit the header declares.
  std::string time_unit, mass_unit;
};

// Fills baffle/width from each other (W = D + 2 W_B) and the grain mass from d and rho when
// grain_mass_kg <= 0. Throws InputError (naming `where`) when they are inconsistent.
void CompleteConfiguration(RunConfiguration* c, double grain_density_kg_m3, bool has_baffle, bool has_width);

struct Manifest {
  std::string path;
  std::string text;          // recorded as provenance
  ReadOptions read;          // base options overridden by the manifest's [read] table
  std::vector<RunConfiguration> runs;
};

// Reads a TOML (.toml) or CSV manifest. Throws InputError with file:line for a bad entry, and
// for two runs that would write the same per-file output (CheckDistinctOutputNames).
Manifest ReadManifest(const std::string& path, const ReadOptions& base);
// Throws InputError naming both files and where they are listed when two runs have the same
// output name (files/<name>.json), e.g. a/run1.csv and b/run1.csv.
void CheckDistinctOutputNames(const std::vector<RunConfiguration>& runs);

struct RunOutcome {
  RunConfiguration config;
  bool ok = false;
  int error_status = 0;      // 2 bad input, 3 numerical failure
  std::string error;         // the message when !ok
  // Valid when ok:
  FlowRateResult result;
  std::string time_column, mass_column, time_unit, mass_unit;
  std::int64_t n_gaps = 0, n_dropped_samples = 0;
  double longest_gap_s = 0.0;
};

// Opens every run's log and checks its header (columns, units, the run's unit options) before
// any is analysed; throws one InputError listing every file that fails, with its manifest entry.
void CheckRunHeaders(const Manifest& manifest);
// Reads and analyses one run; never throws for bad data (the outcome carries the message).
RunOutcome ProcessRun(const RunConfiguration& config, const ReadOptions& read, const FlowRateOptions& flow);
// All runs of a manifest; `progress(done, total)` is called after each (may be null).
std::vector<RunOutcome> ProcessRuns(const Manifest& manifest, const FlowRateOptions& flow,
                                    const std::function<void(std::size_t, std::size_t)>& progress);

struct CampaignOptions {
  bool keep_outliers = false;
  double outlier_alpha = 0.01;  // family-wise false-alarm probability per configuration
};

struct ConfigurationSummary {
  double outlet_m = 0.0, baffle_m = 0.0, width_m = 0.0, grain_diameter_m = 0.0, grain_mass_kg = 0.0;
  int n_repeats = 0;  // runs listed in the manifest
  int n_used = 0;     // runs in the mean (processed and not outliers)
  double q_grains_s = 0.0, q_se_grains_s = 0.0, q_sd_grains_s = 0.0;
  double q_ci95_low_grains_s = 0.0, q_ci95_high_grains_s = 0.0;
  double q_kg_s = 0.0, q_se_kg_s = 0.0;
  std::vector<int> outlier_repeats;
  std::vector<std::string> flags;  // words, e.g. "outlier_repeat_3", "skipped_repeat_2", "pause_repeat_4"
};

// Groups the runs by configuration (sorted by D, then W_B, W, d) and summarises each.
std::vector<ConfigurationSummary> SummariseCampaign(const std::vector<RunOutcome>& runs, const CampaignOptions& options);

// The run's flow-rate block (core/flow_result.hpp; status always steady, method "batch_sandwich",
// dof = error batches - 1, the interval at FlowRateOptions::confidence, 0.95 by default).
FlowRate RunFlowRate(const RunOutcome& run);
// Per-file JSON (see docs/loadcell.md for the keys), with a "provenance" object.
nlohmann::json RunToJson(const RunOutcome& run, const Provenance& provenance);
// The campaign table (columns listed in docs/loadcell.md; '#' lines carry units and provenance).
CsvTable CampaignCsv(const std::vector<ConfigurationSummary>& table, const Provenance& provenance);
// The same table under /campaign/<column> (with "unit" attributes) and per-file results under
// /runs/<column>, plus provenance, written to `path` (the caller passes AtomicOutput::temp_path()).
void WriteCampaignH5(const std::string& path, const std::vector<ConfigurationSummary>& table,
                     const std::vector<RunOutcome>& runs, const Provenance& provenance);

}  // namespace hopper::loadcell
