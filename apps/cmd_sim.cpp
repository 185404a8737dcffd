// hopper sim SCENE.toml: runs the DEM simulation of a scene (docs/scene.md) and writes its results.
//
// Outputs (--out DIR, the default out/sim/<scene name>):
//   DIR/results.json   summary: status, Q ± σ_Q (grains/s and g/s) with the method of σ_Q, its
//                      degrees of freedom and 68/95 % intervals, N, kinetic energy, max
//                      overlap, contacts per grain, warm-up, wall time, particle-steps/s, provenance
//   DIR/results.h5     the same values with units, the time series, the crossings, the final state;
//                      with a [fields] table also /fields, /outlet_fields, /outlet_profile,
//                      /transition_fields, /transition_height (cg layout, docs/scene.md)
//   DIR/series.csv     time, cumulative crossings, kinetic energy, max overlap
//   DIR/trajectory.h5 + DIR/trajectory.xdmf   H5MD trajectory (when time.trajectory_interval_s > 0)
// With --out FILE.json the summary goes to FILE.json and the others beside it as FILE.h5,
// FILE_series.csv, FILE_trajectory.h5/.xdmf.
//
//   DIR/checkpoint.h5  the full state of the flow phase (sim/scene/checkpoint.hpp), every
//                      run.checkpoint_interval_s wall seconds and at an interruption; removed when
//                      the run finishes. DIR/checkpoint_trajectory.h5: the trajectory frames so far,
//                      kept at an interruption (with a trajectory) and copied into the resumed one.
// --resume continues from DIR/checkpoint.h5 when it is there (it must belong to this scene: the
// SHA-256 of the scene text is compared), else starts afresh. SIGINT/SIGTERM: the current chunk is
// finished, a checkpoint and results.json with status "interrupted" are written (no results.h5,
// series.csv or trajectory.h5), temporary files are removed, exit 130 / 143; a second signal stops
// at once. --stop-after-s T (testing) stops the same way at the first chunk boundary at or after
// simulated time T (exit 143). The output location is checked before the filling: a directory
// (created if missing), writable, with free space for the estimated outputs (exit 2 otherwise).
// --force first removes every output of an earlier run there (results, trajectory, checkpoint).
//
// Exit status: 0 for a finished run, whatever its flow status (steady, clogged, not_steady,
// too_short: read "status" in results.json; clogged is a physical outcome, reported on stderr
// with its time and arch); 2 for a bad scene or command line (nothing written), or dt above the
// engine's stable bound without --allow-unsafe-dt; 3 for a numerical failure (NaN, overlap
// blow-up, a grain leaving the box: the message names step and grain; results.json is written
// with status "failed"); 130 / 143 interrupted by SIGINT / SIGTERM (or --stop-after-s).
#include <fmt/format.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <system_error>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "speed_error_note.hpp"
#include "number_option.hpp"
#include "core/error.hpp"
#include "core/hash.hpp"
#include "core/log.hpp"
#include "core/output.hpp"
#include "command_provenance.hpp"
#include "core/provenance.hpp"
#include "core/units.hpp"
#include "progress.hpp"
#include "sim/scene/checkpoint.hpp"
#include "sim/scene/fields.hpp"
#include "sim/scene/filling.hpp"
#include "sim/scene/run.hpp"
#include "sim/scene/scene.hpp"

namespace hopper::apps {
namespace {

namespace fs = std::filesystem;

// Upper bound of --checkpoint-interval-s (wall seconds): a year.
constexpr double kMaxCheckpointInterval_s = 3.2e7;

struct SimOptions {
  std::string scene_path;
  std::string out;
  bool force = false;
  bool resume = false;
  int threads = 0;
  std::optional<double> duration_s;
  std::optional<double> checkpoint_interval_s;
  std::optional<double> stop_after_s;
  bool allow_unsafe_dt = false;
};

struct OutputPaths {
  std::string out;  // --out as given (or its default)
  std::string dir;  // where every output goes
  std::string json, h5, csv, trajectory, xdmf, checkpoint, checkpoint_trajectory;
};

OutputPaths MakePaths(const std::string& out) {
  OutputPaths p;
  p.out = out;
  if (fs::path(out).extension() == ".json") {
    const fs::path base = fs::path(out).replace_extension("");
    p.dir = fs::path(out).parent_path().empty() ? "." : fs::path(out).parent_path().string();
    p.json = out;
    p.h5 = base.string() + ".h5";
    p.csv = base.string() + "_series.csv";
    p.trajectory = base.string() + "_trajectory.h5";
    p.xdmf = base.string() + "_trajectory.xdmf";
    p.checkpoint = base.string() + "_checkpoint.h5";
    p.checkpoint_trajectory = base.string() + "_checkpoint_trajectory.h5";
  } else {
    const fs::path dir(out);
    p.dir = out;
    p.json = (dir / "results.json").string();
    p.h5 = (dir / "results.h5").string();
    p.csv = (dir / "series.csv").string();
    p.trajectory = (dir / "trajectory.h5").string();
    p.xdmf = (dir / "trajectory.xdmf").string();
    p.checkpoint = (dir / "checkpoint.h5").string();
    p.checkpoint_trajectory = (dir / "checkpoint_trajectory.h5").string();
  }
  return p;
}

std::string Num(double v, int precision = 4) { return fmt::format("{:.{}g}", v, precision); }
std::string Megabytes(std::uintmax_t bytes) { return fmt::format("{:.2f} MB", static_cast<double>(bytes) / 1e6); }

// Signals: the first SIGINT/SIGTERM sets the flag (the run stops at the next chunk boundary);
// a second one ends the process at once with the default action.
volatile std::sig_atomic_t g_signal = 0;

void OnSignal(int sig) {  // internal linkage (the sweep has its own handler)
  if (g_signal != 0) {
    std::signal(sig, SIG_DFL);
    std::raise(sig);
    return;
  }
  g_signal = sig;
}

class SignalScope {
 public:
  SignalScope() {
    g_signal = 0;
    struct sigaction action {};
    action.sa_handler = OnSignal;
    sigemptyset(&action.sa_mask);
    sigaction(SIGINT, &action, &old_int_);
    sigaction(SIGTERM, &action, &old_term_);
  }
  ~SignalScope() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }

 private:
  struct sigaction old_int_ {};
  struct sigaction old_term_ {};
};

const char* InterruptReason() {
  if (g_signal == SIGINT) return "SIGINT";
  if (g_signal == SIGTERM) return "SIGTERM";
  return nullptr;
}

// Estimated bytes of every output of a run (upper side): final state, time series, crossings
// (about one per grain per simulated second), trajectory frames, fields, and the checkpoint with
// its temporary copy during a rewrite; HDF5 overhead 64 kB per file and 1 MB of margin.
std::uintmax_t EstimateOutputBytes(const sim::Scene& scene, double duration_s, std::string* detail) {
  const double n = scene.kind == sim::SceneKind::kHopper ? static_cast<double>(sim::HopperGrainCount(scene))
                                                          : static_cast<double>(scene.explicit_grains.size());
  const double samples = duration_s / scene.time.sample_interval_s + 2;
  const double crossings = n * std::max(1.0, duration_s);
  const double frames = scene.time.trajectory_interval_s > 0 ? duration_s / scene.time.trajectory_interval_s + 1 : 0;
  double cells = 0;
  if (scene.kind == sim::SceneKind::kHopper && scene.fields.enabled)
    cells = static_cast<double>(sim::GridOptions(scene).grid.cells() + sim::BandOptions(scene).grid.cells() +
                                sim::TransitionOptions(scene).grid.cells());
  const double results = n * 6 * 8 + samples * 4 * (8 + 20) + crossings * 16 + cells * 40 * 8 + 64e3 * 3;
  const double trajectory = frames * (n * 5 * 8 + 16) + n * 24 + 64e3;
  // Grains (14 arrays), about 3 pairs per grain (index + spring), walls, references, anchors, history.
  const double checkpoint =
      scene.kind == sim::SceneKind::kHopper ? n * (14 * 8 + 3 * 16 + 2 * 16 + 7 * 8) + crossings * 16 + samples * 32 + cells * 40 * 8 * 5 + 64e3 : 0;
  const double total = results + 2 * trajectory + 2 * checkpoint + 1e6;
  *detail = fmt::format("{:.0f} grains, {:.0f} trajectory frames{}", n, frames,
                        cells > 0 ? fmt::format(", {:.0f} field cells", cells) : std::string());
  return static_cast<std::uintmax_t>(total);
}

// The output location before any work: a directory (created if missing), writable, with free
// space for the estimated outputs. InputError naming the path and the numbers otherwise.
void CheckOutputLocation(const OutputPaths& p, const sim::Scene& scene, double duration_s) {
  std::error_code ec;
  const fs::path dir(p.dir);
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    throw InputError(fmt::format("--out {}: exists and is not a directory (the outputs need a directory)", p.dir));
  fs::create_directories(dir, ec);
  if (ec) throw InputError(fmt::format("--out {}: cannot create the directory: {}", p.dir, ec.message()));
  const fs::path probe = dir / fmt::format(".hopper-write-test.tmp-{}", ::getpid());
  {
    std::ofstream f(probe, std::ios::binary);
    f << "hopper";
    f.flush();
    const bool ok = static_cast<bool>(f);
    const int err = errno;
    f.close();
    fs::remove(probe, ec);
    if (!ok) throw InputError(fmt::format("--out {}: not writable: {}", p.dir, std::strerror(err)));
  }
  std::string detail;
  const std::uintmax_t need = EstimateOutputBytes(scene, duration_s, &detail);
  const fs::space_info space = fs::space(dir, ec);
  if (!ec && space.available < need)
    throw InputError(fmt::format("--out {}: {} free, the outputs need about {} ({}); free some space or choose "
                                 "another --out",
                                 p.dir, Megabytes(space.available), Megabytes(need), detail));
}

// "status" of an existing results.json, "" when there is none or it cannot be read.
std::string ExistingStatus(const std::string& json_path) {
  std::ifstream f(json_path);
  if (!f) return "";
  try {
    const nlohmann::json j = nlohmann::json::parse(f);
    return j.value("status", std::string());
  } catch (const std::exception&) {
    return "";
  }
}

std::vector<std::string> OutputNames(const OutputPaths& p) {
  return {p.json, p.h5, p.csv, p.trajectory, p.xdmf, p.checkpoint, p.checkpoint_trajectory};
}

// Temporary files .NAME.tmp-PID of our outputs left by a killed run: all of them (--force), or
// those of processes that no longer exist (--resume).
void RemoveLeftOverTemporaries(const OutputPaths& p, bool only_of_dead_processes) {
  std::error_code ec;
  for (const std::string& name : OutputNames(p)) {
    const fs::path path(name);
    const std::string prefix = "." + path.filename().string() + ".tmp-";
    const fs::path parent = path.parent_path().empty() ? fs::path(".") : path.parent_path();
    for (const fs::directory_entry& e : fs::directory_iterator(parent, ec)) {
      const std::string file = e.path().filename().string();
      if (file.rfind(prefix, 0) != 0) continue;
      const long pid = std::strtol(file.c_str() + prefix.size(), nullptr, 10);
      const bool dead = pid <= 0 || (::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH);
      if (!only_of_dead_processes || dead) fs::remove(e.path(), ec);
    }
  }
}

// --force: every output of an earlier run goes first, so that nothing stale (a trajectory, a
// checkpoint, left-over temporary files of a killed run) sits beside the new results.
void RemovePreviousOutputs(const OutputPaths& p) {
  std::error_code ec;
  for (const std::string& name : OutputNames(p)) {
    if (fs::is_regular_file(name, ec)) {
      fs::remove(name, ec);
      if (ec) throw InputError(fmt::format("{}: cannot remove the earlier output: {}", name, ec.message()));
      LogInfo("--force: removed {}", name);
    }
  }
  RemoveLeftOverTemporaries(p, /*only_of_dead_processes=*/false);
}

// Before any work: the checkpoint to continue from ("" = a fresh run), after checking that the
// outputs may be written (existing ones only with --force, or an interrupted run with --resume).
std::string PrepareOutputs(const SimOptions& o, const OutputPaths& paths, const sim::Scene& scene, const std::string& sha,
                           bool trajectory) {
  const bool interrupted_before = ExistingStatus(paths.json) == "interrupted";
  std::string resume_from;
  if (o.force) {
    RemovePreviousOutputs(paths);
  } else {
    if (o.resume) RemoveLeftOverTemporaries(paths, /*only_of_dead_processes=*/true);
    if (o.resume && fs::exists(paths.checkpoint)) {
      const sim::CheckpointInfo info = sim::ReadCheckpointInfo(paths.checkpoint);
      if (info.scene_sha256 != sha)
        throw InputError(fmt::format("{}: the checkpoint belongs to the scene {} (SHA-256 {}), not to {} (SHA-256 {}); "
                                     "use the scene it was started with, or --force to start afresh",
                                     paths.checkpoint, info.scene_path, info.scene_sha256, scene.path, sha));
      resume_from = paths.checkpoint;
    }
    if (interrupted_before && !o.resume)
      throw InputError(fmt::format("{}: an interrupted run is there (status \"interrupted\"{}); continue it with "
                                   "--resume or start afresh with --force",
                                   paths.json, fs::exists(paths.checkpoint) ? ", " + paths.checkpoint : std::string()));
    if (!fs::exists(paths.json) && fs::exists(paths.checkpoint) && !o.resume)
      throw InputError(fmt::format("{}: a checkpoint of an earlier run is there; continue it with --resume or start "
                                   "afresh with --force",
                                   paths.checkpoint));
    if (!(o.resume && interrupted_before)) CheckOutputWritable(paths.json, false);
    for (const std::string& p : {paths.h5, paths.csv}) CheckOutputWritable(p, false);
    if (trajectory) {
      CheckOutputWritable(paths.trajectory, false);
      CheckOutputWritable(paths.xdmf, false);
    }
  }
  return resume_from;
}

void PrintSummary(const sim::Scene& scene, const sim::RunResult& r, const std::string& json_path) {
  std::string q = "-";
  if (r.status == ResultStatus::kSteady) {
    const double to_g = r.mean_grain_mass_kg / kGram_kg;
    q = fmt::format("{} ± {} grains/s ({} ± {} g/s), warm-up {:.3f} s", Num(r.flow.rate_per_s, 5), Num(r.flow.rate_se_per_s, 2),
                    Num(r.flow.rate_per_s * to_g, 5), Num(r.flow.rate_se_per_s * to_g, 2), r.flow.warmup_s);
  }
  std::string dt_note;
  if (r.allow_unsafe_dt)
    dt_note = r.dt_above_bound ? fmt::format(" (--allow-unsafe-dt: above the stable bound {:.3g} s)", r.stable_bound_s)
                               : fmt::format(" (--allow-unsafe-dt given; within the stable bound {:.3g} s)", r.stable_bound_s);
  std::fprintf(stdout,
               "scene: %s\nstatus: %s\nQ: %s\ngrains: %lld  steps: %lld  dt: %.3g s%s  simulated: %.4g s\n"
               "max overlap: %.3g d  contacts/grain: %.2f  reinjected: %lld\nwall: %.1f s  particle-steps/s: %.3g\n",
               scene.name.c_str(), ToString(r.status), q.c_str(), static_cast<long long>(r.grains), static_cast<long long>(r.steps),
               r.dt_s, dt_note.c_str(), r.simulated_s, r.max_overlap_d, r.contacts_per_grain, static_cast<long long>(r.reinjected), r.wall_s,
               r.particle_steps_per_s);
  std::fprintf(stdout, "predicted error: %s\nresults: %s\n", PredictedErrorNote(scene).c_str(), json_path.c_str());  // speed_error_note.hpp
}

// An interrupted run: the frames so far beside the checkpoint, results.json with status
// "interrupted" and how to continue; exit 130 (SIGINT) or 143 (SIGTERM, --stop-after-s).
void FinishInterrupted(const SimOptions& o, const OutputPaths& paths, const sim::Scene& scene, const sim::RunResult& r,
                       const Provenance& provenance, AtomicOutput* trajectory_out, AppContext& context) {
  std::error_code ec;
  if (trajectory_out) {
    fs::rename(trajectory_out->temp_path(), paths.checkpoint_trajectory, ec);
    if (ec) LogWarning("{}: the trajectory so far could not be kept: {}", paths.checkpoint_trajectory, ec.message());
  }
  nlohmann::json j = sim::ResultsToJson(scene, r, provenance);
  if (fs::exists(paths.checkpoint)) j["checkpoint"] = paths.checkpoint;
  j["resume_command"] = fmt::format("hopper sim {} --out {} --resume", o.scene_path, paths.out);
  WriteJsonAtomic(paths.json, j, /*force=*/true);
  PrintSummary(scene, r, paths.json);
  std::fprintf(stderr, "hopper sim: %s; continue with: %s\n", r.message.c_str(), j["resume_command"].get<std::string>().c_str());
  context.exit_status = r.stopped_by == "SIGINT" ? 128 + SIGINT : 128 + SIGTERM;
}

void RunSim(const SimOptions& o, AppContext& context) {
  sim::Scene scene = sim::LoadScene(o.scene_path);
  sim::CheckTimeStep(scene, o.allow_unsafe_dt);
  sim::CheckMemory(scene, o.duration_s.value_or(scene.time.duration_s));
  const std::string out = o.out.empty() ? "out/sim/" + scene.name : o.out;
  const OutputPaths paths = MakePaths(out);
  const bool trajectory = scene.time.trajectory_interval_s > 0;
  const std::string sha = Sha256Hex(scene.text);
  const double duration_s = o.duration_s.value_or(scene.time.duration_s);
  // Before any work: existing outputs, --resume, the location (directory, writable, free space).
  const std::string resume_from = PrepareOutputs(o, paths, scene, sha, trajectory);
  CheckOutputLocation(paths, scene, duration_s);

  const Provenance provenance = CommandProvenance(scene.path, scene.text, scene.seed);

  sim::RunOptions run;
  run.threads = o.threads;
  run.allow_large_time_step = o.allow_unsafe_dt;
  run.duration_s = o.duration_s;
  run.provenance = provenance;
  run.checkpoint_path = paths.checkpoint;
  run.checkpoint_interval_s = o.checkpoint_interval_s.value_or(scene.checkpoint_interval_s);
  run.scene_sha256 = sha;
  run.interrupt = InterruptReason;
  run.stop_after_s = o.stop_after_s;
  run.resume_from = resume_from;
  if (!resume_from.empty() && fs::exists(paths.checkpoint_trajectory)) run.resume_trajectory = paths.checkpoint_trajectory;
  std::unique_ptr<AtomicOutput> trajectory_out;
  if (trajectory) {
    trajectory_out = std::make_unique<AtomicOutput>(paths.trajectory, o.force);
    run.trajectory_write_path = trajectory_out->temp_path();
    run.trajectory_final_name = fs::path(paths.trajectory).filename().string();
  }
  std::unique_ptr<Progress> progress;
  std::string phase;
  run.progress = [&](const std::string& p, double done_s, double total_s) {
    if (p != phase) {
      if (progress) progress->Finish();
      phase = p;
      progress = std::make_unique<Progress>(fmt::format("sim {} ({})", scene.name, p), total_s, "sim-s", context.quiet);
    }
    progress->Update(done_s);
  };
  LogInfo("sim {}: {} scene, dt = {:.3g} s (engine bound {:.3g} s), {} s{}", scene.name, ToString(scene.kind), scene.time.step_s,
          scene.time.stable_bound_s, duration_s, resume_from.empty() ? "" : ", resumed from " + resume_from);

  sim::RunResult r;
  {
    const SignalScope signals;
    r = sim::RunScene(scene, run);
  }
  if (progress) progress->Finish();
  if (r.interrupted) {
    FinishInterrupted(o, paths, scene, r, provenance, trajectory_out.get(), context);
    return;
  }

  // Existing outputs were refused or removed above; results.json of an interrupted run is replaced.
  sim::WriteResultsH5(paths.h5, scene, r, provenance, o.force);
  sim::WriteSeriesCsv(paths.csv, r, provenance, o.force);
  if (trajectory_out) {
    trajectory_out->Commit();
    WriteTextAtomic(paths.xdmf, r.xdmf_text, o.force);
  }
  sim::WriteResultsJson(paths.json, scene, r, provenance, /*force=*/true);
  // The run is complete: its checkpoint is no longer needed.
  std::error_code ec;
  fs::remove(paths.checkpoint, ec);
  fs::remove(paths.checkpoint_trajectory, ec);

  PrintSummary(scene, r, paths.json);
  if (!r.message.empty()) std::fprintf(stderr, "hopper sim: %s: %s\n", ToString(r.status), r.message.c_str());
  const std::string note = sim::SigmaQNote(r.flow);
  if (!note.empty()) std::fprintf(stderr, "hopper sim: %s\n", note.c_str());
  if (r.status == ResultStatus::kFailed) throw NumericalError(fmt::format("{}: {} (results written to {})", scene.path, r.message, paths.json));
}

}  // namespace

void RegisterSim(CLI::App& app, AppContext& context) {
  auto options = std::make_shared<SimOptions>();
  CLI::App* cmd = app.add_subcommand("sim", "run the DEM simulation of a scene file (docs/scene.md)");
  cmd->add_option("scene", options->scene_path, "scene file (TOML); see data_samples/scenes/")->required();
  cmd->add_option("--out", options->out,
                  "output directory (results.json, results.h5, series.csv, trajectory.h5/.xdmf, checkpoint.h5) or "
                  "FILE.json; default out/sim/<scene name>");
  CLI::Option* force = cmd->add_flag("--force", options->force,
                                     "remove every output of an earlier run in the output location first (results, "
                                     "trajectory, checkpoint), then run afresh");
  cmd->add_flag("--resume", options->resume,
                "continue the interrupted run from DIR/checkpoint.h5 if it is there (it must belong to this scene), "
                "else start afresh")
      ->excludes(force);
  cmd->add_option("--threads", options->threads, "OpenMP threads (default: the scene's run.threads; 0 = one per 4000 grains, at most all cores)")
      ->check(CLI::Range(0, 1024));
  cmd->add_option("--duration-s", options->duration_s, "simulated time after filling, s (overrides time.duration_s; 0 < T <= 1e4)")
      ->check(FiniteNumber(0, sim::kMaxDuration_s, "s", /*lo_open=*/true));
  cmd->add_option("--checkpoint-interval-s", options->checkpoint_interval_s,
                  "wall seconds between checkpoints of the flow phase (overrides run.checkpoint_interval_s, default 600; "
                  "0 = only at an interruption)")
      ->check(FiniteNumber(0, kMaxCheckpointInterval_s, "s"));
  cmd->add_option("--stop-after-s", options->stop_after_s,
                  "testing: stop as if interrupted (checkpoint, status interrupted, exit 143) at the first chunk boundary "
                  "at or after this simulated time, s")
      ->check(FiniteNumber(0, sim::kMaxDuration_s, "s"));
  cmd->add_flag("--allow-unsafe-dt", options->allow_unsafe_dt,
                "accept a time step above the engine's stable bound t_c/40 (speed-versus-error studies)");
  cmd->footer(
      "Status in results.json: steady, not_steady, too_short, clogged, no_flow (hopper); completed (grains); failed; "
      "interrupted (SIGINT/SIGTERM or --stop-after-s: checkpoint written, continue with --resume).\n"
      "Exit status: 0 finished run (any flow status), 2 bad scene, command line or output location (unwritable, a "
      "file, too little free space, disk full), 3 numerical failure, 130 interrupted by SIGINT, 143 by SIGTERM or "
      "--stop-after-s. A second signal stops at once.");
  cmd->callback([options, &context] { RunSim(*options, context); });
}

}  // namespace hopper::apps
