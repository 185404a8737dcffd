// Running a scene end to end and writing its results.
//
// Hopper scene: fill and settle with the outlet closed (filling.hpp), open the outlet, run
// `duration_s` with FlowCounter + Reinjector (+ TrajectoryRecorder), then estimate Q ± σ_Q over
// the detected steady window (flow_stats.hpp). Status, in order of precedence:
//   "failed"      numerical failure (NaN, overlap blow-up, escape): step_status names step and grain;
//   "interrupted" stopped by a signal (RunOptions::interrupt) or stop_after_s; the state is in the
//                 checkpoint (RunOptions::checkpoint_path) and the run continues with resume_from;
//                 no Q and no fields are reported;
//   "clogged"     the flow stopped (clog_time_s, arch); no Q is reported;
//   "steady"      Q ± σ_Q valid;
//   "not_steady" / "too_short"  the run ended before a steady window could be measured.
// Grains scene: the explicit grains run `duration_s` in free space / against the scene's walls;
// status "completed" (or "failed"); final_particles holds the end state.
//
// Results files (WriteResultsJson / WriteResultsH5) hold Q (grains/s and g/s) with σ_Q and how
// it was obtained (sigma_Q_plateau, Q_se_method "blocking" or "blocking_curve_fit",
// correlation_time_s, Q_se_dof, the Student-t intervals Q_ci68_/Q_ci95_ as [low, high] in grains/s
// and g/s; flow_stats.hpp) in the schema's flow-rate block (core/flow_result.hpp, docs/formats.md),
// N, kinetic energy, max overlap, contacts per grain, warm-up time, wall time, particle-steps per
// second, the fill report, the time series and the provenance; with [fields] also the
// coarse-grained fields, the outlet profile and H_Tr (fields.hpp: /fields, /outlet_fields,
// /outlet_profile, /transition_fields, /transition_height in results.h5, "fields" in JSON).
//
//   hopper::sim::RunOptions opt;  opt.provenance = prov;
//   hopper::sim::RunResult r = hopper::sim::RunScene(scene, opt);
//   hopper::sim::WriteResultsJson("out/results.json", scene, r, /*force=*/false);
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/provenance.hpp"
#include "sim/scene/fields.hpp"
#include "sim/scene/filling.hpp"
#include "sim/scene/flow_stats.hpp"
#include "sim/scene/observers.hpp"
#include "sim/scene/scene.hpp"
#include "sim/solver.hpp"

namespace hopper::sim {

struct RunOptions {
  int threads = 0;                        // 0: the scene's run.threads (0 there: all cores)
  bool allow_large_time_step = false;     // accept dt above the engine's stable bound
  std::optional<double> duration_s;       // overrides time.duration_s
  std::string trajectory_write_path;      // "" = no trajectory, else H5MD written here ...
  std::string trajectory_final_name;      // ... and referred to by this name in the XDMF text
  Provenance provenance;
  // Called every few thousand steps with (simulated time done, total) of the current phase.
  std::function<void(const std::string& phase, double done_s, double total_s)> progress;
  bool skip_settling = false;             // benchmarks only
  // Checkpoints and interruption of a hopper run (checkpoint.hpp). At chunk boundaries of the
  // flow phase a checkpoint is written every checkpoint_interval_s wall seconds, and the run
  // stops (status "interrupted", after writing a checkpoint) when `interrupt` returns a reason
  // or the simulated time reaches stop_after_s.
  std::string checkpoint_path;            // "" = no checkpoints
  double checkpoint_interval_s = 0;       // wall seconds; 0 = only at a stop
  std::string scene_sha256;               // recorded in the checkpoint (Sha256Hex of the scene text)
  std::function<const char*()> interrupt;  // nullptr result = go on; else the reason (e.g. "SIGTERM")
  std::optional<double> stop_after_s;     // testing: stop as if interrupted at the first chunk boundary at or after it
  std::string resume_from;                // checkpoint to continue from instead of filling ("" = fresh run)
  std::string resume_trajectory;          // H5MD frames of the earlier segments, copied first ("" = none)
};

struct RunResult {
  ResultStatus status = ResultStatus::kTooShort;  // its word: ToString (core/flow_result.hpp)
  std::string message;
  StepStatus step_status;
  FillReport fill;
  FlowRateEstimate flow;
  bool clogged = false;
  std::int64_t clogs_broken = 0;         // clogs whose arch broke again (stop_on_clog = false)
  double clog_time_s = 0, clog_detected_s = 0;
  Arch arch;
  std::int64_t grains = 0, steps = 0;
  int threads = 0;                       // OpenMP threads of the solver
  double dt_s = 0, simulated_s = 0;
  double stable_bound_s = 0;             // the engine's stable bound of dt (time.stable_bound_s)
  bool allow_unsafe_dt = false;          // run with --allow-unsafe-dt (a dt above the bound accepted)
  bool dt_above_bound = false;           // dt_s > stable_bound_s (only possible with allow_unsafe_dt)
  double mean_grain_mass_kg = 0;
  double kinetic_energy_J = 0;           // at the end
  double mean_kinetic_energy_J = 0;      // over the steady window (hopper, steady only)
  double max_overlap_m = 0, max_overlap_d = 0;  // over the run
  double contacts_per_grain = 0;         // at the end
  double wall_s = 0;                     // flow phase (after filling)
  double particle_steps_per_s = 0;       // grains × steps / wall_s of the flow phase
  std::int64_t reinjected = 0, reinjection_failures = 0;
  std::vector<TimeSample> samples;
  std::vector<Crossing> crossings;
  Particles final_particles;
  FieldsResult fields;                   // when the scene has [fields] (fields.enabled)
  // Hexagonal order (OrderSampler; empty when order.interval_s = 0) and its measuring time.
  std::vector<OrderSample> order_samples;
  double order_wall_s = 0;
  std::int64_t reinjection_shifted = 0;  // periodic re-entries placed below an occupied spot
  std::string xdmf_text;                 // when a trajectory was written
  std::int64_t trajectory_frames = 0;
  bool interrupted = false;              // stopped by `interrupt` or stop_after_s (status "interrupted")
  std::string stopped_by;                // the reason
  std::int64_t checkpoints = 0;          // checkpoints written by this process
  double checkpoint_write_s = 0;         // wall time of writing the last one
};

// InputError naming time.step_s when dt exceeds the engine's stable bound and it is not allowed.
void CheckTimeStep(const Scene& scene, bool allow_large_time_step);

// Memory of a run before any allocation: N grains (fill.grains, or from the fill height and
// packing fraction) times kRunBytesPerGrain (measured peak resident memory of hopper sim per
// grain, about 2x the 176 B measured, docs/reliability.md) plus the time series and crossings of `duration_s`, and
// kRunBaseBytes for the program itself.
inline constexpr double kRunBytesPerGrain = 400.0;
inline constexpr double kRunBaseBytes = 96e6;
double EstimateRunMemoryBytes(const Scene& scene, double duration_s);
// Memory a run may use: MemAvailable of /proc/meminfo (else the available physical pages of
// sysconf), lowered to the cgroup's memory.max when that is smaller; 0 when unknown.
double AvailableMemoryBytes();
// InputError naming the key that sets N when the estimate exceeds the available memory.
void CheckMemory(const Scene& scene, double duration_s);
RunResult RunScene(const Scene& scene, const RunOptions& options);

// The run's flow-rate block (core/flow_result.hpp): status, Q, σ_Q, dof, method, 95 % interval, window.
FlowRate RunFlowRate(const RunResult& r);
nlohmann::json ResultsToJson(const Scene& scene, const RunResult& r, const Provenance& provenance);
void WriteResultsJson(const std::string& path, const Scene& scene, const RunResult& r, const Provenance& provenance, bool force);
void WriteResultsH5(const std::string& path, const Scene& scene, const RunResult& r, const Provenance& provenance, bool force);
// One line for the user when σ_Q comes from the blocking-curve fit (no plateau): that it is an
// estimate, with tau, nu and the 95 % half-width; "" when Q is not steady or the plateau was reached.
std::string SigmaQNote(const FlowRateEstimate& q);
// The time series (time, cumulative count, kinetic energy, max overlap) as CSV.
void WriteSeriesCsv(const std::string& path, const RunResult& r, const Provenance& provenance, bool force);

}  // namespace hopper::sim
