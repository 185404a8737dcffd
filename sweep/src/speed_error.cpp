// The speed-against-error study (sweep/speed_error.hpp): its sweep file, the settings of a
// plan, the timings and Q statistics of its cases, ΔQ/Q_ref, cost and verdict per setting, its
// outputs and the prediction hopper sim prints. Equations in the header.
#include "sweep/speed_error.hpp"

#include <unistd.h>

#include <fmt/format.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <thread>

#include "core/machine.hpp"
#include "core/config.hpp"
#include "core/error.hpp"
#include "core/units.hpp"
#include "sweep/runner.hpp"
#include "core/numbers.hpp"
#include "result_cells.hpp"

namespace hopper::sweep {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr char kStepKey[] = "time.step_s";
constexpr char kSkinKey[] = "neighbour.skin_d";
constexpr char kYoungsKey[] = "grains.youngs_modulus_Pa";
constexpr char kAuto[] = "\"auto\"";

// A double as TOML float text that reads back the same.
std::string TomlDouble(double v) {
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

bool Same(double a, double b, double rel) { return std::fabs(a - b) <= rel * std::max(std::fabs(a), std::fabs(b)); }



// Mean and standard error of the mean (sd/√n; NaN for n < 2) of some values.
void MeanSe(const std::vector<double>& v, double* mean, double* se) {
  *mean = *se = NAN;
  if (v.empty()) return;
  double sum = 0;
  for (double x : v) sum += x;
  *mean = sum / static_cast<double>(v.size());
  if (v.size() < 2) return;
  double ss = 0;
  for (double x : v) ss += (x - *mean) * (x - *mean);
  *se = std::sqrt(ss / static_cast<double>(v.size() - 1) / static_cast<double>(v.size()));
}

// Ratio a/b and its standard error from the relative errors in quadrature.
void Ratio(double a, double a_se, double b, double b_se, double* r, double* r_se) {
  *r = a / b;
  *r_se = std::fabs(*r) * std::hypot(a_se / a, b_se / b);
}

std::string Pct(double v, double se) {
  if (!std::isfinite(v)) return "—";
  return std::isfinite(se) ? fmt::format("{:+.2f} ± {:.2f}", 100 * v, 100 * se) : fmt::format("{:+.2f}", 100 * v);
}

std::string PlusMinus(double v, double se, int digits) {
  if (!std::isfinite(v)) return "—";
  return std::isfinite(se) ? fmt::format("{:.{}f} ± {:.{}f}", v, digits, se, digits) : fmt::format("{:.{}f}", v, digits);
}

json SceneDescriptor(const sim::Scene& s) {
  const double d = s.grains.diameter_m;
  return {{"name", s.name},
          {"kind", sim::ToString(s.kind)},
          {"outlet_mm", MToMm(s.geometry.outlet_m)},
          {"baffle_length_mm", MToMm(s.geometry.baffle_length_m)},
          {"width_mm", MToMm(s.geometry.width_m)},
          {"fill_height_mm", MToMm(s.geometry.fill_height_m)},
          {"d_mm", MToMm(d)},
          {"D_over_d", s.geometry.outlet_m / d},
          {"W_B_over_d", s.geometry.baffle_length_m / d},
          {"fill_height_over_d", s.geometry.fill_height_m / d},
          {"youngs_modulus_Pa", s.grains.youngs_modulus_Pa},
          {"restitution", s.contact.restitution},
          {"friction", s.contact.friction},
          {"gravity_m_s2", s.gravity_m_s2}};
}

}  // namespace

bool StudyOptions::Validate(std::string* why) const {
  if (scene_path.empty()) return *why = "no scene file", false;
  if (repeats < 1 || repeats > 1000) return *why = fmt::format("--repeats {}: expected 1 <= N <= 1000", repeats), false;
  if (duration_s && !(*duration_s > 0 && *duration_s <= 1e4))
    return *why = fmt::format("--duration-s {}: expected 0 < T <= 10000", *duration_s), false;
  auto check = [&](const std::optional<std::vector<double>>& list, const char* option, double lo, double hi, const char* rule) {
    if (!list) return true;
    for (double v : *list)
      if (!(v > lo && v <= hi)) return *why = fmt::format("{} {}: expected {}", option, v, rule), false;
    return true;
  };
  return check(dt_s, "--dt", 0, 1e-2, "0 < dt <= 0.01 s") && check(skin_d, "--skin", 0, 2, "0 < skin <= 2 (d)") &&
         check(youngs_Pa, "--youngs", 0, 1e13, "0 < E <= 1e13 Pa");
}

StudyPlan PlanSpeedErrorStudy(const StudyOptions& o) {
  std::string why;
  if (!o.Validate(&why)) throw InputError(why);
  const std::string scene_path = fs::absolute(o.scene_path).lexically_normal().string();
  const sim::Scene base = sim::LoadScene(scene_path);
  if (base.kind != sim::SceneKind::kHopper)
    throw InputError(fmt::format("{}: [scene] kind = \"{}\": the study measures the flow rate Q of a hopper scene", scene_path,
                                 sim::ToString(base.kind)));
  // The reference: the scene with the engine's time-step rule.
  const sim::Scene ref = sim::ParseScene(
      EffectiveSceneText(base.text, scene_path, {{kStepKey, kAuto, scene_path}}, 1, o.duration_s), "effective scene");
  StudyPlan p;
  p.reference_dt_s = ref.time.step_s;
  p.stable_bound_s = ref.time.stable_bound_s;
  const std::vector<double> dts = o.dt_s.value_or(std::vector<double>{2 * ref.time.step_s, 3 * ref.time.step_s});
  const std::vector<double> skins = o.skin_d.value_or(std::vector<double>{0.1, 0.5});
  const double e = ref.grains.youngs_modulus_Pa;
  const std::vector<double> youngs = o.youngs_Pa.value_or(std::vector<double>{0.5 * e, 0.25 * e});

  std::string t = fmt::format(
      "# Speed-against-error study of {} (hopper study speed-error, docs/speed-vs-error.md): the reference\n"
      "# (time.step_s = \"auto\", dt = {:.6g} s, stable bound {:.6g} s) and one factor at a time.\n"
      "# Run it again with: hopper sweep THIS_FILE --out DIR\n[sweep]\nname = \"speed_error_{}\"\nscene = \"{}\"\nrepeats = {}\n",
      scene_path, ref.time.step_s, ref.time.stable_bound_s, base.name, scene_path, o.repeats);
  if (o.duration_s) t += "duration_s = " + TomlDouble(*o.duration_s) + "\n";
  bool unsafe = false;
  for (double dt : dts) unsafe = unsafe || dt > ref.time.stable_bound_s;
  if (unsafe) t += "allow_unsafe_dt = true   # some dt is above the engine's stable bound\n";
  t += fmt::format("\n[[case]]   # reference\n\"{}\" = {}\n", kStepKey, kAuto);
  auto add = [&](const std::vector<double>& values, double ref_value, const char* key, const char* what) {
    std::vector<double> seen;
    for (double v : values) {
      if (Same(v, ref_value, 1e-9) || std::any_of(seen.begin(), seen.end(), [&](double s) { return Same(v, s, 1e-9); })) {
        p.skipped.push_back(fmt::format("{} = {}: {}", what, v, Same(v, ref_value, 1e-9) ? "the reference's" : "given twice"));
        continue;
      }
      seen.push_back(v);
      if (std::string(key) == kStepKey) t += fmt::format("\n[[case]]\n\"{}\" = {}\n", kStepKey, TomlDouble(v));
      else t += fmt::format("\n[[case]]\n\"{}\" = {}\n\"{}\" = {}\n", kStepKey, kAuto, key, TomlDouble(v));
    }
  };
  add(dts, ref.time.step_s, kStepKey, "dt");
  add(skins, ref.neighbour.skin_d, kSkinKey, "skin");
  add(youngs, e, kYoungsKey, "E");
  p.sweep_text = t;
  return p;
}

std::vector<StudySetting> StudySettings(const SweepPlan& plan) {
  std::vector<StudySetting> out;
  for (std::size_t ci = 0; ci < plan.configurations.size(); ++ci) {
    const auto& a = plan.configurations[ci];
    const auto first = std::find_if(plan.cases.begin(), plan.cases.end(), [&](const SweepCase& c) { return c.configuration == static_cast<int>(ci); });
    if (first == plan.cases.end()) continue;
    StudySetting s;
    s.configuration = static_cast<int>(ci);
    s.dt_s = first->scene.time.step_s;
    s.stable_bound_s = first->scene.time.stable_bound_s;
    s.skin_d = first->scene.neighbour.skin_d;
    s.youngs_Pa = first->scene.grains.youngs_modulus_Pa;
    const std::string step = detail::AssignedValue(a, kStepKey);
    if (!detail::AssignedValue(a, kSkinKey).empty()) s.factor = "skin", s.name = fmt::format("skin {:.3g} d", s.skin_d);
    else if (!detail::AssignedValue(a, kYoungsKey).empty()) s.factor = "E", s.name = fmt::format("E {:.3g} Pa", s.youngs_Pa);
    else if (!step.empty() && step.find("auto") == std::string::npos) s.factor = "dt", s.name = fmt::format("dt {:.3g} s", s.dt_s);
    else s.factor = "reference", s.name = "reference";
    out.push_back(s);
  }
  const auto ref = std::find_if(out.begin(), out.end(), [](const StudySetting& s) { return s.factor == "reference"; });
  if (ref == out.end())
    throw InputError(fmt::format("{}: no reference configuration (a [[case]] with only \"{}\" = {})", plan.path, kStepKey, kAuto));
  std::rotate(out.begin(), ref, ref + 1);  // the reference first
  return out;
}

std::vector<CaseTiming> ReadCaseTimings(const SweepPlan& plan, const std::string& cache_dir) {
  std::vector<CaseTiming> out(plan.cases.size());
  for (const SweepCase& c : plan.cases) {
    const std::string dir = CaseDir(cache_dir, c.hash);
    if (!CaseComplete(dir)) continue;
    CaseTiming& t = out[c.index];
    std::ifstream in(dir + "/results.json");
    const json r = json::parse(in, nullptr, false);
    if (r.is_discarded()) continue;
    t.simulated_s = JsonNumberAt(r, "simulated_s");
    t.wall_s = JsonNumberAt(r, "wall_s") + (r.contains("fill") ? JsonNumberAt(r["fill"], "wall_s") : 0.0);
    std::ifstream runs(dir + "/runs.log");
    std::string line;
    int starts = 0;
    while (std::getline(runs, line)) starts += !line.empty();
    t.whole = starts <= 1;
    std::ifstream ex(dir + "/exit.json");
    const json e = json::parse(ex, nullptr, false);
    if (!e.is_discarded() && e.is_object()) t.cpu_s = JsonNumberAt(e, "cpu_s");
  }
  return out;
}

std::string SpeedErrorVerdict(double r, double se, double tolerance) {
  if (!std::isfinite(r) || !std::isfinite(se)) return "no valid repeat";
  const std::string tol = fmt::format("{:g} %", 100 * tolerance);
  if (std::fabs(r) + 2 * se < tolerance) return "keeps |dQ/Q| < " + tol;
  if (std::fabs(r) - 2 * se > tolerance) return "dQ/Q beyond " + tol;
  return "not resolved";
}

StudyResult AnalyseSpeedError(const SweepPlan& plan, const std::vector<StudySetting>& settings, const std::vector<CaseRow>& rows,
                              const std::vector<CaseTiming>& timings, double tolerance) {
  StudyResult out;
  out.tolerance = tolerance;
  const std::vector<ConfigurationRow> conf = SummariseConfigurations(plan, rows);
  bool all_cpu = true;  // one cost basis for the whole study
  for (const SweepCase& c : plan.cases)
    if (rows[c.index].complete && timings[c.index].whole && !std::isfinite(timings[c.index].cpu_s)) all_cpu = false;
  for (const StudySetting& s : settings) {
    SettingResult r;
    r.setting = s;
    r.q = conf.at(s.configuration);
    r.cost_basis = all_cpu ? "cpu" : "wall";
    std::vector<double> cost;
    for (const SweepCase& c : plan.cases) {
      if (c.configuration != s.configuration || !rows[c.index].complete || !timings[c.index].whole) continue;
      const CaseTiming& t = timings[c.index];
      const double v = (all_cpu ? t.cpu_s : t.wall_s) / t.simulated_s;
      if (std::isfinite(v) && t.simulated_s > 0) cost.push_back(v);
    }
    r.cost_n = static_cast<int>(cost.size());
    MeanSe(cost, &r.cost_s_per_s, &r.cost_se_s_per_s);
    out.settings.push_back(r);
  }
  if (out.settings.empty()) return out;
  const SettingResult ref = out.settings.front();
  for (SettingResult& r : out.settings) {
    Ratio(r.cost_s_per_s, r.cost_se_s_per_s, ref.cost_s_per_s, ref.cost_se_s_per_s, &r.cost_rel, &r.cost_rel_se);
    if (&r == &out.settings.front()) {
      r.dq_rel = 0;
      r.cost_rel = 1, r.cost_rel_se = NAN;
      r.verdict = std::isfinite(r.q.q_grains_s) ? "reference" : "reference: no valid repeat";
      continue;
    }
    double ratio = NAN, ratio_se = NAN;
    Ratio(r.q.q_grains_s, r.q.q_se_grains_s, ref.q.q_grains_s, ref.q.q_se_grains_s, &ratio, &ratio_se);
    r.dq_rel = ratio - 1;
    r.dq_rel_se = ratio_se;
    r.verdict = SpeedErrorVerdict(r.dq_rel, r.dq_rel_se, tolerance);
  }
  return out;
}

CsvTable SpeedErrorCsv(const StudyResult& result, const Provenance& provenance) {
  CsvTable t;
  t.comments = ToCsvComments(provenance);
  t.comments.push_back("hopper study speed-error: one row per setting (docs/speed-vs-error.md); the repeats are the seeds");
  t.comments.push_back("units: dt_s s; skin_d in grain diameters; youngs_modulus_Pa Pa; Q in grains/s; dQ_rel_pct = 100 (Q/Q_ref - 1); "
                       "cost_s_per_sim_s = CPU (cost_basis cpu: the whole hopper sim process) or wall seconds per simulated second");
  t.comments.push_back(fmt::format("verdict: keeps |dQ/Q| < {0:g} % when |dQ/Q| + 2 se < {0:g} %; dQ/Q beyond {0:g} % when |dQ/Q| - 2 se "
                                   "> {0:g} %; else not resolved",
                                   100 * result.tolerance));
  t.columns = {"setting", "factor", "dt_s", "dt_over_bound", "skin_d", "youngs_modulus_Pa", "n_repeats", "n_used",
               "Q_grains_per_s", "Q_se_grains_per_s", "dQ_rel_pct", "dQ_rel_se_pct", "cost_basis", "cost_s_per_sim_s",
               "cost_se_s_per_sim_s", "cost_rel", "cost_rel_se", "verdict", "flags"};
  for (const SettingResult& r : result.settings) {
    std::string flags;
    for (const std::string& f : r.q.flags) flags += (flags.empty() ? "" : ";") + f;
    t.rows.push_back({r.setting.name, r.setting.factor, detail::CsvCell(r.setting.dt_s), detail::CsvCell(r.setting.dt_over_bound()), detail::CsvCell(r.setting.skin_d),
                      detail::CsvCell(r.setting.youngs_Pa), std::to_string(r.q.n_repeats), std::to_string(r.q.n_used), detail::CsvCell(r.q.q_grains_s),
                      detail::CsvCell(r.q.q_se_grains_s), detail::CsvCell(100 * r.dq_rel), detail::CsvCell(100 * r.dq_rel_se), r.cost_basis, detail::CsvCell(r.cost_s_per_s),
                      detail::CsvCell(r.cost_se_s_per_s), detail::CsvCell(r.cost_rel), detail::CsvCell(r.cost_rel_se), r.verdict, flags});
  }
  return t;
}

json SpeedErrorJson(const SweepPlan& plan, const StudyResult& result, const std::vector<CaseRow>& rows,
                    const std::vector<CaseTiming>& timings, const Provenance& provenance) {
  json j;
  j["kind"] = kSpeedErrorKind;
  j["schema_version"] = 1;
  j["sweep_file"] = fs::absolute(plan.path).lexically_normal().string();
  j["scene_file"] = plan.scene_path;
  j["engine_version"] = kEngineVersion;
  j["repeats"] = plan.seeds.size();
  j["seeds"] = plan.seeds;
  j["duration_s"] = plan.duration_s ? json(*plan.duration_s) : json(nullptr);
  j["tolerance_rel"] = result.tolerance;
  j["verdict_rule"] = "keeps: |dQ/Q| + 2 se < tolerance; beyond: |dQ/Q| - 2 se > tolerance; else not resolved";
  j["cost_rule"] = "cost_s_per_sim_s: mean over the repeats of CPU (or wall) s of the hopper sim process per simulated s of flow, "
                   "se = sd/sqrt(n)";
  if (!result.settings.empty()) {
    const int ci = result.settings.front().setting.configuration;
    for (const SweepCase& c : plan.cases)
      if (c.configuration == ci) {
        j["scene"] = SceneDescriptor(c.scene);
        break;
      }
  }
  json settings = json::array();
  for (const SettingResult& r : result.settings) {
    settings.push_back({{"setting", r.setting.name},
                        {"factor", r.setting.factor},
                        {"dt_s", r.setting.dt_s},
                        {"stable_bound_s", r.setting.stable_bound_s},
                        {"dt_over_bound", r.setting.dt_over_bound()},
                        {"skin_d", r.setting.skin_d},
                        {"youngs_modulus_Pa", r.setting.youngs_Pa},
                        {"n_repeats", r.q.n_repeats},
                        {"n_used", r.q.n_used},
                        {"Q_grains_per_s", JsonNumber(r.q.q_grains_s)},
                        {"Q_se_grains_per_s", JsonNumber(r.q.q_se_grains_s)},
                        {"Q_sd_grains_per_s", JsonNumber(r.q.q_sd_grains_s)},
                        {"dQ_rel", JsonNumber(r.dq_rel)},
                        {"dQ_rel_se", JsonNumber(r.dq_rel_se)},
                        {"cost_basis", r.cost_basis},
                        {"cost_n", r.cost_n},
                        {"cost_s_per_sim_s", JsonNumber(r.cost_s_per_s)},
                        {"cost_se_s_per_sim_s", JsonNumber(r.cost_se_s_per_s)},
                        {"cost_rel", JsonNumber(r.cost_rel)},
                        {"cost_rel_se", JsonNumber(r.cost_rel_se)},
                        {"verdict", r.verdict},
                        {"flags", r.q.flags}});
  }
  j["settings"] = settings;
  std::vector<std::string> name_of(plan.configurations.size());
  for (const SettingResult& r : result.settings) name_of[r.setting.configuration] = r.setting.name;
  json cases = json::array();
  for (const SweepCase& c : plan.cases) {
    const CaseRow& r = rows[c.index];
    const CaseTiming& t = timings[c.index];
    cases.push_back({{"setting", name_of[c.configuration]},
                     {"seed", c.seed},
                     {"case_hash", c.hash},
                     {"status", r.status},
                     {"Q_grains_per_s", JsonNumber(r.q_grains_s)},
                     {"Q_se_grains_per_s", JsonNumber(r.q_se_grains_s)},
                     {"warmup_s", JsonNumber(r.warmup_s)},
                     {"cpu_s", JsonNumber(t.cpu_s)},
                     {"wall_s", JsonNumber(t.wall_s)},
                     {"simulated_s", JsonNumber(t.simulated_s)},
                     {"timing_of_one_run", t.whole},
                     {"message", r.message}});
  }
  j["cases"] = cases;
  j["machine"] = MachineJson();  // core/machine.hpp
  j["provenance"] = ToJson(provenance);
  return j;
}

std::string SpeedErrorMarkdown(const SweepPlan& plan, const StudyResult& result) {
  std::string s = fmt::format("# Speed against error: {}\n\n", plan.scene_path);
  s += fmt::format("{} repeat(s) per setting{}; verdict at |ΔQ/Q| < {:g} % (2 σ); cost: {} seconds per simulated second.\n\n",
                   plan.seeds.size(), plan.duration_s ? fmt::format(", {:g} s of flow each", *plan.duration_s) : "",
                   100 * result.tolerance, result.settings.empty() ? "CPU" : result.settings.front().cost_basis == "cpu" ? "CPU" : "wall");
  s += "| setting | dt (s) | dt / bound | skin (d) | E (Pa) | runs used | Q ± σ (grains/s) | ΔQ/Q_ref ± σ (%) | "
       "cost (s per simulated s) | cost / reference | verdict |\n";
  s += "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const SettingResult& r : result.settings) {
    const bool ref = r.setting.factor == "reference";
    s += fmt::format("| {} | {:.3g} | {:.2f} | {:.3g} | {:.3g} | {}/{} | {} | {} | {} | {} | {} |\n", r.setting.name, r.setting.dt_s,
                     r.setting.dt_over_bound(), r.setting.skin_d, r.setting.youngs_Pa, r.q.n_used, r.q.n_repeats,
                     PlusMinus(r.q.q_grains_s, r.q.q_se_grains_s, 1), ref ? "reference" : Pct(r.dq_rel, r.dq_rel_se),
                     PlusMinus(r.cost_s_per_s, r.cost_se_s_per_s, 2), ref ? "1" : PlusMinus(r.cost_rel, r.cost_rel_se, 2), r.verdict);
  }
  return s;
}

ErrorPrediction PredictSpeedError(const sim::Scene& scene, const json& study) {
  ErrorPrediction p;
  const std::string file = study.value("file", std::string("(study)"));
  const json& sd = study.contains("scene") ? study["scene"] : json::object();
  const std::string name = sd.value("name", std::string("?"));
  const json run = SceneDescriptor(scene);
  if (sd.value("kind", std::string()) != run["kind"].get<std::string>()) {
    p.text = fmt::format("none applies (the study {} is of a {} scene, this is a {} scene)", file, sd.value("kind", std::string("?")),
                         run["kind"].get<std::string>());
    return p;
  }
  p.distance = 0;
  std::string worst;
  for (const char* k : {"D_over_d", "W_B_over_d", "fill_height_over_d", "d_mm", "restitution", "friction", "gravity_m_s2"}) {
    const double a = JsonNumberAt(run, k), b = JsonNumberAt(sd, k);
    const double dist = a > 0 && b > 0 ? std::fabs(std::log(a / b)) : (a == b ? 0.0 : INFINITY);
    if (dist > p.distance) p.distance = dist, worst = fmt::format("{} = {:.3g} here, {:.3g} in the study", k, a, b);
  }
  if (p.distance > std::log(1.25)) {
    p.text = fmt::format("none applies (the nearest study, of scene {} in {}, differs: {})", name, file, worst);
    return p;
  }
  const double e_ref = JsonNumberAt(sd, "youngs_modulus_Pa");
  const double r_dt = scene.time.step_s / scene.time.stable_bound_s, skin = scene.neighbour.skin_d;
  const double r_e = scene.grains.youngs_modulus_Pa / e_ref;
  const std::string here = fmt::format("dt = {:.3g} s = {:.2f} x the stable bound, skin {:.3g} d, E = {:.3g} Pa", scene.time.step_s, r_dt,
                                       skin, scene.grains.youngs_modulus_Pa);
  const std::string of = fmt::format("study of scene {}, {}", name, file);
  for (const json& s : study.value("settings", json::array())) {
    const double e_rel = JsonNumberAt(s, "youngs_modulus_Pa") / e_ref;
    if (!Same(JsonNumberAt(s, "dt_over_bound"), r_dt, 0.03) || !Same(JsonNumberAt(s, "skin_d"), skin, 0.03) || !Same(e_rel, r_e, 0.03)) continue;
    p.applies = true;
    const std::string setting = s.value("setting", std::string("?"));
    if (s.value("factor", std::string()) == "reference") {
      p.text = fmt::format("0 by construction: {} are the reference settings of the {}", here, of);
    } else {
      const double r = JsonNumberAt(s, "dQ_rel"), se = JsonNumberAt(s, "dQ_rel_se");
      p.text = fmt::format("dQ/Q = {} % ({}; setting \"{}\" of the {}, {} repeats)", Pct(r, se), s.value("verdict", std::string("?")),
                           setting, of, s.value("n_used", 0));
    }
    return p;
  }
  std::string studied;
  for (const json& s : study.value("settings", json::array())) studied += (studied.empty() ? "" : ", ") + s.value("setting", std::string("?"));
  p.text = fmt::format("none applies ({} is not a setting of the {}; studied: {})", here, of, studied);
  return p;
}

}  // namespace hopper::sweep
