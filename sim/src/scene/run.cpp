// Running a scene (fill, open, flow with counting and re-injection) and writing the results.
// Statuses and file contents are described in sim/include/sim/scene/run.hpp.
#include "sim/scene/run.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <string>

#include "core/error.hpp"
#include "core/flow_result.hpp"
#include "core/h5.hpp"
#include "core/log.hpp"
#include "core/output.hpp"
#include "core/units.hpp"
#include "sim/scene/checkpoint.hpp"

namespace hopper::sim {
namespace {

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// Steps between the checks of the flow phase: short enough that an interruption waits at most
// about a second (the paper pile, 1 ms per step), long enough that the checks cost nothing.
constexpr std::int64_t kChunkSteps = 1000;

// Runs the flow phase up to `steps` solver steps in chunks (boundaries at multiples of the chunk
// from step 0, so a resumed run has the same ones), reporting progress. At chunk boundaries:
// a checkpoint every checkpoint_interval_s wall seconds, and a stop (an interrupt, or
// stop_after_s reached) with a checkpoint, the reason in *stopped_by. Returns the first non-ok status.
StepStatus RunFlow(Solver& solver, std::int64_t steps, const RunOptions& options,
                   const std::function<void(bool at_stop)>& checkpoint, std::string* stopped_by) {
  const double dt = solver.options().time_step_s;
  const double total_s = static_cast<double>(steps) * dt;
  const std::int64_t chunk = kChunkSteps;
  StepStatus status;
  solver.Start();
  auto last_checkpoint = std::chrono::steady_clock::now();
  while (solver.step() < steps) {
    // Checked before each chunk, so a signal during the filling stops before the first one.
    if (options.interrupt) {
      if (const char* why = options.interrupt()) *stopped_by = why;
    }
    if (stopped_by->empty() && options.stop_after_s && solver.time_s() >= *options.stop_after_s)
      *stopped_by = fmt::format("stop_after_s = {} s reached", *options.stop_after_s);
    if (!stopped_by->empty()) {
      checkpoint(/*at_stop=*/true);
      return status;
    }
    const std::int64_t n = std::min(chunk - solver.step() % chunk, steps - solver.step());
    status = solver.Steps(n);
    if (options.progress) options.progress("flow", solver.time_s(), total_s);
    LogDebug("flow: t = {:.4f} of {:.4f} s, step {}", solver.time_s(), total_s, solver.step());
    if (!status.ok()) break;
    if (options.checkpoint_interval_s > 0 && Seconds(last_checkpoint) >= options.checkpoint_interval_s &&
        solver.step() < steps) {
      checkpoint(/*at_stop=*/false);
      last_checkpoint = std::chrono::steady_clock::now();
    }
  }
  solver.Finish();
  return status;
}

double MeanContacts(const Solver& solver) {
  const std::vector<int> c = solver.ContactsPerGrain();
  if (c.empty()) return 0.0;
  double sum = 0;
  for (int v : c) sum += v;
  return sum / static_cast<double>(c.size());
}

}  // namespace

void CheckTimeStep(const Scene& scene, bool allow_large_time_step) {
  if (scene.time.step_s > scene.time.stable_bound_s && !allow_large_time_step)
    throw InputError(fmt::format(
        "{}: time.step_s = {:.4g} s exceeds the stable bound {:.4g} s (Hertz contact time of the smallest grains at "
        "time.impact_speed_m_s = {} m/s divided by {}, or for heavy damping the damped-oscillator limit); lower it, use \"auto\" ({:.4g} s here), or override with "
        "--allow-unsafe-dt",
        scene.time.step_where, scene.time.step_s, scene.time.stable_bound_s, scene.time.impact_speed_m_s, kStepsPerContact,
        scene.time.stable_bound_s * kStepsPerContact / scene.time.auto_steps_per_contact));
}

double EstimateRunMemoryBytes(const Scene& scene, double duration_s) {
  const double n = scene.kind == SceneKind::kHopper ? static_cast<double>(HopperGrainCount(scene))
                                                    : static_cast<double>(scene.explicit_grains.size());
  const double samples = duration_s / scene.time.sample_interval_s + 2;
  // Time series (4 doubles a sample) and crossings (time and id, about one per grain per second).
  const double series = samples * 4 * 8 + n * std::max(1.0, duration_s) * 16;
  return kRunBaseBytes + n * kRunBytesPerGrain + series;
}

double AvailableMemoryBytes() {
  double available = 0;
  std::ifstream meminfo("/proc/meminfo");
  std::string key;
  double kb = 0;
  std::string unit;
  while (meminfo >> key >> kb >> unit)
    if (key == "MemAvailable:") available = kb * 1024;
  if (available <= 0) {
    const long pages = ::sysconf(_SC_AVPHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
    if (pages > 0 && page > 0) available = static_cast<double>(pages) * static_cast<double>(page);
  }
  std::ifstream cgroup("/sys/fs/cgroup/memory.max");
  std::string limit;
  if (cgroup >> limit && limit != "max") {
    char* end = nullptr;
    const double bytes = std::strtod(limit.c_str(), &end);
    if (end != limit.c_str() && bytes > 0 && (available <= 0 || bytes < available)) available = bytes;
  }
  return available;
}

void CheckMemory(const Scene& scene, double duration_s) {
  const double need = EstimateRunMemoryBytes(scene, duration_s);
  const double have = AvailableMemoryBytes();
  if (have <= 0 || need <= have) return;
  const double n = scene.kind == SceneKind::kHopper ? static_cast<double>(HopperGrainCount(scene))
                                                    : static_cast<double>(scene.explicit_grains.size());
  const std::string where = scene.kind == SceneKind::kHopper && !scene.fill.grains_where.empty() ? scene.fill.grains_where : scene.path;
  throw InputError(fmt::format(
      "{}: the run needs about {:.3g} GB of memory for {:.4g} grains ({:.0f} bytes a grain), but {:.3g} GB are available "
      "(MemAvailable, or the cgroup limit); about {:.3g} grains fit: lower the number of grains (fill.grains, or the "
      "geometry and geometry.fill_height_mm) or run on a larger machine",
      where, need / 1e9, n, kRunBytesPerGrain, have / 1e9, std::max(0.0, (have - kRunBaseBytes) / kRunBytesPerGrain)));
}

namespace {

// The world of the flow phase: filled and settled (hopper), the explicit grains (grains scene),
// or the grains and walls of a checkpoint (*resume_state then holds the solver's state).
World StartWorld(const Scene& scene, const SolverOptions& solver_options, const RunOptions& options, std::int64_t steps,
                 RunResult* r, CheckpointInfo* resume_info, SolverState* resume_state) {
  World world;
  if (!options.resume_from.empty()) {
    if (scene.kind != SceneKind::kHopper) throw InputError(fmt::format("{}: only hopper scenes are resumable", scene.path));
    *resume_info = ReadCheckpointInfo(options.resume_from);
    if (resume_info->dt_s != r->dt_s)
      throw InputError(fmt::format("{}: the checkpoint was run with dt = {:.6g} s, the scene now gives {:.6g} s",
                                   options.resume_from, resume_info->dt_s, r->dt_s));
    if (resume_info->threads != r->threads)
      LogInfo("{}: the checkpoint was run with {} threads, this run has {} (the results do not depend on the "
              "thread count)",
              options.resume_from, resume_info->threads, r->threads);
    if (resume_info->total_steps != steps)
      LogInfo("{}: the run was started for {} steps and now runs {} (duration changed)", options.resume_from,
              resume_info->total_steps, steps);
    *resume_state = ReadSolverState(options.resume_from);
    world.particles = resume_state->particles;
    world.walls = resume_info->walls;
    r->fill = resume_info->fill;
    LogInfo("{}: resuming at t = {:.4f} s (step {} of {})", options.resume_from, resume_info->time_s, resume_info->step,
            steps);
  } else if (scene.kind == SceneKind::kHopper) {
    if (options.progress) options.progress("filling", 0.0, scene.fill.settle_max_s);
    world = FillHopper(scene, solver_options, &r->fill, options.skip_settling);
  } else {
    for (const ExplicitGrain& g : scene.explicit_grains)
      world.particles.Add(g.x_m, g.y_m, 0.5 * g.diameter_m, scene.grains.density_kg_m3, g.vx_m_s, g.vy_m_s, g.omega_rad_s);
    for (const WallSegment& w : scene.walls) world.walls.push_back({w.x0_m, w.y0_m, w.x1_m, w.y1_m});
  }
  return world;
}

// Status, message and flow-rate estimate of a finished (or stopped) run (precedence in run.hpp).
void Classify(const Scene& scene, RunResult& r) {
  const bool failed = !r.step_status.ok() && r.step_status.code != StepCode::kStopped;
  if (failed) {
    r.status = ResultStatus::kFailed;
    r.message = r.step_status.message;
  } else if (r.interrupted) {
    r.status = ResultStatus::kInterrupted;
    r.message = fmt::format("interrupted ({}) at t = {:.4f} s, step {}; {}", r.stopped_by, r.simulated_s, r.steps,
                            scene.kind == SceneKind::kHopper ? "the state is in the checkpoint"
                                                             : "no checkpoint (a grains scene starts afresh)");
  } else if (scene.kind == SceneKind::kGrains) {
    r.status = ResultStatus::kCompleted;
  } else if (r.clogged) {
    r.status = ResultStatus::kClogged;
    r.flow.status = FlowStatus::kClogged;
    r.message = fmt::format("no grain passed the outlet from t = {:.4f} s to t = {:.4f} s (clogging.no_flow_s = {} s); {}",
                            r.clog_time_s, r.clog_detected_s, scene.clog.no_flow_s,
                            r.arch.found ? fmt::format("arch of {} grains spanning {:.2f} mm", r.arch.ids.size(), MToMm(r.arch.span_m))
                                         : std::string("arch not identified"));
  } else {
    r.flow = EstimateFlowRate(r.crossings, 0.0, r.simulated_s, scene.time.sample_interval_s, scene.time.warmup_min_s);
    r.status = r.flow.status;
    r.message = r.flow.message;
    if (r.clogs_broken > 0)
      r.message += fmt::format("{}the flow stopped for clogging.no_flow_s = {} s and resumed {} time(s) (an arch broke, the last "
                               "clog at t = {:.4f} s); Q and its error include those pauses",
                               r.message.empty() ? "" : "; ", scene.clog.no_flow_s, r.clogs_broken, r.clog_time_s);
    if (r.flow.status == FlowStatus::kSteady) {
      double sum = 0;
      int count = 0;
      for (const TimeSample& s : r.samples)
        if (s.time_s >= r.flow.warmup_s) sum += s.kinetic_energy_J, ++count;
      r.mean_kinetic_energy_J = count ? sum / count : 0.0;
      r.fields.started_before_steady = r.fields.enabled && r.fields.snapshots > 0 && r.flow.warmup_s > r.fields.first_s + 1e-12;
    }
  }
}

}  // namespace

RunResult RunScene(const Scene& scene, const RunOptions& options) {
  RunResult r;
  CheckTimeStep(scene, options.allow_large_time_step);
  CheckMemory(scene, options.duration_s.value_or(scene.time.duration_s));
  SolverOptions solver_options = MakeSolverOptions(scene, options.threads, options.allow_large_time_step);
  r.dt_s = solver_options.time_step_s;
  r.stable_bound_s = scene.time.stable_bound_s;
  r.allow_unsafe_dt = options.allow_large_time_step;
  r.dt_above_bound = r.dt_s > r.stable_bound_s;
  r.threads = solver_options.threads;
  const double duration_s = options.duration_s.value_or(scene.time.duration_s);
  const std::int64_t steps = std::max<std::int64_t>(1, std::llround(duration_s / r.dt_s));

  CheckpointInfo resume;
  SolverState resume_state;
  World world = StartWorld(scene, solver_options, options, steps, &r, &resume, &resume_state);
  const std::vector<Wall> walls = world.walls;
  r.grains = static_cast<std::int64_t>(world.particles.size());
  double mass = 0;
  for (double m : world.particles.mass_kg) mass += m;
  r.mean_grain_mass_kg = r.grains > 0 ? mass / static_cast<double>(r.grains) : 0.0;

  std::vector<double> radius_by_id(world.particles.size());
  for (std::size_t i = 0; i < world.particles.size(); ++i) radius_by_id[world.particles.id[i]] = world.particles.radius_m[i];

  Solver solver(std::move(world), solver_options);
  std::unique_ptr<FlowCounter> counter;
  std::unique_ptr<Reinjector> reinjector;
  std::unique_ptr<FieldSampler> sampler;
  std::unique_ptr<H5mdWriter> writer;
  std::unique_ptr<TrajectoryRecorder> recorder;
  if (scene.kind == SceneKind::kHopper) {
    counter = std::make_unique<FlowCounter>(scene, r.dt_s);
    reinjector = std::make_unique<Reinjector>(scene, r.dt_s);
    solver.AddObserver(counter.get());
    // Fields only when asked for ([fields]); before the re-injection, so that a snapshot's
    // contacts and positions belong to the same configuration.
    if (scene.fields.enabled) {
      sampler = std::make_unique<FieldSampler>(scene, r.dt_s);
      solver.AddObserver(sampler.get());
    }
    solver.AddObserver(reinjector.get());
  }
  // --- Hexagonal order ψ6 (observers.hpp OrderSampler): at opening and every order.interval_s.
  std::unique_ptr<OrderSampler> order;
  if (scene.kind == SceneKind::kHopper && scene.order.interval_s > 0) {
    order = std::make_unique<OrderSampler>(scene, r.dt_s);
    solver.AddObserver(order.get());
  }
  // --- end ψ6
  if (!options.trajectory_write_path.empty()) {
    std::vector<double> box = scene.kind == SceneKind::kHopper
                                  ? std::vector<double>{scene.geometry.width_m, scene.geometry.height_m}
                                  : std::vector<double>{0.0, 0.0};
    writer = std::make_unique<H5mdWriter>(options.trajectory_write_path, options.trajectory_final_name, options.provenance,
                                          radius_by_id, box);
    const double interval = scene.time.trajectory_interval_s > 0 ? scene.time.trajectory_interval_s : duration_s / 100;
    recorder = std::make_unique<TrajectoryRecorder>(writer.get(), interval, r.dt_s);
    solver.AddObserver(recorder.get());
  }
  if (!options.resume_from.empty()) {
    solver.LoadState(std::move(resume_state));
    RestoreObservers(options.resume_from, {counter.get(), reinjector.get(), sampler.get(), order.get()});
    if (writer) {
      const std::int64_t copied =
          options.resume_trajectory.empty() ? 0 : CopyTrajectoryFrames(options.resume_trajectory, resume.step, writer.get());
      if (copied != resume.trajectory_frames)
        LogWarning("{}: {} of the {} trajectory frames before t = {:.4f} s were recovered{}; the trajectory has a gap",
                   options.resume_from, copied, resume.trajectory_frames, resume.time_s,
                   options.resume_trajectory.empty() ? " (no earlier trajectory file)" : " from " + options.resume_trajectory);
    }
  }

  const auto start = std::chrono::steady_clock::now();
  // A periodic checkpoint that cannot be written (disk full) is a warning: the run goes on and
  // the next one may succeed; the checkpoint of a stop must be written (InputError otherwise).
  const auto checkpoint = [&](bool at_stop) {
    if (options.checkpoint_path.empty() || !counter) return;
    CheckpointInfo info;
    info.scene_sha256 = options.scene_sha256;
    info.scene_path = scene.path;
    info.step = solver.step();
    info.total_steps = steps;
    info.threads = r.threads;
    info.time_s = solver.time_s();
    info.dt_s = r.dt_s;
    info.wall_s = resume.wall_s + Seconds(start);
    info.trajectory_frames = writer ? writer->frames() : 0;
    info.fill = r.fill;
    info.walls = walls;
    const auto t0 = std::chrono::steady_clock::now();
    try {
      WriteCheckpoint(options.checkpoint_path, options.provenance, info, solver,
                      {counter.get(), reinjector.get(), sampler.get(), order.get()});
    } catch (const InputError& e) {
      if (at_stop) throw;
      LogWarning("checkpoint at t = {:.4f} s not written (the run goes on): {}", info.time_s, e.what());
      return;
    }
    r.checkpoint_write_s = Seconds(t0);
    ++r.checkpoints;
    LogInfo("{}: checkpoint at t = {:.4f} s (step {}) written in {:.3f} s", options.checkpoint_path, info.time_s, info.step,
            r.checkpoint_write_s);
  };
  LogInfo("{}: flow phase: {} grains, steps {} to {} of {:.3g} s", scene.name, r.grains, solver.step(), steps, r.dt_s);
  r.step_status = RunFlow(solver, steps, options, checkpoint, &r.stopped_by);
  r.interrupted = !r.stopped_by.empty();
  r.wall_s = resume.wall_s + Seconds(start);
  r.steps = solver.step();
  r.simulated_s = solver.time_s();
  r.particle_steps_per_s = r.wall_s > 0 ? static_cast<double>(r.grains) * static_cast<double>(r.steps) / r.wall_s : 0.0;
  r.kinetic_energy_J = solver.KineticEnergy_J();
  r.contacts_per_grain = MeanContacts(solver);
  r.final_particles = solver.particles();
  r.max_overlap_m = counter ? std::max(counter->max_overlap_m(), solver.max_overlap_m()) : solver.max_overlap_m();
  r.max_overlap_d = r.max_overlap_m / scene.grains.diameter_m;
  if (writer) {
    writer->Close();
    r.xdmf_text = writer->XdmfText();
    r.trajectory_frames = writer->frames();
  }
  if (counter) {
    r.samples = counter->samples();
    r.crossings = counter->crossings();
    r.reinjected = reinjector->reinjected();
    r.reinjection_failures = reinjector->failures();
    r.clogged = counter->clogged();
    r.clogs_broken = counter->clogs_broken();
    r.clog_time_s = counter->clog_time_s();
    r.clog_detected_s = counter->clog_detected_s();
    r.arch = counter->arch();
  }
  if (sampler && !r.interrupted) r.fields = sampler->Result();
  if (order) r.order_samples = order->samples(), r.order_wall_s = order->wall_s();  // ψ6
  if (reinjector) r.reinjection_shifted = reinjector->shifted();
  Classify(scene, r);
  return r;
}

FlowRate RunFlowRate(const RunResult& r) {
  const FlowRateEstimate& f = r.flow;
  FlowRate q;
  q.status = r.status;
  q.q_grains_s = f.rate_per_s;
  q.se_grains_s = f.rate_se_per_s;
  q.ci95_low_grains_s = f.rate_per_s - f.rate_ci95_per_s;
  q.ci95_high_grains_s = f.rate_per_s + f.rate_ci95_per_s;
  q.dof = f.se_dof;
  q.method = f.se_method;
  q.window_start_s = f.warmup_s;
  q.window_end_s = f.window_end_s;
  q.grain_mass_kg = r.mean_grain_mass_kg;
  return q;
}

nlohmann::json ResultsToJson(const Scene& scene, const RunResult& r, const Provenance& provenance) {
  using nlohmann::json;
  json j;
  j["scene"] = scene.name;
  j["kind"] = ToString(scene.kind);
  j["message"] = r.message;
  j["grains"] = r.grains;
  j["steps"] = r.steps;
  j["dt_s"] = r.dt_s;
  j["dt_stable_bound_s"] = r.stable_bound_s;
  j["allow_unsafe_dt"] = r.allow_unsafe_dt;
  j["dt_above_stable_bound"] = r.dt_above_bound;
  j["simulated_s"] = r.simulated_s;
  j["threads"] = r.threads;
  // status, Q, σ_Q, its method and dof, the 95 % interval, the window: the schema's block.
  AddFlowRateJson(RunFlowRate(r), &j);
  const bool steady = r.status == ResultStatus::kSteady;
  const double to_g_s = r.mean_grain_mass_kg / kGram_kg;
  const auto pair = [&](double half, double scale) {
    return steady ? json::array({(r.flow.rate_per_s - half) * scale, (r.flow.rate_per_s + half) * scale}) : json(nullptr);
  };
  j["Q_naive_se_grains_per_s"] = steady ? json(r.flow.naive_se_per_s) : json(nullptr);
  // Whether σ_Q came from the blocking plateau or the blocking-curve fit (flow_stats.hpp), the
  // fit's correlation time and the 68 % Student-t interval.
  j["sigma_Q_plateau"] = steady ? json(r.flow.se_plateau) : json(nullptr);
  j["correlation_time_s"] = steady ? json(r.flow.correlation_time_s) : json(nullptr);
  j["Q_ci68_grains_per_s"] = pair(r.flow.rate_ci68_per_s, 1.0);
  j["Q_ci68_g_per_s"] = pair(r.flow.rate_ci68_per_s, to_g_s);
  j["warmup_s"] = steady ? json(r.flow.warmup_s) : json(nullptr);
  j["steady_bins"] = r.flow.bins_used;
  j["bin_s"] = scene.time.sample_interval_s;
  j["blocking_level"] = r.flow.blocking_level;
  j["net_crossings"] = r.flow.net_crossings;
  j["drift_z"] = r.flow.drift_z;
  j["clogged"] = r.clogged;
  j["clogs_broken"] = r.clogs_broken;
  if (r.clogged) {
    j["clog_time_s"] = r.clog_time_s;
    j["clog_detected_s"] = r.clog_detected_s;
    json arch;
    arch["found"] = r.arch.found;
    arch["ids"] = r.arch.ids;
    std::vector<double> x_mm, y_mm;
    for (double x : r.arch.x_m) x_mm.push_back(MToMm(x));
    for (double y : r.arch.y_m) y_mm.push_back(MToMm(y));
    arch["x_mm"] = x_mm;
    arch["y_mm"] = y_mm;
    arch["span_mm"] = MToMm(r.arch.span_m);
    arch["height_above_outlet_mm"] = MToMm(r.arch.height_m);
    j["arch"] = arch;
  }
  j["kinetic_energy_J"] = r.kinetic_energy_J;
  j["mean_kinetic_energy_J"] = r.mean_kinetic_energy_J;
  j["max_overlap_m"] = r.max_overlap_m;
  j["max_overlap_d"] = r.max_overlap_d;
  j["contacts_per_grain"] = r.contacts_per_grain;
  j["wall_s"] = r.wall_s;
  j["particle_steps_per_s"] = r.particle_steps_per_s;
  j["reinjected"] = r.reinjected;
  j["reinjection_failures"] = r.reinjection_failures;
  j["mean_grain_mass_kg"] = r.mean_grain_mass_kg;
  if (scene.kind == SceneKind::kHopper) {
    json f;
    f["grains"] = r.fill.grains;
    f["settled"] = r.fill.settled;
    f["settle_time_s"] = r.fill.settle_time_s;
    f["settle_steps"] = r.fill.settle_steps;
    f["rms_speed_m_s"] = r.fill.rms_speed_m_s;
    f["max_overlap_m"] = r.fill.max_overlap_m;
    f["max_overlap_d"] = r.fill.max_overlap_d;
    f["pile_height_mm"] = MToMm(r.fill.pile_height_m);
    f["wall_s"] = r.fill.wall_s;
    // --- poured filling and ψ6 (filling.hpp, observers.hpp)
    f["method"] = ToString(r.fill.method);
    f["pour_batches"] = r.fill.pour_batches;
    f["pour_time_s"] = r.fill.pour_time_s;
    j["reinject_mode"] = ToString(scene.reinject.mode);
    j["reinjection_shifted"] = r.reinjection_shifted;
    AddOrderJson(scene, r.order_samples, steady ? r.flow.warmup_s : scene.time.warmup_min_s, r.order_wall_s, &j);
    // --- end
    j["fill"] = f;
    json g;
    g["outlet_mm"] = MToMm(scene.geometry.outlet_m);
    g["baffle_length_mm"] = MToMm(scene.geometry.baffle_length_m);
    g["width_mm"] = MToMm(scene.geometry.width_m);
    g["height_mm"] = MToMm(scene.geometry.height_m);
    g["baffle_height_mm"] = MToMm(scene.geometry.baffle_height_m);
    g["fill_height_mm"] = MToMm(scene.geometry.fill_height_m);
    g["gravity_m_s2"] = scene.gravity_m_s2;
    g["diameter_mm"] = MToMm(scene.grains.diameter_m);
    j["geometry"] = g;
  }
  if (r.fields.enabled) j["fields"] = FieldsToJson(scene, r.fields);
  j["provenance"] = ToJson(provenance);
  return j;
}

void WriteResultsJson(const std::string& path, const Scene& scene, const RunResult& r, const Provenance& provenance, bool force) {
  WriteJsonAtomic(path, ResultsToJson(scene, r, provenance), force);
}

void WriteResultsH5(const std::string& path, const Scene& scene, const RunResult& r, const Provenance& provenance, bool force) {
  AtomicOutput out(path, force);
  {
    H5File f = H5File::Create(out.temp_path());
    const hid_t id = f.id();
    WriteProvenance(id, provenance);
    H5EnsureGroup(id, "/results");
    WriteFlowRateH5(id, "/results", RunFlowRate(r));  // status, Q, σ_Q, interval, window (docs/formats.md)
    H5SetAttribute(id, "/results", "message", r.message);
    const bool steady = r.status == ResultStatus::kSteady;
    const double nan = std::nan("");
    const auto scalar = [&](const std::string& name, double v, const std::string& unit) {
      H5WriteDoubles(id, "/results/" + name, {v}, {1}, unit);
    };
    const auto pair = [&](const std::string& name, double half, double scale, const std::string& unit) {
      const std::vector<double> v = {steady ? (r.flow.rate_per_s - half) * scale : nan, steady ? (r.flow.rate_per_s + half) * scale : nan};
      H5WriteDoubles(id, "/results/" + name, v, {2}, unit);
    };
    const double to_g_s = r.mean_grain_mass_kg / kGram_kg;
    scalar("correlation_time_s", steady ? r.flow.correlation_time_s : nan, "s");
    pair("Q_ci68_grains_per_s", r.flow.rate_ci68_per_s, 1.0, "1/s");
    pair("Q_ci68_g_per_s", r.flow.rate_ci68_per_s, to_g_s, "g/s");
    // 1 = σ_Q from the blocking plateau, 0 = from the blocking-curve fit, -1 = no Q (not steady).
    H5WriteInts(id, "/results/sigma_Q_plateau", {steady ? (r.flow.se_plateau ? 1 : 0) : -1}, {1}, "1");
    scalar("warmup_s", steady ? r.flow.warmup_s : nan, "s");
    scalar("clog_time_s", r.clogged ? r.clog_time_s : nan, "s");
    scalar("kinetic_energy_J", r.kinetic_energy_J, "J");
    scalar("mean_kinetic_energy_J", r.mean_kinetic_energy_J, "J");
    scalar("max_overlap_m", r.max_overlap_m, "m");
    scalar("contacts_per_grain", r.contacts_per_grain, "1");
    scalar("wall_s", r.wall_s, "s");
    scalar("particle_steps_per_s", r.particle_steps_per_s, "1/s");
    scalar("dt_s", r.dt_s, "s");
    scalar("dt_stable_bound_s", r.stable_bound_s, "s");
    // 1 = run with --allow-unsafe-dt; dt_above_stable_bound: 1 = dt exceeded the engine's bound.
    H5WriteInts(id, "/results/allow_unsafe_dt", {r.allow_unsafe_dt ? 1 : 0}, {1}, "1");
    H5WriteInts(id, "/results/dt_above_stable_bound", {r.dt_above_bound ? 1 : 0}, {1}, "1");
    scalar("simulated_s", r.simulated_s, "s");
    scalar("fill_max_overlap_m", r.fill.max_overlap_m, "m");
    H5WriteInts(id, "/results/grains", {r.grains}, {1});
    H5WriteInts(id, "/results/steps", {r.steps}, {1});
    H5WriteInts(id, "/results/reinjected", {r.reinjected}, {1});
    H5WriteInts(id, "/results/clogs_broken", {r.clogs_broken}, {1});
    const std::size_t n = r.samples.size();
    std::vector<double> t(n), c(n), ke(n), ov(n);
    for (std::size_t i = 0; i < n; ++i) t[i] = r.samples[i].time_s, c[i] = r.samples[i].cumulative,
                                        ke[i] = r.samples[i].kinetic_energy_J, ov[i] = r.samples[i].max_overlap_m;
    H5WriteDoubles(id, "/series/time_s", t, {n}, "s");
    H5WriteDoubles(id, "/series/cumulative_crossings", c, {n}, "1");
    H5WriteDoubles(id, "/series/kinetic_energy_J", ke, {n}, "J");
    H5WriteDoubles(id, "/series/max_overlap_m", ov, {n}, "m");
    std::vector<double> ct;
    std::vector<std::int64_t> cs;
    for (const Crossing& x : r.crossings) ct.push_back(x.time_s), cs.push_back(x.sign);
    H5WriteDoubles(id, "/crossings/time_s", ct, {ct.size()}, "s");
    H5WriteInts(id, "/crossings/sign", cs, {cs.size()});
    const Particles& p = r.final_particles;
    const std::size_t m = p.size();
    std::vector<double> xy(2 * m), v(2 * m), rad(m);
    std::vector<std::int64_t> ids(m);
    for (std::size_t i = 0; i < m; ++i) {
      xy[2 * i] = p.x_m[i], xy[2 * i + 1] = p.y_m[i];
      v[2 * i] = p.vx_m_s[i], v[2 * i + 1] = p.vy_m_s[i];
      rad[i] = p.radius_m[i], ids[i] = p.id[i];
    }
    H5WriteDoubles(id, "/final/position_m", xy, {m, 2}, "m");
    H5WriteDoubles(id, "/final/velocity_m_s", v, {m, 2}, "m/s");
    H5WriteDoubles(id, "/final/radius_m", rad, {m}, "m");
    H5WriteInts(id, "/final/id", ids, {m});
    WriteFieldsH5(id, r.fields);
    WriteOrderH5(id, r.order_samples, steady ? r.flow.warmup_s : scene.time.warmup_min_s);  // ψ6 (observers.hpp)
    f.Close();
  }
  out.Commit();
}

std::string SigmaQNote(const FlowRateEstimate& q) {
  if (q.status != FlowStatus::kSteady || q.se_plateau) return "";
  return fmt::format(
      "the blocking error of Q reached no plateau (Q fluctuates slowly): σ_Q = {:.3g} grains/s is an estimate from "
      "a blocking-curve fit, correlation time τ = {:.3g} s, ν = {:.3g} degrees of freedom (95 % interval "
      "±{:.3g} grains/s); a longer run or pooled independent runs give a firmer error",
      q.rate_se_per_s, q.correlation_time_s, q.se_dof, q.rate_ci95_per_s);
}

void WriteSeriesCsv(const std::string& path, const RunResult& r, const Provenance& provenance, bool force) {
  CsvTable t;
  t.comments = ToCsvComments(provenance);
  t.comments.push_back("time series of the flow phase: net outlet crossings since the outlet opened");
  t.columns = {"time_s", "cumulative_crossings", "kinetic_energy_J", "max_overlap_m"};
  for (const TimeSample& s : r.samples)
    t.rows.push_back({CsvNumber(s.time_s), CsvNumber(s.cumulative), CsvNumber(s.kinetic_energy_J), CsvNumber(s.max_overlap_m)});
  WriteCsvAtomic(path, t, force);
}

}  // namespace hopper::sim
