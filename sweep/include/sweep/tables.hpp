// The sweep's tables, built from whatever is in the run cache (so a local run, an MPI run and a
// Slurm --collect give the same tables): one row per case (DIR/cases.csv) and one per
// configuration, in the columns of the load-cell campaign table plus the varied keys
// (DIR/campaign.csv, DIR/campaign.h5), and DIR/sweep.json. Columns and units: docs/sweeps.md.
//
// Per configuration (the repeats are its seeds; only "steady" repeats are used, n = n_used):
//   Q      = mean of the repeats' Q
//   sd     = sample standard deviation of the repeats (n >= 2)
//   se     = max(sd / sqrt(n), sqrt(sum σ_i²) / n)   σ_i the runs' own σ_Q; n = 1: se = σ_1
//   ci95   = Q ± t(0.975, ν) se,  ν = n − 1 (n >= 2), ν = the run's Q_se_dof (n = 1)
// flags: <status>_seed_<S> for every repeat not used (clogged, not_steady, too_short, failed,
// error, crashed, interrupted, missing), single_repeat, no_valid_repeat, se_from_runs (the runs'
// σ_Q exceeded the scatter).
//
//   std::vector<hopper::sweep::CaseRow> rows = hopper::sweep::ReadCaseRows(plan, cache_dir);
//   hopper::sweep::WriteSweepTables(plan, rows, "out/sweep", provenance);
#pragma once

#include <string>
#include <vector>

#include "core/campaign_columns.hpp"
#include "core/output.hpp"
#include "core/provenance.hpp"
#include "sweep/plan.hpp"

namespace hopper::sweep {

struct CaseRow {
  int index = 0;
  std::string hash;
  std::uint64_t seed = 0;
  double outlet_mm = 0, baffle_mm = 0, width_mm = 0, diameter_mm = 0;  // from the effective scene
  std::string status;   // results.json status, or error / crashed / interrupted / missing
  bool complete = false;
  double q_grains_s = NAN, q_se_grains_s = NAN, q_g_s = NAN, q_se_g_s = NAN, q_se_dof = NAN;
  double warmup_s = NAN, wall_s = NAN;
  std::string message;
};

// Reads every case's results.json (or exit.json when it did not finish) from CACHE/<hash>/.
std::vector<CaseRow> ReadCaseRows(const SweepPlan& plan, const std::string& cache_dir);

// One configuration's row of the campaign table (its columns: core/campaign_columns.hpp).
struct ConfigurationRow : CampaignRow {
  int configuration = 0;
};
std::vector<ConfigurationRow> SummariseConfigurations(const SweepPlan& plan, const std::vector<CaseRow>& rows);

CsvTable CasesCsv(const SweepPlan& plan, const std::vector<CaseRow>& rows, const Provenance& provenance);
CsvTable SweepCampaignCsv(const SweepPlan& plan, const std::vector<ConfigurationRow>& table, const Provenance& provenance);
// DIR/cases.csv, DIR/campaign.csv, DIR/campaign.h5 and DIR/sweep.json (atomically; rewritten:
// they are a function of the cache).
void WriteSweepTables(const SweepPlan& plan, const std::vector<CaseRow>& rows, const std::string& dir,
                      const std::string& cache_dir, const Provenance& provenance);

}  // namespace hopper::sweep
