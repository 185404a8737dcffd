// hopper bench: throughput of the DEM solver in particle-steps per second (grains × steps / wall
// time) for hopper scenes, on 1 and 2 threads, with the memory used.
//
// Workload (throughput.hpp): the scene's hopper filled on a touching hexagonal lattice (spacing d, no jitter,
// no settling: settling a 10⁵-grain pile would dominate the benchmark), outlet open, the flow
// observers of a real run attached (outlet counter and re-injection), `--warmup-steps` steps
// untimed so the pile closes its gaps and starts to discharge, then `--steps` timed steps.
// The contacts per grain at the end are reported so the density of the measured state is known.
// Memory: VmRSS (resident now) and VmHWM (peak of the process so far) from /proc/self/status.
//
//   hopper bench                                   standard set: ~2.5k, ~8k, ~11k, ~100k grains x 1, 2 threads
//   hopper bench --scene paper.toml --threads 2 --steps 2000 --json out.json    one scene, one thread count
// JSON: {"grains", "threads", "steps", "dt_s", "wall_s", "particle_steps_per_s", "cpu_s",
//        "particle_steps_per_cpu_s", "contacts_per_grain",
//        "rss_MB", "peak_rss_MB", "scene", "warmup_steps", "provenance"} (a list for the standard set).
// docs/performance.md has the figures of this machine.
#include <fmt/format.h>

#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "core/machine.hpp"
#include "core/output.hpp"
#include "command_provenance.hpp"
#include "core/provenance.hpp"
#include "core/units.hpp"
#include "sim/scene/scene.hpp"
#include "throughput.hpp"

namespace hopper::apps {
namespace {

struct BenchOptions {
  std::string scene_path;
  std::vector<int> threads;
  std::int64_t steps = 2000;
  std::int64_t warmup_steps = 3000;
  std::string json;
  bool force = false;
  bool large = true;  // include the ~10^5-grain hopper in the standard set
};

// A value in kB of /proc/self/status ("VmRSS:", "VmHWM:"), as MB.
double ProcStatusMB(const std::string& key) {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind(key, 0) == 0) return std::stod(line.substr(key.size())) / 1024.0;
  return 0.0;
}

struct BenchCase {
  std::string name;
  sim::Scene scene;
};

nlohmann::json RunCase(const BenchCase& c, int threads, const BenchOptions& o) {
  const Throughput t = MeasureThroughput(c.scene, threads, o.warmup_steps, o.steps, "bench " + c.name);
  nlohmann::json j;
  j["scene"] = c.name;
  j["grains"] = t.grains;
  j["threads"] = threads;
  j["steps"] = o.steps;
  j["warmup_steps"] = o.warmup_steps;
  j["dt_s"] = t.dt_s;
  j["wall_s"] = t.wall_s;
  j["particle_steps_per_s"] = t.particle_steps_per_s;
  // CPU time of all threads: on a shared machine far less sensitive to other processes than wall time.
  j["cpu_s"] = t.cpu_s;
  j["particle_steps_per_cpu_s"] = t.particle_steps_per_cpu_s;
  j["contacts_per_grain"] = t.contacts_per_grain;
  j["neighbour_rebuilds"] = t.neighbour_rebuilds;
  j["rss_MB"] = ProcStatusMB("VmRSS:");
  j["peak_rss_MB"] = ProcStatusMB("VmHWM:");
  return j;
}

// The standard set: the paper hopper (D = 18 mm, Table I, dt = 1e-6 s) at several sizes.
std::vector<BenchCase> StandardCases(bool large) {
  const auto make = [](const std::string& name, double width_mm, double height_mm, double fill_mm) {
    const std::string text = fmt::format(
        "[scene]\nname = \"{}\"\nkind = \"hopper\"\n[geometry]\noutlet_mm = 18\nwidth_mm = {}\nheight_mm = {}\nfill_height_mm = {}\n"
        "[time]\nstep_s = 1e-6\n",
        name, width_mm, height_mm, fill_mm);
    return BenchCase{name, sim::ParseScene(text, name)};
  };
  std::vector<BenchCase> cases = {make("paper_2.5k", 78, 450, 148), make("paper_8k", 78, 450, 400),
                                  make("wide_11k", 108, 450, 400)};
  if (large) cases.push_back(make("large_100k", 400, 1050, 985));
  return cases;
}

void RunBench(const BenchOptions& o, AppContext& context) {
  if (!o.json.empty()) CheckOutputWritable(o.json, o.force);
  std::vector<BenchCase> cases;
  if (!o.scene_path.empty()) {
    sim::Scene scene = sim::LoadScene(o.scene_path);
    if (scene.kind != sim::SceneKind::kHopper)
      throw InputError(fmt::format("{}: hopper bench needs a hopper scene (scene.kind = \"hopper\")", o.scene_path));
    cases.push_back({scene.name, scene});
  } else {
    cases = StandardCases(o.large);
  }
  std::vector<int> threads = o.threads;
  if (threads.empty()) threads = o.scene_path.empty() ? std::vector<int>{1, 2} : std::vector<int>{1};
  nlohmann::json rows = nlohmann::json::array();
  std::fprintf(stdout, "%-12s %8s %7s %7s %9s %14s %14s %9s %8s %9s\n", "scene", "grains", "threads", "steps", "wall_s",
               "p-steps/s", "p-steps/cpu-s", "contacts", "rss_MB", "peak_MB");
  for (const BenchCase& c : cases) {
    for (int t : threads) {
      if (!context.quiet) LogInfo("bench {} on {} thread(s): {} warm-up + {} timed steps", c.name, t, o.warmup_steps, o.steps);
      nlohmann::json j = RunCase(c, t, o);
      std::fprintf(stdout, "%-12s %8lld %7d %7lld %9.2f %14.4g %14.4g %9.2f %8.1f %9.1f\n", c.name.c_str(),
                   static_cast<long long>(j["grains"].get<std::int64_t>()), t, static_cast<long long>(o.steps),
                   j["wall_s"].get<double>(), j["particle_steps_per_s"].get<double>(),
                   j["particle_steps_per_cpu_s"].get<double>(), j["contacts_per_grain"].get<double>(),
                   j["rss_MB"].get<double>(), j["peak_rss_MB"].get<double>());
      std::fflush(stdout);
      rows.push_back(j);
    }
  }
  if (!o.json.empty()) {
    const bool from_scene = !cases.empty() && !o.scene_path.empty();
    const Provenance p = from_scene ? CommandProvenance(cases[0].scene.path, cases[0].scene.text, cases[0].scene.seed)
                                    : CommandProvenance("", "");
    nlohmann::json out;
    if (rows.size() == 1) {
      out = rows[0];  // one scene, one thread count: the flat object the peer comparison reads
    } else {
      out["runs"] = rows;
    }
    const nlohmann::json machine = MachineJson();
    out["cpu_model"] = machine.value("cpu_model", std::string());
    out["hardware_threads"] = std::thread::hardware_concurrency();
    out["provenance"] = ToJson(p);
    WriteJsonAtomic(o.json, out, o.force);
  }
}

}  // namespace

void RegisterBench(CLI::App& app, AppContext& context) {
  auto options = std::make_shared<BenchOptions>();
  CLI::App* cmd = app.add_subcommand("bench", "particle-steps per second of the DEM solver on hopper scenes, and memory");
  cmd->add_option("--scene", options->scene_path, "one hopper scene file (default: the standard set of sizes)");
  cmd->add_option("--threads", options->threads, "thread counts (default: 1 2 for the standard set, 1 for --scene)")
      ->check(CLI::Range(1, 1024));
  cmd->add_option("--steps", options->steps, "timed steps per case")->check(CLI::Range(1, 100000000));
  cmd->add_option("--warmup-steps", options->warmup_steps, "untimed steps before timing")->check(CLI::Range(0, 100000000));
  cmd->add_option("--json", options->json, "write the results as JSON");
  cmd->add_flag("--force", options->force, "overwrite an existing --json file");
  cmd->add_flag("!--no-large", options->large, "leave out the ~10^5-grain hopper from the standard set");
  cmd->callback([options, &context] { RunBench(*options, context); });
}

}  // namespace hopper::apps
