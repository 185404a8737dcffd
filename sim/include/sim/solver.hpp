// The 2D DEM engine: grains (Particles), static walls (Wall), Hertz–Mindlin contacts with
// Cundall–Strack history, optional plate friction, velocity-Verlet integration in double precision,
// cell-list + Verlet-list neighbour search, OpenMP threads (`threads` per solver), and observers.
//
// Integration (velocity Verlet, one step of dt):
//   v ← v + ½ dt (F/m + g);  ω ← ω + ½ dt T/I;  x ← x + dt v
//   F, T ← contact forces at the new positions (and half-step velocities, as LIGGGHTS does)
//   v ← v + ½ dt (F/m + g);  ω ← ω + ½ dt T/I
// Gravity g = (gravity_x, gravity_y) acts as a body acceleration (the in-plane component for the
// inclined hopper). Neighbour search: a half Verlet list of pairs closer than r_i + r_j + skin,
// built from a cell list, rebuilt when a grain has moved more than skin/2 since the last build;
// at each rebuild grains are sorted by cell for cache locality. Tangential springs are keyed by
// the grain ids (min id, max id), so they survive rebuilds and sorting, and are zeroed when a
// contact opens. Forces use Newton's third law, summed per grain in an order fixed by blocks of
// 256 grains (not by threads): results are bit-identical for the same inputs on any number of
// threads. Steps(n) runs n steps in one OpenMP parallel region, the phases
// separated by a spinning barrier that yields the core after a few microseconds.
//
// "Model only what a scene needs": the contact model (registry keyword), friction on/off, plate
// friction on/off, monodisperse/polydisperse and contact recording are chosen once per run and
// select a template instantiation of the force loop (std::visit), so unused features cost nothing.
//
// Safety: Step()/Run() return a StepStatus (not an exception) naming the step and the grain for
// non-finite values, an overlap beyond `max_overlap_fraction` of the smaller radius, and a grain
// leaving `domain`. The constructor throws InputError for invalid options and for dt above the
// stable bound (StableTimeStep_s) unless `allow_large_time_step` is set; the message gives the bound.
//
// Usage:
//   hopper::sim::World world;
//   world.particles.Add(0.05, 0.10, 1e-3, 7800.0);
//   world.walls.push_back({0.0, 0.0, 0.1, 0.0});
//   hopper::sim::SolverOptions opt;
//   opt.time_step_s = 1e-6; opt.gravity_y_m_s2 = -2.536; opt.threads = 2;
//   opt.domain = {-0.01, 0.11, -0.1, 0.5};
//   hopper::sim::Solver solver(std::move(world), opt);
//   solver.AddObserver(&my_observer);                  // OnStart / AfterStep / OnFinish
//   hopper::sim::StepStatus s = solver.Run(100000);    // or solver.Step() in a loop
//   if (!s.ok()) { /* s.message names step and grain; exit 3 */ }
//   // in an observer's AfterStep: solver.MoveGrain(i, x, y, vx, vy) re-injects grain i.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "sim/contact/hertz_mindlin_kernel.hpp"
#include "sim/contact/model_registry.hpp"
#include "sim/material.hpp"
#include "sim/particles.hpp"
#include "sim/wall.hpp"

namespace hopper::sim {

class Solver;

// Lifecycle hooks (observers by composition, not subclasses of the solver). Observers are owned by the caller and registered on the solver;
// they run in registration order. They may read everything and may call MoveGrain / RequestStop.
class Observer {
 public:
  virtual ~Observer() = default;
  virtual void OnStart(Solver& solver) {}
  virtual void AfterStep(Solver& solver) {}
  virtual void OnFinish(Solver& solver) {}
};

// Axis-aligned box that grains must stay in (m).
struct Box {
  double x_min_m = -1e300, x_max_m = 1e300;
  double y_min_m = -1e300, y_max_m = 1e300;
};

// Plate friction (off by default): each grain is pressed on the lower plate with m g_n
// (g_n = g cos(inclination)); an effective coefficient μ_p opposes its in-plane velocity, with a
// stiff critically damped anchor spring of angular frequency ω_p = 2π / (spring_period_steps dt)
// as regularisation near v = 0 (see PlateFrictionAccel). It acts on translation only, not on the
// in-plane spin (drilling friction of a point contact is neglected).
struct PlateFriction {
  bool enabled = false;
  double mu_p = 0.0;                    // effective plate friction coefficient
  double normal_accel_m_s2 = 0.0;       // g cos(inclination), e.g. 9.8 cos 15° = 9.466
  double spring_period_steps = 50.0;    // anchor-spring period in time steps (≥ 10 for stability)
};

// How pass A of the force evaluation (the pair kernel) runs: one pair at a time in a loop the
// compiler vectorises, or in explicit SIMD batches of 8 pairs (sim/src/pair_forces.hpp). Both
// evaluate the one definition of the contact law and agree to rounding; kAuto takes the SIMD
// batches when the engine is built for AVX-512, else the loop.
enum class PairPass { kAuto, kScalar, kSimd };

struct SolverOptions {
  double time_step_s = 1e-6;
  double gravity_x_m_s2 = 0.0, gravity_y_m_s2 = 0.0;
  std::string contact_model = "hertz_mindlin";  // registry keyword (model_registry.hpp)
  Material grain_material;                      // grains (E, ν)
  Material wall_material;                       // walls and baffles (E, ν)
  double restitution = 0.9;                     // grain–grain e
  double friction = 0.5;                        // grain–grain μ
  double wall_restitution = 0.9;                // grain–wall e
  double wall_friction = 0.5;                   // grain–wall and grain–baffle μ_w
  // How β follows from e (material.hpp): "hertz_exact" (default, rebounds with e) or
  // "linear_spring" (the LIGGGHTS formula, docs/model.md).
  RestitutionMapping restitution_mapping = RestitutionMapping::kHertzExact;
  PlateFriction plate;
  double skin_m = 0.0;                 // Verlet skin; 0 → 0.2 × the largest radius
  int threads = 1;                     // OpenMP threads of this solver (≥ 1)
  Box domain;                          // a grain outside it stops the run (status kEscaped)
  double max_overlap_fraction = 0.1;   // overlap / smaller radius above which the run stops
  double impact_speed_m_s = 1.0;       // expected impact speed for the time-step rule
  bool allow_large_time_step = false;  // accept dt above StableTimeStep_s (warns instead)
  bool sort_grains = true;             // sort grains by cell at each rebuild (cache locality)
  PairPass pair_pass = PairPass::kAuto;  // tests compare the two passes

  // Checks every field; on failure writes "key = value violates rule" to *why.
  bool Validate(std::string* why) const;
};

struct World {
  Particles particles;
  std::vector<Wall> walls;
};

enum class StepCode { kOk, kNonFinite, kExcessiveOverlap, kEscaped, kStopped };
const char* ToString(StepCode code);

struct StepStatus {
  StepCode code = StepCode::kOk;
  std::int64_t step = 0;        // step at which it happened
  std::uint32_t grain_id = 0;   // the grain concerned (kNonFinite, kExcessiveOverlap, kEscaped)
  double value = 0.0;           // overlap fraction, or offending coordinate
  std::string message;          // full sentence naming step, grain and value
  bool ok() const { return code == StepCode::kOk; }
};

// One contact of the last recorded force evaluation (for contact-stress coarse-graining).
// Force is the force ON grain i (index), acting at the contact point; grain j feels the opposite.
struct ContactRecord {
  std::uint32_t i = 0;          // index of grain i at the time of recording
  std::int32_t j = -1;          // index of grain j, or −1 − wall_index for a wall contact
  double x_m = 0.0, y_m = 0.0;  // contact point
  double fx_N = 0.0, fy_N = 0.0;
  double nx = 0.0, ny = 0.0;    // unit normal, from j (or the wall) towards i
  double overlap_m = 0.0;
  bool is_wall() const { return j < 0; }
  int wall_index() const { return -1 - j; }
};

// The dynamic state of a solver between steps, for checkpoints of long runs
// (sim/scene/checkpoint.hpp). A solver built with the same options and walls from
// `particles`, given this state by LoadState, continues bit-identically (on any thread count):
// the neighbour list of the last rebuild is carried as it is (not rebuilt), so the pairs,
// their order and the summation order are those of the uninterrupted run.
struct SolverState {
  std::int64_t step = 0, rebuild_count = 0, contacts_step = -1;
  double max_overlap_m = 0.0, max_overlap_fraction = 0.0;
  bool need_rebuild = true, record_next = false;
  Particles particles;  // in the solver's current order, with the forces of the last evaluation
  // Half Verlet list of the last rebuild (CSR by grain index) with the tangential springs, and
  // the wall candidates with theirs; positions at that rebuild; plate anchors; re-injected flags.
  std::vector<std::uint32_t> pair_start, pair_j, wall_start, wall_index;
  std::vector<double> pair_spring, wall_spring;
  std::vector<double> x_ref, y_ref, anchor_x, anchor_y;
  std::vector<std::uint8_t> moved;
};

class Solver {
 public:
  // Validates options (InputError naming the key on failure, and for dt above the stable bound).
  Solver(World world, SolverOptions options);
  ~Solver();
  Solver(const Solver&) = delete;
  Solver& operator=(const Solver&) = delete;

  void AddObserver(Observer* observer);

  // Advances one step (runs Start() first if needed); then the AfterStep observers.
  StepStatus Step();
  // Up to n steps as by Step(), stopping at the first non-ok status, which it returns. With
  // several threads all n steps run in one parallel region (observers on the calling thread
  // between steps), which saves the fork and join of a region per step.
  StepStatus Steps(std::int64_t n_steps);
  // Start() if needed, up to n steps (stopping at the first non-ok status), then Finish().
  // OnStart and OnFinish fire once per solver: a later Run() keeps stepping (AfterStep still
  // fires) without firing them again, so chunked runs should call Step() and Finish() themselves.
  StepStatus Run(std::int64_t n_steps);
  // Start(): first neighbour list and forces, then OnStart observers. Finish(): OnFinish observers.
  // Each acts once; further calls do nothing.
  void Start();
  void Finish();
  // An observer asks to stop: the current step completes and returns kStopped with this reason;
  // the request is then cleared (stepping again continues the run).
  void RequestStop(const std::string& reason);

  // Checkpoints: the state after the last completed step (call between Steps() calls, after
  // Start()), and its restoration into a solver built from state.particles with the same options
  // and walls. LoadState marks the solver started: Start() then neither evaluates forces nor fires
  // OnStart again (the observers restore their own state). InputError if the arrays do not fit.
  SolverState SaveState() const;
  void LoadState(SolverState state);

  // Re-injection: places grain `index` at (x, y) with velocity (vx, vy) and zero spin, drops its
  // contact and plate history and forces a neighbour-list rebuild before the next force evaluation.
  // Indices stay valid until the next Step() (rebuilds may sort grains; use particles().id).
  void MoveGrain(std::size_t index, double x_m, double y_m, double vx_m_s, double vy_m_s);

  // Records the contact list during the next force evaluation (i.e. the next Step()).
  void RequestContacts();
  // Contacts of the last evaluation that recorded them; contacts_step() says which step that was.
  const std::vector<ContactRecord>& contacts() const { return contacts_; }
  std::int64_t contacts_step() const { return contacts_step_; }

  const Particles& particles() const { return particles_; }
  const std::vector<Wall>& walls() const { return walls_; }
  const SolverOptions& options() const { return options_; }
  ContactModelKind model() const { return model_; }
  std::int64_t step() const { return step_; }
  double time_s() const { return static_cast<double>(step_) * options_.time_step_s; }
  double stable_time_step_s() const { return stable_dt_s_; }
  std::int64_t rebuild_count() const { return rebuild_count_; }

  // Measurements.
  double KineticEnergy_J() const { return particles_.KineticEnergy_J(); }
  // Largest overlap (m) and overlap/smaller-radius of the last force evaluation (grains and walls).
  double max_overlap_m() const { return max_overlap_m_; }
  double max_overlap_fraction() const { return max_overlap_fraction_; }
  // Number of touching partners (grains + walls) of every grain at the current positions.
  std::vector<int> ContactsPerGrain() const;
  // Index of the grain with this id (linear search; for tests and rare look-ups).
  std::size_t IndexOfId(std::uint32_t id) const;
  // Tangential spring δ_t (m) of the grain pair with these ids (0 if none), for tests. It does not
  // depend on the order of the ids (see solver.cpp).
  double TangentialSpring_m(std::uint32_t id_a, std::uint32_t id_b) const;
  double WallTangentialSpring_m(std::uint32_t id, int wall) const;

 private:
  struct Impl;
  void EnsureNeighbours();
  void Rebuild();
  void PartitionThreads();  // thread chunks, spill ranges and buffers for the current pair list
  // Forces at the current positions; with half_kick, also the second half kick of the step.
  void ComputeForces(bool half_kick);
  // Per-thread parts of a step (thread t of the solver's team, on its chunk of grains).
  void KickDriftChunk(int t);
  void ForcesOnChunk(int t, bool half_kick, bool record);
  void FinishForces(bool record);  // after all threads: maxima and contact records
  bool StepOnThread(int t, bool record);           // thread t's part of a step; false: a grain escaped
  StepStatus EndStep(bool forces_done, bool record);  // serial end of a step: checks and observers
  void Barrier(int t);             // thread t waits for all threads of the team (nothing with one)
  // Calls visit(saved, live) for every member of SolverState with the solver's own copy of it
  // (Self: Solver or const Solver): the one list of what a checkpoint holds, for SaveState and
  // LoadState.
  template <typename Self, typename Visit>
  static void ForEachSavedField(Self& self, SolverState& state, Visit&& visit);

  SolverOptions options_;
  Particles particles_;
  std::vector<Wall> walls_;
  ContactModelKind model_ = ContactModelKind::kHertzMindlin;
  std::vector<Observer*> observers_;
  std::unique_ptr<Impl> impl_;
  std::vector<ContactRecord> contacts_;
  std::int64_t contacts_step_ = -1;
  std::int64_t step_ = 0;
  std::int64_t rebuild_count_ = 0;
  double stable_dt_s_ = 0.0;
  double max_overlap_m_ = 0.0;
  double max_overlap_fraction_ = 0.0;
  bool started_ = false;
  bool finished_ = false;
  bool stop_requested_ = false;
  std::string stop_reason_;
};

}  // namespace hopper::sim
