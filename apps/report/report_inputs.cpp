// Step 1 of hopper report: find the parts of a study by their file names and read them.
//
// Parts and the files that identify them (docs/report.md):
//   lab            DIR/campaign.csv of `hopper rate --manifest` (+ DIR/files/*.json per run)
//   fit            DIR/*.json of `hopper fit` (objects with a "law" key)
//   sim            DIR/**/results.json (+ results.h5: /outlet_profile, /transition_height, /fields)
//   sweep          DIR/campaign.csv + DIR/cases.csv (+ sweep.json) of `hopper sweep`
//   calibration    DIR/calibration.json of `hopper calibrate`
//   video          DIR/**/*tracks.h5 of `hopper track`
//   speed_vs_error DIR/table.md of hopper study speed-error
// Every file read is listed in json["inputs"] with its size, SHA-256 and modification time.
// Numbers keep the units of their source (mm, grains/s, g/s, s) and their key names.
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "cg/coarse_graining.hpp"
#include "core/machine.hpp"
#include "core/error.hpp"
#include "core/flow_result.hpp"
#include "core/h5.hpp"
#include "core/hash.hpp"
#include "core/log.hpp"
#include "core/provenance.hpp"
#include "exp/loadcell/log_reader.hpp"
#include "core/csv_read.hpp"
#include "fit/fit_law.hpp"
#include "report/report.hpp"
#include "core/numbers.hpp"
#include "report/figure_builder.hpp"

namespace hopper::report {

namespace fs = std::filesystem;
using nlohmann::json;

bool ReportOptions::Validate(std::string* why) const {
  if (out.empty()) {
    *why = "--out report.html is required (or give the demo folder: hopper report out/demo)";
    return false;
  }
  if (fs::path(out).extension() != ".html") {
    *why = fmt::format("--out = \"{}\": expected a file name ending in .html", out);
    return false;
  }
  if (demo_dir.empty() && lab_dir.empty() && fit_dir.empty() && sim_dir.empty() && sweep_dir.empty() &&
      calibration_dir.empty() && video_dir.empty() && speed_dir.empty()) {
    *why = "no input: give the demo folder (hopper report out/demo) or --lab/--sim/--fit/--sweep/--calibration/--video DIR";
    return false;
  }
  return true;
}

namespace {

std::string FileTimeUtc(const fs::path& p) {
  const auto ft = fs::last_write_time(p);
  const auto st = std::chrono::time_point_cast<std::chrono::seconds>(
      ft - fs::file_time_type::clock::now() + std::chrono::system_clock::now());
  const std::time_t t = std::chrono::system_clock::to_time_t(st);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

// The reader's state: the report object and the list of inputs.
struct Reader {
  ReportData* data;
  std::set<std::string> recorded;

  // Lists a file as an input of `part` (once), with its SHA-256.
  void Record(const std::string& part, const fs::path& path, const json& provenance = json()) {
    const std::string p = fs::absolute(path).lexically_normal().string();
    if (!recorded.insert(p).second) return;
    json in;
    in["part"] = part;
    in["path"] = p;
    in["bytes"] = static_cast<std::int64_t>(fs::file_size(path));
    in["sha256"] = Sha256FileHex(path.string());
    in["modified_utc"] = FileTimeUtc(path);
    if (provenance.is_object()) {
      json pv;
      for (const char* k : {"version", "git_commit", "command", "config_path", "created_utc", "seed"})
        if (provenance.contains(k)) pv[k] = provenance[k];
      // The configuration text once per distinct text (a campaign's files share the manifest).
      if (provenance.contains("config") && provenance["config"].is_string() && !provenance["config"].get<std::string>().empty()) {
        const std::string text = provenance["config"].get<std::string>();
        const std::string key = Sha256Hex(text);
        pv["config_sha256"] = key;
        json& c = data->json["configs"][key];
        c["text"] = text;
        c["config_path"] = provenance.value("config_path", std::string());
        c["used_by"].push_back(p);
      }
      in["provenance"] = pv;
    }
    data->json["inputs"].push_back(in);
  }

  json ReadJson(const std::string& part, const fs::path& path) {
    std::ifstream f(path);
    if (!f) throw InputError(fmt::format("{}: cannot be read", path.string()));
    json j;
    try {
      f >> j;
    } catch (const json::exception& e) {
      throw InputError(fmt::format("{}: not valid JSON ({})", path.string(), e.what()));
    }
    Record(part, path, j.is_object() && j.contains("provenance") ? j["provenance"] : json());
    return j;
  }

  CsvInput ReadCsv(const std::string& part, const fs::path& path) {
    CsvInput t = ReadCsvInput(path.string());
    Record(part, path);
    return t;
  }
};

// Directories at most `depth` levels below `root` (root included) holding a file `name`.
std::vector<fs::path> DirsWith(const fs::path& root, const std::string& name, int depth) {
  std::vector<fs::path> found;
  if (!fs::is_directory(root)) return found;
  if (fs::exists(root / name)) found.push_back(root);
  if (depth == 0) return found;
  std::vector<fs::path> subs;
  for (const auto& e : fs::directory_iterator(root))
    if (e.is_directory()) subs.push_back(e.path());
  std::sort(subs.begin(), subs.end());
  for (const fs::path& s : subs)
    for (const fs::path& f : DirsWith(s, name, depth - 1)) found.push_back(f);
  return found;
}


// One row of a numeric CSV table: numbers as numbers, empty/NaN cells as null, the rest as text.
json RowToJson(const CsvInput& t, int row) {
  json r = json::object();
  for (int c = 0; c < static_cast<int>(t.columns.size()); ++c) {
    const std::string& cell = t.rows[row][c];
    if (t.IsEmpty(row, c)) {
      r[t.columns[c]] = nullptr;
      continue;
    }
    char* end = nullptr;
    const double v = std::strtod(cell.c_str(), &end);
    if (end == cell.c_str() + cell.size() && std::isfinite(v))
      r[t.columns[c]] = v;
    else
      r[t.columns[c]] = cell;
  }
  return r;
}

// ---- part location ---------------------------------------------------------------------------

struct PartPlace {
  std::string dir;  // empty: missing
  std::string how;  // "--lab", "found in the demo folder", ...
  std::string reason;
};

// A folder given on the command line must exist; a part looked for in the demo folder may not.
PartPlace Given(const std::string& dir, const std::string& flag, const std::string& needed) {
  PartPlace p;
  if (!fs::is_directory(dir)) throw InputError(fmt::format("{} {}: no such folder", flag, dir));
  if (!needed.empty() && !fs::exists(fs::path(dir) / needed))
    throw InputError(fmt::format("{} {}: no {} in that folder", flag, dir, needed));
  p.dir = dir;
  p.how = flag;
  return p;
}

PartPlace FindInDemo(const std::string& demo, const std::string& file, const std::string& what,
                     const std::vector<std::string>& exclude_with = {}) {
  PartPlace p;
  if (demo.empty()) {
    p.reason = fmt::format("not given ({})", what);
    return p;
  }
  for (const fs::path& d : DirsWith(demo, file, 2)) {
    bool excluded = false;
    for (const std::string& x : exclude_with) excluded = excluded || fs::exists(d / x);
    if (excluded) continue;
    p.dir = d.string();
    p.how = "found in " + demo;
    return p;
  }
  p.reason = fmt::format("no {} within two levels of {} ({})", file, demo, what);
  return p;
}

void SetPart(ReportData* data, const std::string& name, const PartPlace& p) {
  json j;
  j["status"] = p.dir.empty() ? "missing" : "found";
  if (!p.dir.empty()) {
    j["path"] = fs::absolute(p.dir).lexically_normal().string();
    j["how"] = p.how;
  } else {
    j["reason"] = p.reason;
  }
  data->json["parts"][name] = j;
}

void MarkMissing(ReportData* data, const std::string& name, const std::string& reason) {
  json& j = data->json["parts"][name];
  j["status"] = "missing";
  j["reason"] = reason;
}

// ---- lab -------------------------------------------------------------------------------------

void ReadTraces(Reader* r, const fs::path& lab, const json& runs);

void LoadLab(Reader* r, const fs::path& dir) {
  const CsvInput t = r->ReadCsv("lab", dir / "campaign.csv");
  json lab;
  lab["campaign_csv"] = fs::absolute(dir / "campaign.csv").lexically_normal().string();
  for (const char* c : {"D_mm", "W_B_mm", "d_mm", "Q_grains_per_s", "Q_se_grains_per_s"}) t.Column(c);
  lab["configurations"] = json::array();
  for (int i = 0; i < static_cast<int>(t.rows.size()); ++i) lab["configurations"].push_back(RowToJson(t, i));
  lab["runs"] = json::array();
  std::vector<fs::path> files;
  if (fs::is_directory(dir / "files"))
    for (const auto& e : fs::directory_iterator(dir / "files"))
      if (e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const fs::path& f : files) {
    const json j = r->ReadJson("lab", f);
    json run;
    run["json"] = f.string();
    run["file"] = j.value("file", "");
    const json c = j.value("configuration", json::object());
    run["D_mm"] = JsonNumber(JsonNumberAt(c, "D_mm"));
    run["W_B_mm"] = JsonNumber(JsonNumberAt(c, "W_B_mm"));
    run["repeat"] = c.value("repeat", 0);
    for (const char* k : {"Q_g_per_s", "Q_se_g_per_s", "Q_grains_per_s", "Q_se_grains_per_s", "steady_duration_s"})
      run[k] = JsonNumber(JsonNumberAt(j, k));
    run["window_s"] = j.value("window_s", json::array());
    run["flags"] = j.value("flags", json::array());
    lab["runs"].push_back(run);
  }
  r->data->json["lab"] = lab;
  ReadTraces(r, dir, lab["runs"]);
}

// The log of the first repeat of each configuration, thinned to at most 1500 points.
void ReadTraces(Reader* r, const fs::path& lab, const json& runs) {
  std::set<std::pair<double, double>> done;
  for (const json& run : runs) {
    const double D = run["D_mm"].is_number() ? run["D_mm"].get<double>() : NAN;
    const double W = run["W_B_mm"].is_number() ? run["W_B_mm"].get<double>() : NAN;
    if (!std::isfinite(D) || !std::isfinite(W) || done.count({D, W})) continue;
    if (!run["window_s"].is_array() || run["window_s"].size() != 2 || !run["Q_g_per_s"].is_number()) continue;
    fs::path log = run["file"].get<std::string>();
    if (log.is_relative() && !fs::exists(log)) log = lab / log;
    if (!fs::exists(log)) {
      LogWarning("report: load-cell log {} of {} not found; no trace for D = {} mm, W_B = {} mm",
                 run["file"].get<std::string>(), run["json"].get<std::string>(), D, W);
      continue;
    }
    // The reader's warnings (gaps) were reported by hopper rate already: passed on as debug.
    LogSink previous = SetLogSink(nullptr);
    SetLogSink([&previous](LogLevel level, std::string_view m) {
      const LogLevel shown = level == LogLevel::kWarning ? LogLevel::kDebug : level;
      if (previous && GetLogThreshold() <= shown) previous(shown, m);
    });
    loadcell::LoadcellLog l;
    try {
      l = loadcell::ReadLoadcellLog(log.string(), loadcell::ReadOptions{});
    } catch (...) {
      SetLogSink(previous);
      throw;
    }
    SetLogSink(previous);
    r->Record("lab", log);
    Trace tr;
    tr.file = fs::absolute(log).lexically_normal().string();
    tr.D_mm = D;
    tr.W_B_mm = W;
    tr.repeat = run["repeat"].get<int>();
    const std::size_t step = std::max<std::size_t>(1, (l.size() + 1499) / 1500);
    for (std::size_t i = 0; i < l.size(); i += step) {
      tr.time_s.push_back(l.time_s[i]);
      tr.mass_g.push_back(l.mass_kg[i] * 1e3);
    }
    tr.window_start_s = run["window_s"][0].get<double>();
    tr.window_end_s = run["window_s"][1].get<double>();
    tr.Q_g_per_s = run["Q_g_per_s"].get<double>();
    tr.Q_se_g_per_s = run["Q_se_g_per_s"].is_number() ? run["Q_se_g_per_s"].get<double>() : NAN;
    r->data->traces.push_back(std::move(tr));
    done.insert({D, W});
  }
}

// ---- fits ------------------------------------------------------------------------------------

json FitSummary(const json& j) {
  json s;
  for (const char* k : {"law", "equation", "converged", "y0_mode", "sigma_source", "n_points", "dof", "chi2",
                        "chi2_per_dof", "chi2_p_value", "r2", "g_star_m_s2"})
    if (j.contains(k)) s[k] = j[k];
  s["parameters"] = json::array();
  for (const json& p : j.value("parameters", json::array())) {
    json q;
    for (const char* k : {"name", "unit", "value", "sigma", "ci95_low", "ci95_high", "fixed", "identifiable", "note"})
      if (p.contains(k)) q[k] = p[k];
    s["parameters"].push_back(q);
  }
  if (j.contains("data")) {
    s["data_path"] = j["data"].value("path", "");
    if (j["data"].contains("sigma_model")) s["sigma_model"] = j["data"]["sigma_model"];
  }
  return s;
}

void LoadFits(Reader* r, const fs::path& dir) {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  json fits = json::array();
  for (const fs::path& f : files) {
    const json j = r->ReadJson("fit", f);
    if (!j.is_object() || !j.contains("law") || !j.contains("parameters")) continue;
    json s = FitSummary(j);
    s["name"] = f.stem().string();
    s["file"] = fs::absolute(f).lexically_normal().string();
    fits.push_back(s);
  }
  if (fits.empty()) {
    MarkMissing(r->data, "fit", fmt::format("no hopper fit JSON (an object with \"law\") in {}", dir.string()));
    return;
  }
  r->data->json["fits"] = fits;
}

// ---- simulations -----------------------------------------------------------------------------

FieldMap ReadFieldMap(hid_t f, const std::string& group) {
  FieldMap m;
  const cg::Fields fields = cg::ReadFields(f, group);
  for (int i = 0; i < fields.grid.nx; ++i) m.x_mm.push_back((fields.grid.x0_m + (i + 0.5) * fields.grid.dx_m) * 1e3);
  for (int j = 0; j < fields.grid.ny; ++j) m.y_mm.push_back((fields.grid.y0_m + (j + 0.5) * fields.grid.dy_m) * 1e3);
  m.vy_m_s = fields.vy_m_s;
  m.packing_fraction = fields.packing_fraction;
  return m;
}

json SimSummary(const json& j, const fs::path& dir) {
  json s;
  s["dir"] = fs::absolute(dir).lexically_normal().string();
  s["name"] = dir.filename().string();
  for (const char* k : {"scene", "message", "grains", "dt_s", "simulated_s", "wall_s", "warmup_s", "clog_time_s", "net_crossings",
                        "mean_grain_mass_kg"})
    if (j.contains(k)) s[k] = j[k];
  for (const std::string& k : FlowRateJsonKeys())  // the flow-rate block (docs/formats.md)
    if (j.contains(k)) s[k] = j[k];
  if (j.contains("geometry")) {
    const json& g = j["geometry"];
    s["D_mm"] = g.value("outlet_mm", json(nullptr));
    s["W_B_mm"] = g.value("baffle_length_mm", json(nullptr));
    s["W_mm"] = g.value("width_mm", json(nullptr));
    s["d_mm"] = g.value("diameter_mm", json(nullptr));
  }
  if (j.contains("fields")) {
    const json& f = j["fields"];
    json fs_;
    for (const char* k : {"snapshots", "Q_profile_grains_per_s", "Q_profile_se_grains_per_s", "outlet_profile", "janda",
                          "transition_height", "started_before_steady"})
      if (f.contains(k)) fs_[k] = f[k];
    s["fields"] = fs_;
  }
  return s;
}

void LoadSims(Reader* r, const fs::path& dir, const std::string& exclude_dir) {
  json runs = json::array();
  for (const fs::path& d : DirsWith(dir, "results.json", 2)) {
    if (!exclude_dir.empty() && fs::absolute(d).string().rfind(fs::absolute(exclude_dir).string(), 0) == 0) continue;
    const json j = r->ReadJson("sim", d / "results.json");
    runs.push_back(SimSummary(j, d));
    ProfileArrays profile, transition;
    FieldMap map;
    if (fs::exists(d / "results.h5")) {
      H5File h5 = H5File::OpenRead((d / "results.h5").string());
      r->Record("sim", d / "results.h5");
      for (const char* k : {"x_m", "x_over_R", "packing_fraction", "packing_fraction_se", "phi_over_phi_c", "vy_m_s",
                            "vy_m_s_se", "v_over_v_c", "flux_kg_m_s", "flux_kg_m_s_se"})
        if (H5Exists(h5.id(), std::string("/outlet_profile/") + k))
          profile.columns[k] = H5ReadDoubles(h5.id(), std::string("/outlet_profile/") + k);
      if (H5Exists(h5.id(), "/outlet_profile") && H5HasAttribute(h5.id(), "/outlet_profile", "janda_nu"))
        runs.back()["janda_nu"] = JsonNumber(H5GetDoubleAttribute(h5.id(), "/outlet_profile", "janda_nu"));
      for (const char* k : {"y_m", "dv_m_s", "dv_m_s_se"})
        if (H5Exists(h5.id(), std::string("/transition_height/") + k))
          transition.columns[k] = H5ReadDoubles(h5.id(), std::string("/transition_height/") + k);
      if (H5Exists(h5.id(), "/fields/vy_m_s")) map = ReadFieldMap(h5.id(), "/fields");
    }
    r->data->sim_profiles.push_back(profile);
    r->data->sim_transition.push_back(transition);
    r->data->sim_fields.push_back(map);
  }
  if (runs.empty()) {
    MarkMissing(r->data, "sim", fmt::format("no results.json within two levels of {}", dir.string()));
    return;
  }
  r->data->json["sim"]["runs"] = runs;
}

// ---- sweep, calibration ----------------------------------------------------------------------

const std::set<std::string>& CampaignColumns() {
  static const std::set<std::string> s = {"D_mm", "W_B_mm", "W_mm", "d_mm", "n_repeats", "n_used", "Q_grains_per_s",
                                          "Q_se_grains_per_s", "Q_sd_grains_per_s", "Q_ci95_low_grains_per_s",
                                          "Q_ci95_high_grains_per_s", "Q_g_per_s", "Q_se_g_per_s", "flags"};
  return s;
}

void LoadSweep(Reader* r, const fs::path& dir) {
  json sweep;
  sweep["dir"] = fs::absolute(dir).lexically_normal().string();
  const CsvInput t = r->ReadCsv("sweep", dir / "campaign.csv");
  for (const char* c : {"D_mm", "W_B_mm", "d_mm", "Q_grains_per_s", "Q_se_grains_per_s"}) t.Column(c);
  sweep["varied_columns"] = json::array();
  for (const std::string& c : t.columns)
    if (!CampaignColumns().count(c)) sweep["varied_columns"].push_back(c);
  sweep["configurations"] = json::array();
  for (int i = 0; i < static_cast<int>(t.rows.size()); ++i) sweep["configurations"].push_back(RowToJson(t, i));
  if (fs::exists(dir / "cases.csv")) {
    const CsvInput c = r->ReadCsv("sweep", dir / "cases.csv");
    sweep["cases"] = json::array();
    for (int i = 0; i < static_cast<int>(c.rows.size()); ++i) sweep["cases"].push_back(RowToJson(c, i));
  }
  if (fs::exists(dir / "sweep.json")) {
    const json j = r->ReadJson("sweep", dir / "sweep.json");
    for (const char* k : {"name", "file", "scene", "combine", "seeds", "keys", "engine_version", "n_cases"})
      if (j.is_object() && j.contains(k)) sweep["sweep_json"][k] = j[k];
  }
  r->data->json["sweep"] = sweep;
}

void LoadCalibration(Reader* r, const fs::path& dir) {
  json j = r->ReadJson("calibration", dir / "calibration.json");
  if (!j.is_object()) throw InputError(fmt::format("{}: expected a JSON object", (dir / "calibration.json").string()));
  j.erase("provenance");
  j["file"] = fs::absolute(dir / "calibration.json").lexically_normal().string();
  // The confirmation sweep as rows (calibration.json holds it as columns W_B_mm, Q_..., status).
  if (j.contains("confirmation") && j["confirmation"].is_object() && j["confirmation"].contains("W_B_mm") &&
      j["confirmation"]["W_B_mm"].is_array()) {
    const json& c = j["confirmation"];
    json rows = json::array();
    for (std::size_t i = 0; i < c["W_B_mm"].size(); ++i) {
      json row;
      for (const char* k : {"W_B_mm", "Q_grains_per_s", "Q_se_grains_per_s", "status", "Q_lab_grains_per_s", "Q_lab_se_grains_per_s"})
        if (c.contains(k) && c[k].is_array() && i < c[k].size()) row[k] = c[k][i];
      rows.push_back(row);
    }
    j["confirmation_rows"] = rows;
  }
  // Posterior samples (calibration.h5), at most 2000 of them for the figure.
  if (fs::exists(dir / "calibration.h5")) {
    H5File h5 = H5File::OpenRead((dir / "calibration.h5").string());
    r->Record("calibration", dir / "calibration.h5");
    if (H5Exists(h5.id(), "/posterior/samples")) {
      std::vector<hsize_t> dims;
      const std::vector<double> v = H5ReadDoubles(h5.id(), "/posterior/samples", &dims);
      if (dims.size() == 2 && dims[1] >= 2) {
        const std::size_t n = dims[0], step = std::max<std::size_t>(1, (n + 1999) / 2000);
        for (std::size_t i = 0; i < n; i += step) r->data->posterior_samples.push_back({v[i * dims[1]], v[i * dims[1] + 1]});
      }
    }
  }
  r->data->json["calibration"] = j;
}

// ---- video, speed-versus-error ---------------------------------------------------------------

void LoadVideo(Reader* r, const fs::path& dir) {
  std::vector<fs::path> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (e.is_regular_file() && n.size() >= 9 && n.substr(n.size() - 9) == "tracks.h5") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  json clips = json::array();
  for (const fs::path& f : files) {
    H5File h5 = H5File::OpenRead(f.string());
    r->Record("video", f);
    json c;
    c["file"] = fs::absolute(f).lexically_normal().string();
    c["name"] = fs::relative(f, dir).string();
    for (const char* k : {"frames", "tracks", "beads_per_frame", "fps", "mm_per_px", "diameter_px"})
      if (H5HasAttribute(h5.id(), "/", k)) c[k] = JsonNumber(H5GetDoubleAttribute(h5.id(), "/", k));
    if (H5HasAttribute(h5.id(), "/", "look")) c["look"] = H5GetStringAttribute(h5.id(), "/", "look");
    if (H5Exists(h5.id(), "/flow_rate")) {
      const FlowRate flow = ReadFlowRateH5(h5.id(), "/flow_rate", f.string());  // docs/formats.md
      c["Q_grains_per_s"] = JsonNumber(flow.q_grains_s), c["Q_se_grains_per_s"] = JsonNumber(flow.se_grains_s);
      for (const char* k : {"crossings", "duration_s"})
        if (H5HasAttribute(h5.id(), "/flow_rate", k)) c[k] = JsonNumber(H5GetDoubleAttribute(h5.id(), "/flow_rate", k));
    }
    FieldMap map;
    if (H5Exists(h5.id(), "/fields/vy_m_s")) map = ReadFieldMap(h5.id(), "/fields");
    c["has_fields"] = !map.vy_m_s.empty();
    // The outlet profile from the tracks (exp/video/outlet_profile.hpp layout).
    ProfileArrays profile;
    if (H5Exists(h5.id(), "/outlet_profile/x_m")) {
      for (const char* k : {"x_m", "x_over_R", "packing_fraction", "packing_fraction_se", "phi_over_phi_c", "vy_m_s", "vy_m_s_se",
                            "v_over_v_c", "number_flux_per_m_s", "number_flux_per_m_s_se", "flux_over_flux_c"})
        if (H5Exists(h5.id(), std::string("/outlet_profile/") + k))
          profile.columns[k] = H5ReadDoubles(h5.id(), std::string("/outlet_profile/") + k);
      json op;
      for (const char* k : {"ok", "frames", "bin_m", "band_m", "line_y_m", "phi_c", "phi_c_se", "vy_c_m_s", "vy_c_m_s_se", "janda_ok",
                            "janda_nu", "janda_nu_se"})
        if (H5HasAttribute(h5.id(), "/outlet_profile", k)) op[k] = JsonNumber(H5GetDoubleAttribute(h5.id(), "/outlet_profile", k));
      for (const char* k : {"message", "janda_message"})
        if (H5HasAttribute(h5.id(), "/outlet_profile", k)) op[k] = H5GetStringAttribute(h5.id(), "/outlet_profile", k);
      const fs::path csv = f.parent_path() / (f.stem().string() + "_outlet_profile.csv");
      if (fs::exists(csv)) op["csv"] = fs::absolute(csv).lexically_normal().string();
      c["outlet_profile"] = op;
    }
    clips.push_back(c);
    r->data->video_fields.push_back(map);
    r->data->video_profiles.push_back(profile);
  }
  if (clips.empty()) {
    MarkMissing(r->data, "video", fmt::format("no *tracks.h5 below {}", dir.string()));
    return;
  }
  r->data->json["video"]["clips"] = clips;
}

// The first Markdown table of table.md: header cells and rows, as text.
void LoadSpeed(Reader* r, const fs::path& dir) {
  const fs::path p = dir / "table.md";
  std::ifstream f(p);
  if (!f) throw InputError(fmt::format("{}: cannot be read", p.string()));
  r->Record("speed_vs_error", p);
  auto cells = [](const std::string& line) {
    std::vector<std::string> out;
    std::stringstream ss(line.substr(1));
    std::string c;
    while (std::getline(ss, c, '|')) {
      const auto a = c.find_first_not_of(' '), b = c.find_last_not_of(' ');
      out.push_back(a == std::string::npos ? "" : c.substr(a, b - a + 1));
    }
    if (!out.empty() && out.back().empty()) out.pop_back();
    return out;
  };
  json table;
  std::string line;
  bool in_table = false;
  while (std::getline(f, line)) {
    const bool row = !line.empty() && line[0] == '|';
    if (!row && in_table) break;
    if (!row) continue;
    if (line.find("---") != std::string::npos && line.find_first_not_of("|-: ") == std::string::npos) continue;
    if (!in_table) {
      table["columns"] = cells(line);
      table["rows"] = json::array();
      in_table = true;
    } else {
      table["rows"].push_back(cells(line));
    }
  }
  if (!in_table) {
    MarkMissing(r->data, "speed_vs_error", fmt::format("{}: no Markdown table", p.string()));
    return;
  }
  table["file"] = fs::absolute(p).lexically_normal().string();
  r->data->json["speed_vs_error"] = table;
}

// ---- derived fits (Ceres, fit/) --------------------------------------------------------------

// Width law or Beverloo/Janda fitted by the report to a campaign-like table (the sweep, or a lab
// campaign with several D) when the table has enough distinct x values. Null when not.
// Only rows at one value of the other geometry variable are used: for the width law the D of
// the first row, for the outlet laws the largest W_B (the wide hoppers, Q close to Q0).
// Of a sweep, only rows where every varied key other than the geometry (friction, ...) has the
// value of the first row.
json FitTable(const json& rows, fit::Law law, const std::string& source, const json& varied = json::array()) {
  const bool width = law == fit::Law::kWidth;
  fit::FitData d;
  std::set<double> xs;
  double other = NAN;
  for (const json& row : rows) {
    const double v = JsonNumberAt(row, width ? "D_mm" : "W_B_mm");
    if (width && std::isnan(other)) other = v;
    if (!width && std::isfinite(v)) other = std::isnan(other) ? v : std::max(other, v);
  }
  for (const json& row : rows) {
    if (JsonNumberAt(row, width ? "D_mm" : "W_B_mm") != other) continue;
    bool same = true;
    for (const json& v : varied) {
      const std::string k = v.get<std::string>();
      if (k.rfind("geometry.", 0) != 0 && row.value(k, json()) != rows[0].value(k, json())) same = false;
    }
    if (!same) continue;
    const double x = JsonNumberAt(row, width ? "W_B_mm" : "D_mm"), y = JsonNumberAt(row, "Q_grains_per_s"),
                 s = JsonNumberAt(row, "Q_se_grains_per_s"), g = JsonNumberAt(row, "d_mm");
    if (!std::isfinite(x) || !std::isfinite(y) || !(s > 0) || !(g > 0)) continue;
    d.x.push_back(x);
    d.y.push_back(y);
    d.sigma.push_back(s);
    d.grain_mm.push_back(g);
    xs.insert(x);
  }
  fit::FitOptions o;
  o.law = law;
  if (static_cast<int>(xs.size()) < fit::MinimumPoints(o) + 1) return nullptr;
  const fit::FitReport rep = fit::FitLaw(d, o);
  json s = FitSummary(fit::ToJson(rep));
  s["name"] = fmt::format("{} law fitted by hopper report to {}", fit::ToString(law), source);
  s[width ? "D_mm" : "W_B_mm"] = other;
  s["file"] = source;
  return s;
}

}  // namespace

ReportData CollectInputs(const ReportOptions& o) {
  ReportData data;
  data.json["title"] = "Simulation versus experiment";
  data.json["report_dir"] = fs::absolute(fs::path(o.out).parent_path().empty() ? fs::path(".") : fs::path(o.out).parent_path())
                                .lexically_normal()
                                .string();
  data.json["inputs"] = json::array();
  const Provenance prov = MakeProvenance();
  data.json["tool"] = {{"name", prov.tool}, {"version", prov.version}, {"git_commit", prov.git_commit},
                       {"libraries", prov.libraries}};
  data.json["command"] = CommandLine();
  data.json["created_utc"] = prov.created_utc;
  data.json["machine"] = MachineJson();  // core/machine.hpp
  const std::string& demo = o.demo_dir;
  if (!demo.empty() && !fs::is_directory(demo)) throw InputError(fmt::format("{}: no such folder", demo));

  // Where each part is: the flag wins, else look in the demo folder by file name.
  std::map<std::string, PartPlace> place;
  place["lab"] = !o.lab_dir.empty() ? Given(o.lab_dir, "--lab", "campaign.csv")
                                    : FindInDemo(demo, "campaign.csv", "hopper rate --manifest ... --out DIR", {"cases.csv"});
  place["fit"] = !o.fit_dir.empty() ? Given(o.fit_dir, "--fit", "")
                                    : (!demo.empty() && fs::is_directory(fs::path(demo) / "fit")
                                           ? PartPlace{(fs::path(demo) / "fit").string(), "found in " + demo, ""}
                                           : PartPlace{"", "", "no fit/ folder of hopper fit JSON (hopper fit width ... --out DIR/width.json)"});
  std::string sweep_dir = o.sweep_dir;
  if (sweep_dir.empty() && !o.sim_dir.empty() && fs::exists(fs::path(o.sim_dir) / "cases.csv")) sweep_dir = o.sim_dir;
  place["sweep"] = !sweep_dir.empty() ? Given(sweep_dir, sweep_dir == o.sim_dir ? "--sim" : "--sweep", "cases.csv")
                                      : FindInDemo(demo, "cases.csv", "hopper sweep ... --out DIR");
  place["sim"] = !o.sim_dir.empty() ? Given(o.sim_dir, "--sim", "")
                                    : (!demo.empty() && fs::is_directory(fs::path(demo) / "sim")
                                           ? PartPlace{(fs::path(demo) / "sim").string(), "found in " + demo, ""}
                                           : FindInDemo(demo, "results.json", "hopper sim SCENE --out DIR"));
  place["calibration"] = !o.calibration_dir.empty() ? Given(o.calibration_dir, "--calibration", "calibration.json")
                                                    : FindInDemo(demo, "calibration.json", "hopper calibrate ... --out DIR");
  place["video"] = !o.video_dir.empty() ? Given(o.video_dir, "--video", "")
                                        : (!demo.empty() && fs::is_directory(fs::path(demo) / "video")
                                               ? PartPlace{(fs::path(demo) / "video").string(), "found in " + demo, ""}
                                               : PartPlace{"", "", "no video/ folder of hopper track outputs (*tracks.h5)"});
  place["speed_vs_error"] = !o.speed_dir.empty() ? Given(o.speed_dir, "--speed", "table.md")
                                                 : FindInDemo(demo, "table.md", "hopper study speed-error SCENE --out DIR");
  for (const char* name : {"lab", "fit", "sim", "sweep", "calibration", "video", "speed_vs_error"})
    SetPart(&data, name, place[name]);

  Reader r{&data, {}};
  if (!place["lab"].dir.empty()) LoadLab(&r, place["lab"].dir);
  if (!place["fit"].dir.empty()) LoadFits(&r, place["fit"].dir);
  if (!place["sim"].dir.empty()) LoadSims(&r, place["sim"].dir, place["sweep"].dir);
  if (!place["sweep"].dir.empty()) LoadSweep(&r, place["sweep"].dir);
  if (!place["calibration"].dir.empty()) LoadCalibration(&r, place["calibration"].dir);
  if (!place["video"].dir.empty()) LoadVideo(&r, place["video"].dir);
  if (!place["speed_vs_error"].dir.empty()) LoadSpeed(&r, place["speed_vs_error"].dir);

  // Fits the report makes itself: the sweep's width law, and Beverloo/Janda where D varies.
  json derived = json::object();
  if (data.json.contains("sweep")) {
    const json& varied = data.json["sweep"]["varied_columns"];
    const json w = FitTable(data.json["sweep"]["configurations"], fit::Law::kWidth, "the sweep's campaign.csv", varied);
    if (!w.is_null()) derived["sweep_width"] = w;
    for (auto [law, key] : {std::pair{fit::Law::kBeverloo, "sweep_beverloo"}, std::pair{fit::Law::kJanda, "sweep_janda"}}) {
      const json f = FitTable(data.json["sweep"]["configurations"], law, "the sweep's campaign.csv", varied);
      if (!f.is_null()) derived[key] = f;
    }
  }
  if (data.json.contains("lab")) {
    for (auto [law, key] : {std::pair{fit::Law::kBeverloo, "lab_beverloo"}, std::pair{fit::Law::kJanda, "lab_janda"}}) {
      const json f = FitTable(data.json["lab"]["configurations"], law, "the lab campaign.csv");
      if (!f.is_null()) derived[key] = f;
    }
  }
  data.json["derived_fits"] = derived;
  return data;
}

}  // namespace hopper::report
