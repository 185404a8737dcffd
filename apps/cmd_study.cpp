// hopper study speed-error SCENE --out DIR: the speed-against-error study of one scene
// (docs/speed-vs-error.md). Builds the cases (a reference at the scene's settings with
// time.step_s = "auto", plus one factor at a time: dt, skin, E), runs them as a sweep (the run
// cache of sweep/: a study run again is instant, a killed one resumes), and writes per setting
// Q ± se over the repeats, ΔQ/Q_ref ± se, CPU-s per simulated second, the cost relative to the
// reference and the verdict (keeps |ΔQ/Q| < 1 % only when ΔQ/Q ± 2 se lies inside ±1 %).
//
//   hopper study speed-error data_samples/scenes/quick.toml --out out/study --repeats 3 --duration-s 1
//
// Outputs: DIR/study.toml (the generated sweep file), DIR/speed_error.csv, DIR/speed_error.json,
// DIR/table.md (what hopper report shows), the cases in CACHE/<hash>/ (CACHE = --cache, default
// DIR/cases). Exit status: 0; 2 bad options or scene (nothing run), or DIR holds the study of
// another scene (use --force); 3 some case failed (the tables are written); 130/143 interrupted.
#include <fmt/format.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <thread>

#include "commands.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "core/output.hpp"
#include "command_provenance.hpp"
#include "core/provenance.hpp"
#include "sweep/plan.hpp"
#include "sweep/runner.hpp"
#include "sweep/speed_error.hpp"
#include "sweep/tables.hpp"

namespace hopper::apps {
namespace {

namespace fs = std::filesystem;

struct StudyCliOptions {
  std::string scene, out, cache, dt, skin, youngs;  // lists: "a,b,c", "none", or empty (the defaults)
  int repeats = 3, jobs = 0;
  std::optional<double> duration_s;
  bool force = false;
};

// "2e-6,3e-6" -> {2e-6, 3e-6}; "none" -> {}; "" -> nullopt (the defaults).
std::optional<std::vector<double>> ParseList(const std::string& text, const char* option) {
  if (text.empty()) return std::nullopt;
  if (text == "none") return std::vector<double>{};
  std::vector<double> values;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double v = NAN;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || item.find_first_not_of(" \t", used) != std::string::npos)
      throw InputError(fmt::format("{} {}: '{}' is not a number (expected a comma-separated list of numbers, or none)", option, text, item));
    values.push_back(v);
  }
  return values;
}

// The `scene = "..."` line of a study's sweep file.
std::string SceneLine(const std::string& text) {
  std::stringstream ss(text);
  std::string line;
  while (std::getline(ss, line))
    if (line.rfind("scene = ", 0) == 0) return line;
  return "";
}

void RunSpeedError(const StudyCliOptions& o, AppContext& context) {
  sweep::StudyOptions so;
  so.scene_path = o.scene;
  so.dt_s = ParseList(o.dt, "--dt");
  so.skin_d = ParseList(o.skin, "--skin");
  so.youngs_Pa = ParseList(o.youngs, "--youngs");
  so.repeats = o.repeats;
  so.duration_s = o.duration_s;
  const sweep::StudyPlan sp = sweep::PlanSpeedErrorStudy(so);
  for (const std::string& s : sp.skipped) LogInfo("study: {} left out ({})", s, "it would be the reference run again");

  if (fs::exists(o.out) && !fs::is_directory(o.out)) throw InputError(fmt::format("--out {}: exists and is not a directory", o.out));
  const std::string sweep_path = (fs::path(o.out) / "study.toml").string();
  // DIR belongs to the study of one scene: other options (more repeats, other values) share its
  // cache and are fine; another scene's study is not replaced without --force.
  if (std::ifstream in(sweep_path); in && !o.force) {
    std::stringstream old;
    old << in.rdbuf();
    if (SceneLine(old.str()) != SceneLine(sp.sweep_text))
      throw InputError(fmt::format("{}: holds the study of another scene ({}); use another --out or --force", sweep_path,
                                   SceneLine(old.str())));
  }
  fs::create_directories(o.out);
  WriteTextAtomic(sweep_path, sp.sweep_text, /*force=*/true);
  const sweep::SweepPlan plan = sweep::ParseSweep(sp.sweep_text, sweep_path);
  const std::vector<sweep::StudySetting> settings = sweep::StudySettings(plan);

  const std::string cache = o.cache.empty() ? (fs::path(o.out) / "cases").string() : o.cache;
  sweep::RunnerOptions run;
  run.exe = fs::read_symlink("/proc/self/exe").string();
  run.cache_dir = cache;
  run.threads = 1;  // a study compares costs: one thread per case, cases side by side
  run.jobs = o.jobs > 0 ? o.jobs : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::string why;
  if (!run.Validate(&why)) throw InputError(why);
  std::vector<int> to_run;
  for (const sweep::SweepCase& c : plan.cases)
    if (!sweep::CaseComplete(sweep::CaseDir(cache, c.hash))) to_run.push_back(c.index);
  LogInfo("study speed-error of {}: reference dt = {:.4g} s (stable bound {:.4g} s), {} settings x {} seeds = {} cases, {} in the "
          "cache, {} to run ({} jobs); cache {}",
          plan.scene_path, sp.reference_dt_s, sp.stable_bound_s, settings.size(), plan.seeds.size(), plan.cases.size(),
          plan.cases.size() - to_run.size(), to_run.size(), run.jobs, cache);
  sweep::InstallInterruptHandlers();
  int last_done = -1;
  const auto show = [&](const sweep::PoolStatus& s) {
    if (context.quiet || s.done + s.failed == last_done) return;
    last_done = s.done + s.failed;
    LogInfo("study: {}/{} cases done, {} running, {} failed, {:.0f} s", s.done, s.total, s.running, s.failed, s.elapsed_s);
  };
  sweep::RunLocal(plan, to_run, run, show);

  const std::vector<sweep::CaseRow> rows = sweep::ReadCaseRows(plan, cache);
  const std::vector<sweep::CaseTiming> timings = sweep::ReadCaseTimings(plan, cache);
  const sweep::StudyResult result = sweep::AnalyseSpeedError(plan, settings, rows, timings);
  const Provenance prov = CommandProvenance(plan.path, plan.text, plan.seeds.front());
  // A function of study.toml and the cache: rewritten at every run.
  WriteCsvAtomic(o.out + "/speed_error.csv", sweep::SpeedErrorCsv(result, prov), true);
  WriteJsonAtomic(o.out + "/speed_error.json", sweep::SpeedErrorJson(plan, result, rows, timings, prov), true);
  const std::string table = sweep::SpeedErrorMarkdown(plan, result);
  WriteTextAtomic(o.out + "/table.md", table, true);

  int bad = 0;
  for (const sweep::CaseRow& r : rows)
    if (r.status == "failed" || r.status == "error" || r.status == "crashed" || r.status == "interrupted" || r.status == "missing") {
      ++bad;
      LogWarning("study: case {} ({}, seed {}) {}: {}", r.index, r.hash.substr(0, 12), r.seed, r.status, r.message);
    }
  std::printf("%s\nstudy: %zu cases, %zu from the cache; outputs %s/speed_error.csv %s/speed_error.json %s/table.md\n", table.c_str(),
              plan.cases.size(), plan.cases.size() - to_run.size(), o.out.c_str(), o.out.c_str(), o.out.c_str());
  if (sweep::InterruptSignal()) {
    LogWarning("study: interrupted ({}); complete cases stay in {}; run the same command again to finish", strsignal(sweep::InterruptSignal()),
               cache);
    context.exit_status = 128 + sweep::InterruptSignal();
    return;
  }
  context.exit_status = bad > 0 ? kExitNumerical : 0;
}

}  // namespace

void RegisterStudy(CLI::App& app, AppContext& context) {
  CLI::App* study = app.add_subcommand("study", "studies of the engine's settings (docs/speed-vs-error.md)");
  study->require_subcommand(1);
  auto o = std::make_shared<StudyCliOptions>();
  CLI::App* cmd = study->add_subcommand(
      "speed-error",
      "Q and its error against cost for dt, skin and E, one factor at a time against the reference (time.step_s = \"auto\"), "
      "with repeats; cached and resumable like hopper sweep");
  cmd->add_option("scene", o->scene, "hopper scene file (TOML)")->required();
  cmd->add_option("--out", o->out, "output directory (study.toml, speed_error.csv, speed_error.json, table.md, cases/)")->required();
  cmd->add_option("--repeats", o->repeats, "seeds 1..N per setting (default 3)")->check(CLI::Range(1, 1000));
  cmd->add_option("--dt", o->dt, "time steps to try, s, comma-separated, or none (default: 2 and 3 x the reference step; "
                                 "above the stable bound they run with --allow-unsafe-dt)");
  cmd->add_option("--skin", o->skin, "neighbour-list skins to try, d, comma-separated, or none (default 0.1,0.5)");
  cmd->add_option("--youngs", o->youngs, "Young's moduli to try, Pa, comma-separated, or none (default 0.5 and 0.25 x the "
                                         "scene's; dt stays \"auto\")");
  cmd->add_option("--duration-s", o->duration_s, "simulated flow time of every case, s (default: the scene's time.duration_s)");
  cmd->add_option("--jobs", o->jobs, "cases at once, one thread each (default: the number of cores)")->check(CLI::Range(1, 1024));
  cmd->add_option("--cache", o->cache, "run cache, may be shared with sweeps (default OUT/cases)");
  cmd->add_flag("--force", o->force, "replace the study of another scene in OUT");
  cmd->callback([o, &context] { RunSpeedError(*o, context); });
}

}  // namespace hopper::apps
