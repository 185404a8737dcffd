// The sweep tables (sweep/tables.hpp): per-case rows read from the cache, per-configuration
// means over the seeds with the repeat scatter, and the CSV / HDF5 / JSON files.
#include "sweep/tables.hpp"

#include <fmt/format.h>
#include <gsl/gsl_cdf.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "core/h5.hpp"
#include "core/units.hpp"
#include "sweep/runner.hpp"
#include "core/numbers.hpp"
#include "result_cells.hpp"

namespace hopper::sweep {
namespace {

using nlohmann::json;



// CSV cell text, double-quoted when it holds a comma, a quote or a line break.
std::string Text(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) {
    if (c == '"') q += '"';
    q += (c == '\n' || c == '\r') ? ' ' : c;
  }
  return q + "\"";
}


json JsonNumber(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

std::vector<std::string> UnitComments() {
  return {"units: lengths mm (D outlet, W_B baffle length, W = D + 2 W_B, d grain diameter); Q in grains/s and g/s; "
          "warmup_s and wall_s in s (wall_s: the flow phase of the run)",
          "varied keys: the TOML value of each dotted scene key as assigned (empty: not assigned by that configuration)"};
}

}  // namespace

std::vector<CaseRow> ReadCaseRows(const SweepPlan& plan, const std::string& cache_dir) {
  std::vector<CaseRow> rows;
  for (const SweepCase& c : plan.cases) {
    CaseRow r;
    r.index = c.index;
    r.hash = c.hash;
    r.seed = c.seed;
    r.outlet_mm = MToMm(c.scene.geometry.outlet_m);
    r.baffle_mm = MToMm(c.scene.geometry.baffle_length_m);
    r.width_mm = MToMm(c.scene.geometry.width_m);
    r.diameter_mm = MToMm(c.scene.grains.diameter_m);
    const std::string dir = CaseDir(cache_dir, c.hash);
    if (CaseComplete(dir)) {
      std::ifstream in(dir + "/results.json");
      const json j = json::parse(in);
      r.complete = true;
      r.status = j["status"].get<std::string>();
      r.q_grains_s = JsonNumberAt(j, "Q_grains_per_s");
      r.q_se_grains_s = JsonNumberAt(j, "Q_se_grains_per_s");
      r.q_g_s = JsonNumberAt(j, "Q_g_per_s");
      r.q_se_g_s = JsonNumberAt(j, "Q_se_g_per_s");
      r.q_se_dof = JsonNumberAt(j, "Q_se_dof");
      r.warmup_s = JsonNumberAt(j, "warmup_s");
      r.wall_s = JsonNumberAt(j, "wall_s");
      if (j.contains("message") && j["message"].is_string()) r.message = j["message"].get<std::string>();
    } else if (std::ifstream in(dir + "/exit.json"); in) {
      const json j = json::parse(in, nullptr, false);
      const bool interrupted = !j.is_discarded() && j.value("interrupted", false);
      const bool signalled = !j.is_discarded() && j.contains("signal") && j["signal"].is_number();
      const int status = !j.is_discarded() && j.contains("exit_status") && j["exit_status"].is_number() ? j["exit_status"].get<int>() : -1;
      r.status = interrupted ? "interrupted" : signalled ? "crashed" : status == 3 ? "failed" : "error";
      r.message = j.is_discarded() ? "unreadable exit.json" : j.value("reason", "");
      r.wall_s = j.is_discarded() ? NAN : JsonNumberAt(j, "wall_s");
    } else {
      r.status = "missing";
      r.message = "not run yet";
    }
    rows.push_back(r);
  }
  return rows;
}

std::vector<ConfigurationRow> SummariseConfigurations(const SweepPlan& plan, const std::vector<CaseRow>& rows) {
  std::vector<ConfigurationRow> table(plan.configurations.size());
  for (std::size_t ci = 0; ci < table.size(); ++ci) {
    ConfigurationRow& t = table[ci];
    t.configuration = static_cast<int>(ci);
    std::vector<const CaseRow*> used;
    for (const SweepCase& c : plan.cases) {
      if (c.configuration != static_cast<int>(ci)) continue;
      const CaseRow& r = rows[c.index];
      t.outlet_mm = r.outlet_mm, t.baffle_mm = r.baffle_mm, t.width_mm = r.width_mm, t.diameter_mm = r.diameter_mm;
      ++t.n_repeats;
      if (r.status == "steady" && std::isfinite(r.q_grains_s) && std::isfinite(r.q_se_grains_s)) used.push_back(&r);
      else t.flags.push_back(fmt::format("{}_seed_{}", r.status, r.seed));
    }
    t.n_used = static_cast<int>(used.size());
    if (used.empty()) {
      t.flags.push_back("no_valid_repeat");
      continue;
    }
    const double n = static_cast<double>(used.size());
    // Mean, scatter and standard error of one quantity (grains/s or g/s) over the used repeats.
    auto summarise = [&](auto q, auto q_se, double* mean, double* sd, double* se, bool* from_runs) {
      double sum = 0, var_runs = 0;
      for (const CaseRow* r : used) sum += q(*r), var_runs += q_se(*r) * q_se(*r);
      *mean = sum / n;
      double ss = 0;
      for (const CaseRow* r : used) ss += (q(*r) - *mean) * (q(*r) - *mean);
      *sd = used.size() >= 2 ? std::sqrt(ss / (n - 1)) : NAN;
      const double se_scatter = used.size() >= 2 ? *sd / std::sqrt(n) : 0.0;
      const double se_runs = std::sqrt(var_runs) / n;
      *from_runs = se_runs > se_scatter;
      *se = std::max(se_scatter, se_runs);
    };
    bool from_runs = false, from_runs_g = false;
    double sd_g = NAN;
    summarise([](const CaseRow& r) { return r.q_grains_s; }, [](const CaseRow& r) { return r.q_se_grains_s; }, &t.q_grains_s,
              &t.q_sd_grains_s, &t.q_se_grains_s, &from_runs);
    summarise([](const CaseRow& r) { return r.q_g_s; }, [](const CaseRow& r) { return r.q_se_g_s; }, &t.q_g_s, &sd_g, &t.q_se_g_s,
              &from_runs_g);
    const double dof = used.size() >= 2 ? n - 1 : used.front()->q_se_dof;
    const double t975 = std::isfinite(dof) && dof > 0 ? gsl_cdf_tdist_Pinv(0.975, dof) : gsl_cdf_ugaussian_Pinv(0.975);
    t.q_ci95_low_grains_s = t.q_grains_s - t975 * t.q_se_grains_s;
    t.q_ci95_high_grains_s = t.q_grains_s + t975 * t.q_se_grains_s;
    if (used.size() == 1) t.flags.push_back("single_repeat");
    else if (from_runs) t.flags.push_back("se_from_runs");
  }
  return table;
}

CsvTable CasesCsv(const SweepPlan& plan, const std::vector<CaseRow>& rows, const Provenance& provenance) {
  CsvTable t;
  t.comments = ToCsvComments(provenance);
  t.comments.push_back(fmt::format("hopperflow sweep {}: one row per case (configuration x seed); cache key = case_hash", plan.name));
  for (const std::string& c : UnitComments()) t.comments.push_back(c);
  t.comments.push_back("status: the run's flow status (steady, clogged, not_steady, too_short, no_flow, failed) or error / crashed / "
                       "interrupted / missing when it has no results");
  t.columns = {"case_hash"};
  for (const std::string& k : plan.keys) t.columns.push_back(k);
  for (const char* c : {"seed", "D_mm", "W_B_mm", "W_mm", "d_mm", "status", "Q_grains_per_s", "Q_se_grains_per_s", "Q_g_per_s",
                        "Q_se_g_per_s", "warmup_s", "wall_s", "message"})
    t.columns.push_back(c);
  for (const CaseRow& r : rows) {
    std::vector<std::string> row = {r.hash};
    for (const std::string& k : plan.keys) row.push_back(Text(detail::AssignedValue(plan.cases[r.index].assignments, k)));
    for (const std::string& s :
         {std::to_string(r.seed), detail::CsvCell(r.outlet_mm), detail::CsvCell(r.baffle_mm), detail::CsvCell(r.width_mm), detail::CsvCell(r.diameter_mm), r.status,
          detail::CsvCell(r.q_grains_s), detail::CsvCell(r.q_se_grains_s), detail::CsvCell(r.q_g_s), detail::CsvCell(r.q_se_g_s), detail::CsvCell(r.warmup_s), detail::CsvCell(r.wall_s), Text(r.message)})
      row.push_back(s);
    t.rows.push_back(row);
  }
  return t;
}

CsvTable SweepCampaignCsv(const SweepPlan& plan, const std::vector<ConfigurationRow>& table, const Provenance& provenance) {
  CsvTable t;
  t.comments = ToCsvComments(provenance);
  t.comments.push_back(fmt::format("hopperflow sweep {}: one row per configuration (the varied keys), the seeds are its repeats",
                                   plan.name));
  for (const std::string& c : UnitComments()) t.comments.push_back(c);
  t.comments.push_back("Q = mean over the steady repeats (n_used); sd = their sample standard deviation; se = max(sd/sqrt(n), "
                       "sqrt(sum sigma_Q_i^2)/n) with sigma_Q_i each run's own standard error (n = 1: se = sigma_Q_1)");
  t.comments.push_back("ci95 = Q +- t(0.975, nu) se with nu = n_used - 1 (n_used = 1: nu = the run's Q_se_dof)");
  t.comments.push_back("flags: ';'-separated words (<status>_seed_S for a repeat not used, single_repeat, no_valid_repeat, "
                       "se_from_runs)");
  for (const std::string& k : plan.keys) t.columns.push_back(k);
  for (const std::string& c : CampaignColumnNames()) t.columns.push_back(c);
  for (const ConfigurationRow& s : table) {
    std::vector<std::string> row;
    for (const std::string& k : plan.keys) row.push_back(Text(detail::AssignedValue(plan.configurations[s.configuration], k)));
    for (const std::string& c : CampaignCells(s, MissingCell::kEmpty)) row.push_back(c);
    t.rows.push_back(row);
  }
  return t;
}

namespace {

void WriteH5(const std::string& path, const SweepPlan& plan, const std::vector<CaseRow>& rows,
             const std::vector<ConfigurationRow>& table, const Provenance& provenance) {
  H5File f = H5File::Create(path);
  WriteProvenance(f.id(), provenance);
  H5EnsureGroup(f.id(), "/cases");
  const hsize_t m = rows.size();
  WriteCampaignColumnsH5(f.id(), std::vector<CampaignRow>(table.begin(), table.end()));
  if (!table.empty())
    for (const std::string& k : plan.keys) {
      std::vector<std::string> v;
      for (const ConfigurationRow& s : table) v.push_back(detail::AssignedValue(plan.configurations[s.configuration], k));
      H5WriteStrings(f.id(), "/campaign/" + k, v);
    }
  auto case_column = [&](const std::string& name, const std::string& unit, auto get) {
    std::vector<double> v;
    for (const CaseRow& r : rows) v.push_back(get(r));
    if (m) H5WriteDoubles(f.id(), "/cases/" + name, v, {m}, unit);
  };
  case_column("Q_grains_per_s", "1/s", [](const auto& r) { return r.q_grains_s; });
  case_column("Q_se_grains_per_s", "1/s", [](const auto& r) { return r.q_se_grains_s; });
  case_column("Q_g_per_s", "g/s", [](const auto& r) { return r.q_g_s; });
  case_column("Q_se_g_per_s", "g/s", [](const auto& r) { return r.q_se_g_s; });
  case_column("D_mm", "mm", [](const auto& r) { return r.outlet_mm; });
  case_column("W_B_mm", "mm", [](const auto& r) { return r.baffle_mm; });
  case_column("W_mm", "mm", [](const auto& r) { return r.width_mm; });
  case_column("d_mm", "mm", [](const auto& r) { return r.diameter_mm; });
  case_column("warmup_s", "s", [](const auto& r) { return r.warmup_s; });
  case_column("wall_s", "s", [](const auto& r) { return r.wall_s; });
  if (m) {
    std::vector<std::string> hash, status, message;
    std::vector<std::int64_t> seed, config;
    for (const CaseRow& r : rows) {
      hash.push_back(r.hash), status.push_back(r.status), message.push_back(r.message);
      seed.push_back(static_cast<std::int64_t>(r.seed)), config.push_back(plan.cases[r.index].configuration);
    }
    H5WriteStrings(f.id(), "/cases/case_hash", hash);
    H5WriteStrings(f.id(), "/cases/status", status);
    H5WriteStrings(f.id(), "/cases/message", message);
    H5WriteInts(f.id(), "/cases/seed", seed, {m}, "1");
    H5WriteInts(f.id(), "/cases/configuration", config, {m}, "1");
  }
  f.Close();
}

}  // namespace

void WriteSweepTables(const SweepPlan& plan, const std::vector<CaseRow>& rows, const std::string& dir,
                      const std::string& cache_dir, const Provenance& provenance) {
  std::filesystem::create_directories(dir);
  const std::vector<ConfigurationRow> table = SummariseConfigurations(plan, rows);
  WriteCsvAtomic(dir + "/cases.csv", CasesCsv(plan, rows, provenance), true);
  WriteCsvAtomic(dir + "/campaign.csv", SweepCampaignCsv(plan, table, provenance), true);
  {
    AtomicOutput h5(dir + "/campaign.h5", true);
    WriteH5(h5.temp_path(), plan, rows, table, provenance);
    h5.Commit();
  }
  json cases = json::array();
  for (const CaseRow& r : rows) {
    json keys = json::object();
    for (const Assignment& a : plan.cases[r.index].assignments) keys[a.key] = a.value_text;
    cases.push_back({{"index", r.index}, {"case_hash", r.hash}, {"configuration", plan.cases[r.index].configuration},
                     {"keys", keys}, {"seed", r.seed}, {"D_mm", r.outlet_mm}, {"W_B_mm", r.baffle_mm}, {"W_mm", r.width_mm},
                     {"d_mm", r.diameter_mm}, {"status", r.status}, {"Q_grains_per_s", JsonNumber(r.q_grains_s)},
                     {"Q_se_grains_per_s", JsonNumber(r.q_se_grains_s)}, {"Q_g_per_s", JsonNumber(r.q_g_s)},
                     {"Q_se_g_per_s", JsonNumber(r.q_se_g_s)}, {"warmup_s", JsonNumber(r.warmup_s)}, {"wall_s", JsonNumber(r.wall_s)},
                     {"message", r.message}, {"dir", CaseDir(cache_dir, r.hash)}});
  }
  json configurations = json::array();
  for (const ConfigurationRow& s : table) {
    json keys = json::object();
    for (const Assignment& a : plan.configurations[s.configuration]) keys[a.key] = a.value_text;
    configurations.push_back({{"configuration", s.configuration}, {"keys", keys}, {"D_mm", s.outlet_mm}, {"W_B_mm", s.baffle_mm},
                              {"W_mm", s.width_mm}, {"d_mm", s.diameter_mm}, {"n_repeats", s.n_repeats}, {"n_used", s.n_used},
                              {"Q_grains_per_s", JsonNumber(s.q_grains_s)}, {"Q_se_grains_per_s", JsonNumber(s.q_se_grains_s)},
                              {"Q_sd_grains_per_s", JsonNumber(s.q_sd_grains_s)},
                              {"Q_ci95_grains_per_s", {JsonNumber(s.q_ci95_low_grains_s), JsonNumber(s.q_ci95_high_grains_s)}},
                              {"Q_g_per_s", JsonNumber(s.q_g_s)}, {"Q_se_g_per_s", JsonNumber(s.q_se_g_s)}, {"flags", s.flags}});
  }
  json j = {{"sweep", plan.name},     {"sweep_file", plan.path},  {"scene", plan.scene_path}, {"combine", plan.combine},
            {"seeds", plan.seeds},    {"keys", plan.keys},        {"engine_version", kEngineVersion},
            {"cache", cache_dir},     {"cases", cases},           {"configurations", configurations},
            {"provenance", ToJson(provenance)}};
  j["duration_s"] = plan.duration_s ? json(*plan.duration_s) : json(nullptr);
  WriteJsonAtomic(dir + "/sweep.json", j, true);
}

}  // namespace hopper::sweep
