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
// Exit status: 0 for a finished run, whatever its flow status (steady, clogged, not_steady,
// too_short: read "status" in results.json; clogged is a physical outcome, reported on stderr
// with its time and arch); 2 for a bad scene or command line (nothing written), or dt above the
// engine's stable bound without --allow-unsafe-dt; 3 for a numerical failure (NaN, overlap
// blow-up, a grain leaving the box: the message names step and grain; results.json is written
// with status "failed").
#include <fmt/format.h>

#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "commands.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "core/output.hpp"
#include "core/provenance.hpp"
#include "core/units.hpp"
#include "progress.hpp"
#include "sim/scene/run.hpp"
#include "sim/scene/scene.hpp"

namespace hopper::apps {
namespace {

struct SimOptions {
  std::string scene_path;
  std::string out;
  bool force = false;
  int threads = 0;
  std::optional<double> duration_s;
  bool allow_unsafe_dt = false;
};

struct OutputPaths {
  std::string json, h5, csv, trajectory, xdmf;
};

OutputPaths MakePaths(const std::string& out) {
  namespace fs = std::filesystem;
  OutputPaths p;
  if (fs::path(out).extension() == ".json") {
    const fs::path base = fs::path(out).replace_extension("");
    p.json = out;
    p.h5 = base.string() + ".h5";
    p.csv = base.string() + "_series.csv";
    p.trajectory = base.string() + "_trajectory.h5";
    p.xdmf = base.string() + "_trajectory.xdmf";
  } else {
    const fs::path dir(out);
    p.json = (dir / "results.json").string();
    p.h5 = (dir / "results.h5").string();
    p.csv = (dir / "series.csv").string();
    p.trajectory = (dir / "trajectory.h5").string();
    p.xdmf = (dir / "trajectory.xdmf").string();
  }
  return p;
}

std::string Num(double v, int precision = 4) { return fmt::format("{:.{}g}", v, precision); }

void RunSim(const SimOptions& o, AppContext& context) {
  sim::Scene scene = sim::LoadScene(o.scene_path);
  sim::CheckTimeStep(scene, o.allow_unsafe_dt);
  const std::string out = o.out.empty() ? "out/sim/" + scene.name : o.out;
  const OutputPaths paths = MakePaths(out);
  const bool trajectory = scene.time.trajectory_interval_s > 0;
  // Refuse before any work if an output exists (and --force is not given).
  for (const std::string& p : {paths.json, paths.h5, paths.csv}) CheckOutputWritable(p, o.force);
  if (trajectory) {
    CheckOutputWritable(paths.trajectory, o.force);
    CheckOutputWritable(paths.xdmf, o.force);
  }

  Provenance provenance = MakeProvenance();
  provenance.command = CommandLine();
  provenance.config_text = scene.text;
  provenance.config_path = scene.path;
  provenance.seed = scene.seed;

  sim::RunOptions run;
  run.threads = o.threads;
  run.allow_large_time_step = o.allow_unsafe_dt;
  run.duration_s = o.duration_s;
  run.provenance = provenance;
  std::unique_ptr<AtomicOutput> trajectory_out;
  if (trajectory) {
    trajectory_out = std::make_unique<AtomicOutput>(paths.trajectory, o.force);
    run.trajectory_write_path = trajectory_out->temp_path();
    run.trajectory_final_name = std::filesystem::path(paths.trajectory).filename().string();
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
  LogInfo("sim {}: {} scene, dt = {:.3g} s (engine bound {:.3g} s), {} s", scene.name, ToString(scene.kind),
          scene.time.step_s, scene.time.stable_bound_s, run.duration_s.value_or(scene.time.duration_s));

  const sim::RunResult r = sim::RunScene(scene, run);
  if (progress) progress->Finish();

  sim::WriteResultsH5(paths.h5, scene, r, provenance, o.force);
  sim::WriteSeriesCsv(paths.csv, r, provenance, o.force);
  if (trajectory_out) {
    trajectory_out->Commit();
    WriteTextAtomic(paths.xdmf, r.xdmf_text, o.force);
  }
  sim::WriteResultsJson(paths.json, scene, r, provenance, o.force);

  // Summary on stdout.
  std::string q = "-";
  if (r.status == "steady") {
    const double to_g = r.mean_grain_mass_kg / kGram_kg;
    q = fmt::format("{} ± {} grains/s ({} ± {} g/s), warm-up {:.3f} s", Num(r.flow.rate_per_s, 5), Num(r.flow.rate_se_per_s, 2),
                    Num(r.flow.rate_per_s * to_g, 5), Num(r.flow.rate_se_per_s * to_g, 2), r.flow.warmup_s);
  }
  std::fprintf(stdout,
               "scene: %s\nstatus: %s\nQ: %s\ngrains: %lld  steps: %lld  dt: %.3g s  simulated: %.4g s\n"
               "max overlap: %.3g d  contacts/grain: %.2f  reinjected: %lld\nwall: %.1f s  particle-steps/s: %.3g\n"
               "results: %s\n",
               scene.name.c_str(), r.status.c_str(), q.c_str(), static_cast<long long>(r.grains), static_cast<long long>(r.steps),
               r.dt_s, r.simulated_s, r.max_overlap_d, r.contacts_per_grain, static_cast<long long>(r.reinjected), r.wall_s,
               r.particle_steps_per_s, paths.json.c_str());
  if (!r.message.empty()) std::fprintf(stderr, "hopper sim: %s: %s\n", r.status.c_str(), r.message.c_str());
  const std::string note = sim::SigmaQNote(r.flow);
  if (!note.empty()) std::fprintf(stderr, "hopper sim: %s\n", note.c_str());
  if (r.status == "failed") throw NumericalError(fmt::format("{}: {} (results written to {})", scene.path, r.message, paths.json));
}

}  // namespace

void RegisterSim(CLI::App& app, AppContext& context) {
  auto options = std::make_shared<SimOptions>();
  CLI::App* cmd = app.add_subcommand("sim", "run the DEM simulation of a scene file (docs/scene.md)");
  cmd->add_option("scene", options->scene_path, "scene file (TOML); see data_samples/scenes/")->required();
  cmd->add_option("--out", options->out,
                  "output directory (results.json, results.h5, series.csv, trajectory.h5/.xdmf) or FILE.json; "
                  "default out/sim/<scene name>");
  cmd->add_flag("--force", options->force, "overwrite existing outputs");
  cmd->add_option("--threads", options->threads, "OpenMP threads (default: the scene's run.threads; 0 = one per 4000 grains, at most all cores)")
      ->check(CLI::Range(0, 1024));
  cmd->add_option("--duration-s", options->duration_s, "simulated time after filling, s (overrides time.duration_s)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--allow-unsafe-dt", options->allow_unsafe_dt,
                "accept a time step above the engine's stable bound t_c/40 (speed-versus-error studies)");
  cmd->callback([options, &context] { RunSim(*options, context); });
}

}  // namespace hopper::apps
