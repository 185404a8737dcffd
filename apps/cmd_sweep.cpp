// hopper sweep SWEEP.toml: many `hopper sim` runs from one sweep file (docs/sweeps.md), each
// case cached under its content hash, resumable, locally or under mpirun, and the tables.
//
//   hopper sweep FILE --out DIR                 run the cases not yet in the cache, --jobs at a time
//   mpirun -np K hopper sweep FILE --out DIR    the same, rank 0 handing out cases to K-1 workers
//   hopper sweep FILE --out DIR --dry-run       list cases (cached / to run) and the estimated cost
//   hopper sweep FILE --out DIR --emit slurm    DIR/sweep.slurm (job array) + DIR/cases.txt
//   hopper sweep FILE --out DIR --case-index I  run case I only (what each array task does)
//   hopper sweep FILE --out DIR --collect       the tables from the complete cases; names the missing
//
// Outputs: DIR/cases.csv, DIR/campaign.csv, DIR/campaign.h5, DIR/sweep.json (rewritten from the
// cache at each run); the cases in CACHE/<hash>/ (CACHE = --cache, default DIR/cases).
// Exit status: 0 every case has results (whatever its flow status: clogged is an outcome);
// 2 bad sweep file or options (nothing run); 3 some case failed or has no results (the tables
// are written and name them); 130/143 interrupted by SIGINT/SIGTERM (complete cases stay cached).
#include <unistd.h>

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "core/numbers.hpp"
#include "core/output.hpp"
#include "command_provenance.hpp"
#include "core/provenance.hpp"
#include "sweep/mpi.hpp"
#include "sweep/plan.hpp"
#include "sweep/runner.hpp"
#include "sweep/tables.hpp"
#include "throughput.hpp"

namespace hopper::apps {
namespace {

namespace fs = std::filesystem;

struct SweepOptions {
  std::string sweep_path;
  std::string out, cache;
  int jobs = 0, threads = 0;  // 0: from the core count
  bool dry_run = false, collect = false, force = false;
  std::string emit;
  std::optional<int> case_index;
  bool Validate(std::string* why) const {
    if (emit.size() && emit != "slurm") return *why = fmt::format("--emit {}: expected slurm", emit), false;
    const int modes = dry_run + collect + !emit.empty() + case_index.has_value();
    if (modes > 1) return *why = "--dry-run, --collect, --emit and --case-index exclude each other", false;
    return true;
  }
};

std::string Duration(double s) {
  if (!std::isfinite(s) || s < 0) return "-";
  const long t = static_cast<long>(s + 0.5);
  return t >= 3600 ? fmt::format("{}:{:02}:{:02}", t / 3600, t / 60 % 60, t % 60) : fmt::format("{}:{:02}", t / 60, t % 60);
}

std::string Keys(const sweep::SweepCase& c) {
  std::string s;
  for (const sweep::Assignment& a : c.assignments) s += fmt::format("{}{} = {}", s.empty() ? "" : ", ", a.key, a.value_text);
  return s.empty() ? "(base scene)" : s;
}

// "done / running / failed / ETA" rewritten in place, on a terminal only and never with --quiet.
class SweepStatusLine {
 public:
  SweepStatusLine(std::string name, bool quiet) : name_(std::move(name)), enabled_(!quiet && ::isatty(2)) {}
  ~SweepStatusLine() { Finish(); }
  void Update(const sweep::PoolStatus& s) {
    if (!enabled_) return;
    const int ended = s.done + s.failed;
    const double eta = ended > 0 ? s.elapsed_s / ended * (s.total - ended) : NAN;
    std::fprintf(stderr, "\r\033[Ksweep %s: %d/%d done, %d running, %d failed, elapsed %s, ETA %s", name_.c_str(), s.done,
                 s.total, s.running, s.failed, Duration(s.elapsed_s).c_str(), Duration(eta).c_str());
    std::fflush(stderr);
    drawn_ = true;
  }
  void Finish() {
    if (drawn_) std::fprintf(stderr, "\n");
    drawn_ = false;
  }

 private:
  std::string name_;
  bool enabled_, drawn_ = false;
};

Provenance SweepProvenance(const sweep::SweepPlan& plan) {
  return CommandProvenance(plan.path, plan.text, plan.seeds.front());
}

// Grain-steps per CPU-second with which the dry run turns the cost estimate into time, and where
// the figure comes from. Finished cases of this sweep in the cache are the best guide: the
// estimated grain-steps of each over the CPU time it took (exit.json: filling, flow, start-up
// and output, on this machine), median over the cases. Without any, the largest case still to run
// is measured now on one thread (throughput.hpp: flow steps only, so the time is a lower bound).
struct DryRunRate {
  double grain_steps_per_cpu_s = 0.0;
  std::string source;
};

DryRunRate EstimateDryRunRate(const sweep::SweepPlan& plan, const std::vector<bool>& cached, const std::string& cache) {
  std::vector<double> rates;
  for (const sweep::SweepCase& c : plan.cases) {
    if (!cached[c.index]) continue;
    std::ifstream in(sweep::CaseDir(cache, c.hash) + "/exit.json");
    const double cpu_s = in ? JsonNumberAt(nlohmann::json::parse(in, nullptr, false), "cpu_s") : kNaN;
    if (cpu_s > 0) rates.push_back(sweep::EstimateCost(c.scene).particle_steps / cpu_s);
  }
  DryRunRate r;
  if (!rates.empty()) {
    std::sort(rates.begin(), rates.end());
    const std::size_t n = rates.size();
    r.grain_steps_per_cpu_s = n % 2 ? rates[n / 2] : 0.5 * (rates[n / 2 - 1] + rates[n / 2]);
    r.source = fmt::format("median of the {} finished case(s) in the cache: estimated grain-steps per CPU-s of the whole run", n);
    return r;
  }
  const sweep::SweepCase* largest = nullptr;
  std::int64_t most_grains = -1;
  for (const sweep::SweepCase& c : plan.cases) {
    if (cached[c.index] || c.scene.kind != sim::SceneKind::kHopper) continue;
    const std::int64_t grains = sweep::EstimateCost(c.scene).grains;
    if (grains > most_grains) most_grains = grains, largest = &c;
  }
  if (!largest) return r;
  constexpr std::int64_t kWarmupSteps = 200, kTimedSteps = 300;
  const Throughput t = MeasureThroughput(largest->scene, 1, kWarmupSteps, kTimedSteps, fmt::format("case {}", largest->index));
  r.grain_steps_per_cpu_s = t.particle_steps_per_cpu_s;
  r.source = fmt::format("measured now: {} steps of case {} ({} grains) on 1 thread; flow only, without filling and start-up",
                         kTimedSteps, largest->index, t.grains);
  return r;
}

void DryRun(const sweep::SweepPlan& plan, const std::vector<bool>& cached, const std::string& cache, int jobs, int threads) {
  std::printf("sweep %s: %zu cases (%zu configurations x %zu seeds) of %s\n", plan.name.c_str(), plan.cases.size(),
              plan.configurations.size(), plan.seeds.size(), plan.scene_path.c_str());
  std::printf("%5s  %-12s  %6s  %-7s  %7s  %9s  %s\n", "index", "hash", "seed", "state", "grains", "steps", "keys");
  double to_run = 0, total = 0;
  int n_run = 0;
  for (const sweep::SweepCase& c : plan.cases) {
    const sweep::CaseCost cost = sweep::EstimateCost(c.scene);
    total += cost.particle_steps;
    if (!cached[c.index]) to_run += cost.particle_steps, ++n_run;
    std::printf("%5d  %-12s  %6llu  %-7s  %7lld  %9lld  %s\n", c.index, c.hash.substr(0, 12).c_str(),
                static_cast<unsigned long long>(c.seed), cached[c.index] ? "cached" : "to run", static_cast<long long>(cost.grains),
                static_cast<long long>(cost.steps), Keys(c).c_str());
  }
  const int parallel = std::max(1, std::min(jobs, n_run));
  std::printf("to run: %d of %zu cases, %.3g grain-steps (of %.3g in all; steps = (settle_max_s + duration_s) / dt, an upper "
              "bound)\n",
              n_run, plan.cases.size(), to_run, total);
  if (n_run == 0) return;
  const DryRunRate rate = EstimateDryRunRate(plan, cached, cache);
  if (!(rate.grain_steps_per_cpu_s > 0)) {
    std::printf("estimated: no time estimate (no finished case to learn from and no hopper case to measure)\n");
    return;
  }
  const double cpu_s = to_run / rate.grain_steps_per_cpu_s;
  std::printf("estimated: %.0f CPU-s at %.2g grain-steps per CPU-s (%s); about %s wall with %d job(s) x %d thread(s)\n", cpu_s,
              rate.grain_steps_per_cpu_s, rate.source.c_str(), Duration(cpu_s / (parallel * std::max(1, threads))).c_str(),
              parallel, threads);
}

void EmitSlurm(const sweep::SweepPlan& plan, const std::vector<bool>& cached, const std::string& out, const std::string& cache,
               bool default_cache, int threads) {
  std::string indices, list;
  for (const sweep::SweepCase& c : plan.cases) {
    if (!cached[c.index]) indices += (indices.empty() ? "" : ",") + std::to_string(c.index);
    list += fmt::format("{}\t{}\t{}\t{}\t{}\n", c.index, c.hash, c.seed, cached[c.index] ? "cached" : "to_run", Keys(c));
  }
  const std::string exe = fs::canonical("/proc/self/exe").string();
  const std::string file = fs::absolute(plan.path).lexically_normal().string();
  const std::string dir = fs::absolute(out).lexically_normal().string();
  const std::string cache_opt = default_cache ? "" : " --cache '" + fs::absolute(cache).lexically_normal().string() + "'";
  std::string s = "#!/bin/bash\n";
  s += fmt::format("# Slurm job array of hopper sweep {}: one array task per case still to run ({}).\n", plan.name,
                   indices.empty() ? "none" : indices);
  s += "# Submit: sbatch " + dir + "/sweep.slurm   then, when all tasks ended: hopper sweep " + file + " --out " + dir +
       cache_opt + " --collect\n";
  s += fmt::format("#SBATCH --job-name=hopper-sweep-{}\n", plan.name);
  s += fmt::format("#SBATCH --cpus-per-task={}\n", threads);
  s += "#SBATCH --output=" + dir + "/slurm/%A_%a.out\n";
  if (!indices.empty()) s += "#SBATCH --array=" + indices + "\n";
  s += "set -euo pipefail\n";
  if (indices.empty()) s += "echo 'nothing to run: every case is in the cache'; exit 0\n";
  s += fmt::format("exec '{}' sweep '{}' --out '{}'{} --case-index \"$SLURM_ARRAY_TASK_ID\" --threads \"${{SLURM_CPUS_PER_TASK:-{}}}\" "
                   "--quiet\n",
                   exe, file, dir, cache_opt, threads);
  fs::create_directories(fs::path(dir) / "slurm");
  WriteTextAtomic(dir + "/sweep.slurm", s, true);
  fs::permissions(dir + "/sweep.slurm", fs::perms::owner_exec | fs::perms::group_exec, fs::perm_options::add);
  WriteTextAtomic(dir + "/cases.txt", "# index\tcase_hash\tseed\tstate\tkeys\n" + list, true);
  std::printf("wrote %s/sweep.slurm (array %s) and %s/cases.txt\n", dir.c_str(), indices.empty() ? "empty" : indices.c_str(),
              dir.c_str());
}

// Writes the tables and prints the summary; returns the exit status (0, or 3 when a case has no results).
int Tables(const sweep::SweepPlan& plan, const std::string& out, const std::string& cache, int cached, int ran) {
  const std::vector<sweep::CaseRow> rows = sweep::ReadCaseRows(plan, cache);
  sweep::WriteSweepTables(plan, rows, out, cache, SweepProvenance(plan));
  int failed = 0, missing = 0;
  for (const sweep::CaseRow& r : rows) {
    const bool bad = r.status == "failed" || r.status == "error" || r.status == "crashed" || r.status == "interrupted";
    if (bad) ++failed;
    if (r.status == "missing") ++missing;
    if (bad || r.status == "missing")
      LogWarning("sweep {}: case {} ({}, seed {}) {}: {}", plan.name, r.index, r.hash.substr(0, 12), r.seed, r.status, r.message);
  }
  std::printf("sweep %s: %zu cases, %d from the cache, %d run now, %d failed, %d missing\n", plan.name.c_str(), plan.cases.size(),
              cached, ran, failed, missing);
  std::printf("tables: %s/campaign.csv %s/cases.csv %s/campaign.h5 %s/sweep.json\n", out.c_str(), out.c_str(), out.c_str(),
              out.c_str());
  return failed + missing > 0 ? kExitNumerical : 0;
}

void RunSweep(const SweepOptions& o, AppContext& context) {
  std::string why;
  if (!o.Validate(&why)) throw InputError(why);
  const sweep::SweepPlan plan = sweep::LoadSweep(o.sweep_path);
  const std::string out = o.out.empty() ? "out/sweep/" + plan.name : o.out;
  const bool default_cache = o.cache.empty();
  const std::string cache = default_cache ? (fs::path(out) / "cases").string() : o.cache;
  if (fs::exists(out) && !fs::is_directory(out)) throw InputError(fmt::format("--out {}: exists and is not a directory", out));
  // DIR belongs to one sweep: refuse to replace another sweep's tables without --force.
  if (std::ifstream in(out + "/sweep.json"); in && !o.force) {
    const nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
    if (!j.is_discarded() && j.contains("sweep") && j["sweep"] != plan.name)
      throw InputError(fmt::format("{}/sweep.json: holds the tables of sweep \"{}\", not \"{}\"; use another --out or --force",
                                   out, j["sweep"].get<std::string>(), plan.name));
  }
  const int cores = std::max(1u, std::thread::hardware_concurrency());
  sweep::RunnerOptions run;
  run.exe = fs::read_symlink("/proc/self/exe").string();  // the children run this very binary
  run.cache_dir = cache;
  run.threads = o.threads > 0 ? o.threads : 1;
  run.jobs = o.jobs > 0 ? o.jobs : std::max(1, cores / run.threads);
  if (!run.Validate(&why)) throw InputError(why);

  std::vector<bool> cached(plan.cases.size());
  std::vector<int> to_run;
  for (const sweep::SweepCase& c : plan.cases) {
    cached[c.index] = sweep::CaseComplete(sweep::CaseDir(cache, c.hash));
    if (!cached[c.index]) to_run.push_back(c.index);
  }
  const int n_cached = static_cast<int>(plan.cases.size() - to_run.size());
  if (o.dry_run) return DryRun(plan, cached, cache, run.jobs, run.threads);
  if (o.emit == "slurm") return EmitSlurm(plan, cached, out, cache, default_cache, run.threads);
  if (o.collect) {
    context.exit_status = Tables(plan, out, cache, n_cached, 0);
    return;
  }
  sweep::InstallInterruptHandlers();
  if (o.case_index) {
    const int i = *o.case_index;
    if (i < 0 || i >= static_cast<int>(plan.cases.size()))
      throw InputError(fmt::format("--case-index {}: the sweep has cases 0 .. {}", i, plan.cases.size() - 1));
    if (const char* task = std::getenv("SLURM_ARRAY_TASK_ID")) run.who = fmt::format("slurm task {}", task);
    const sweep::CaseRun r = sweep::RunCase(plan.cases[i], run);
    std::printf("case %d (%s): %s\n", i, plan.cases[i].hash.c_str(), r.ran ? r.reason.c_str() : "complete in the cache");
    if (sweep::InterruptSignal()) context.exit_status = 128 + sweep::InterruptSignal();
    else if (r.ran && r.exit_status != 0) context.exit_status = kExitNumerical;
    return;
  }

  SweepStatusLine line(plan.name, context.quiet);
  const auto show = [&](const sweep::PoolStatus& s) { line.Update(s); };
  std::vector<sweep::CaseRun> runs;
  std::unique_ptr<sweep::MpiSession> mpi;
  if (sweep::StartedByMpirun()) mpi = std::make_unique<sweep::MpiSession>();
  if (!mpi || mpi->rank() == 0)
    LogInfo("sweep {}: {} cases, {} in the cache, {} to run ({}); cache {}", plan.name, plan.cases.size(), n_cached, to_run.size(),
            mpi && mpi->size() > 1 ? fmt::format("{} MPI worker ranks x {} thread(s)", mpi->size() - 1, run.threads)
                                   : fmt::format("{} job(s) x {} thread(s)", run.jobs, run.threads),
            cache);
  if (mpi) {
    runs = mpi->Run(plan, to_run, run, show);
  } else {
    runs = sweep::RunLocal(plan, to_run, run, show);
  }
  line.Finish();
  if (mpi && mpi->rank() != 0) {  // workers: rank 0 writes the tables
    if (sweep::InterruptSignal()) context.exit_status = 128 + sweep::InterruptSignal();
    return;
  }
  int ran = 0;
  for (const sweep::CaseRun& r : runs) ran += r.ran;
  const int status = Tables(plan, out, cache, n_cached, ran);
  if (sweep::InterruptSignal()) {
    LogWarning("sweep {}: interrupted ({}); complete cases stay in {}; run the same command again to finish", plan.name,
               strsignal(sweep::InterruptSignal()), cache);
    context.exit_status = 128 + sweep::InterruptSignal();
    if (mpi) {
      std::fflush(nullptr);
      std::_Exit(context.exit_status);  // the other ranks are being stopped too: no MPI_Finalize
    }
    return;
  }
  context.exit_status = status;
}

}  // namespace

void RegisterSweep(CLI::App& app, AppContext& context) {
  auto o = std::make_shared<SweepOptions>();
  CLI::App* cmd = app.add_subcommand("sweep", "many hopper sim runs from a sweep file, cached and resumable (docs/sweeps.md)");
  cmd->add_option("sweep", o->sweep_path, "sweep file (TOML); see data_samples/sweeps/")->required();
  cmd->add_option("--out", o->out, "directory of the tables (default out/sweep/<sweep name>)");
  cmd->add_option("--cache", o->cache, "run cache, shared by sweeps (default OUT/cases)");
  cmd->add_option("--jobs", o->jobs, "cases at once (default: cores / threads)")->check(CLI::Range(1, 1024));
  cmd->add_option("--threads", o->threads, "OpenMP threads of each case (default 1)")->check(CLI::Range(1, 1024));
  cmd->add_flag("--dry-run", o->dry_run, "list the cases, which are cached, and the estimated cost; run nothing");
  cmd->add_option("--emit", o->emit, "write a job script instead of running: slurm (OUT/sweep.slurm, OUT/cases.txt)");
  cmd->add_option("--case-index", o->case_index, "run only case I (0-based, as listed by --dry-run; a Slurm array task)")
      ->check(CLI::Range(0, 1000000000));
  cmd->add_flag("--collect", o->collect, "build the tables from the complete cases and name the missing ones; run nothing");
  cmd->add_flag("--force", o->force, "write the tables into an OUT that holds another sweep's tables");
  cmd->callback([o, &context] { RunSweep(*o, context); });
}

}  // namespace hopper::apps
