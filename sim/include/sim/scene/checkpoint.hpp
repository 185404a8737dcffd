// Checkpoints of a hopper run (docs/scene.md "Checkpoints, interruption and resume"): the full
// state of the flow phase in one HDF5 file, written atomically (temporary name + rename), from
// which `hopper sim SCENE --out DIR --resume` continues bit-identically for the same thread count.
//
// What is saved (all doubles bit-exact, SI units):
//   /checkpoint   attributes format (1), scene_sha256 (SHA-256 of the scene text), scene_path;
//                 datasets step, total_steps, threads, trajectory_frames (int), time_s, dt_s,
//                 wall_s (flow-phase wall time so far)
//   /fill         the fill report of the original filling (the filling is not repeated)
//   /walls        (n, 4) x0, y0, x1, y1 m of the open hopper
//   /solver       step, counters, last maxima, the grains in the solver's current order (position,
//                 velocity, spin, force and torque of the last evaluation, radius, mass, inverse
//                 mass, inertia, id), the Verlet list of the last rebuild with the tangential
//                 springs keyed by position in it (pair keys: grain i by index, partner pair_j),
//                 the wall candidates with their springs, the reference positions of the last
//                 rebuild, the plate-friction anchors, the re-injected flags (SolverState)
//   /flow_counter the crossings, the time series, the near-line history, clog state and arch
//   /reinjector   the random generator state (text of std::mt19937_64), the free-fall times, counters
//   /fields       (when [fields] is on) the three cg accumulators, the per-snapshot band flux, counters
// plus the provenance root attributes of every hopperflow HDF5 file.
//
//   CheckpointInfo info = ...;                                 // RunScene fills it
//   WriteCheckpoint("out/checkpoint.h5", provenance, info, solver, &counter, &reinjector, nullptr);
//   CheckpointInfo back = ReadCheckpointInfo("out/checkpoint.h5");      // InputError if not one
//   SolverState state = ReadSolverState("out/checkpoint.h5");
//   RestoreObservers("out/checkpoint.h5", &counter, &reinjector, nullptr);
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/provenance.hpp"
#include "sim/scene/fields.hpp"
#include "sim/scene/filling.hpp"
#include "sim/scene/h5md_writer.hpp"
#include "sim/scene/observers.hpp"
#include "sim/solver.hpp"

namespace hopper::sim {

inline constexpr std::int64_t kCheckpointFormat = 1;

struct CheckpointInfo {
  std::string scene_sha256;    // Sha256Hex of the scene text
  std::string scene_path;
  std::int64_t step = 0;       // flow-phase steps done
  std::int64_t total_steps = 0;
  int threads = 0;
  double time_s = 0, dt_s = 0;
  double wall_s = 0;           // flow-phase wall time of the run so far (all segments)
  std::int64_t trajectory_frames = 0;  // trajectory frames written up to `step`
  FillReport fill;
  std::vector<Wall> walls;
};

// The observers whose state a checkpoint holds; a null one is not used by the run.
struct CheckpointObservers {
  FlowCounter* counter = nullptr;    // null for a grains scene (not checkpointed by RunScene)
  Reinjector* reinjector = nullptr;  // likewise
  FieldSampler* sampler = nullptr;   // [fields] off
  OrderSampler* order = nullptr;     // [order] interval_s = 0
};

// Writes the checkpoint atomically (replacing an older one).
void WriteCheckpoint(const std::string& path, const Provenance& provenance, const CheckpointInfo& info,
                     const Solver& solver, const CheckpointObservers& observers);
// InputError naming the file when it is not a hopperflow checkpoint of this format.
CheckpointInfo ReadCheckpointInfo(const std::string& path);
SolverState ReadSolverState(const std::string& path);
// Restores the observers' state; InputError when the file holds the state of an observer the
// run does not use or the other way round ([fields], [order]), or the grids differ.
void RestoreObservers(const std::string& path, const CheckpointObservers& observers);

// Copies the frames of an H5MD trajectory (H5mdWriter layout, with spins) whose step is at most
// `up_to_step` into `writer`; returns the number copied. InputError if the file cannot be read.
std::int64_t CopyTrajectoryFrames(const std::string& from, std::int64_t up_to_step, H5mdWriter* writer);

}  // namespace hopper::sim
