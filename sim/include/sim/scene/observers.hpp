// The observers that make a DEM run a hopper experiment (hooks by composition: each is registered on the solver).
// Each is a separate unit registered on the solver (sim/solver.hpp) in this order:
//
//   FlowCounter  — counts crossings of the outlet line y = H_b (down +1, up −1), every
//                  `check_every` steps; a move of more than one diameter between two checks is a
//                  re-injection, not a crossing. Samples the cumulative count, the kinetic energy
//                  and the largest overlap every sample interval. Detects clogging: no downward
//                  crossing for `no_flow_s` while grains remain above the outlet -> clogged, with
//                  the time the flow stopped and the arch (FindArch), and stops the run if asked.
//   Reinjector   — every `interval_s`, grains below the re-injection line y_r re-enter.
//                  mode "periodic" (the source study's procedure): at the top of the box with
//                  their x and velocity, y -> y + (H − r − y_r) (a grain just below the line
//                  re-enters just below the top H; spin set to 0). If that spot overlaps grains
//                  (a grain that left in contact with one re-entered before it: the engine has no
//                  contact across the periodic boundary), it goes just below them in its column
//                  (same x and velocity; counted in shifted()), down the column as far as needed
//                  (not below the outlet line); only if the column is full it stays where it is
//                  (falling below the outlet) and is tried again at the next pass: a deferral,
//                  counted in failures(). (A limit of 5 d left grains of the dense re-entering jet
//                  of dt_study.toml deferred until they fell out of the domain.)
//                  mode "pile_surface": moved to the top of the PILE at a random x (seeded): y = the lowest height at which a disc of
//                  radius r at x overlaps no pile grain (the pile = all grains but re-injected
//                  ones still in free fall: vx = 0, vy = −v0 − g* t) plus a gap of 0.05 d, with velocity
//                  (0, −speed_m_s) and zero spin. If a falling grain is in the way, the grain goes
//                  on top of it when that is at most 1 d higher. The spot must overlap no grain
//                  (falling ones included) and lie below H − r, else another x is drawn (at most
//                  20 tries; then the grain waits below the outlet for the next pass, counted in
//                  failures()). The grain keeps its id, so N is conserved. It falls its gap (plus
//                  at most 1 d on a grain in the air) and what the surface under it sinks or
//                  opens meanwhile, so it reaches the pile with a kinetic energy of at most
//                  ½ m speed² + m g* h, h = 5 d (measured drops ≤ 3.6 d in the dilute surface of
//                  dt_study.toml; docs/scene.md). The old rule (top of everything in the column,
//                  falling grains included) stacked each grain on the previous ones still in the
//                  air: at high Q a rain up to the top of the box, grains arriving at ~0.4 m/s and
//                  hundreds of deferrals per second.
//   OrderSampler — the hexagonal order of the pile (MeasureHexOrder below) at opening and then
//                  every order.interval_s; off (not registered) when order.interval_s = 0.
//   TrajectoryRecorder — writes a H5MD frame (H5mdWriter) every trajectory interval, rows by id,
//                  with positions, velocities and spins (a frame can restart a run: grains_file).
//
//   hopper::sim::FlowCounter counter(scene, dt);  hopper::sim::Reinjector re(scene, dt);
//   solver.AddObserver(&counter);  solver.AddObserver(&re);  solver.Run(steps);
//   counter.crossings();  counter.clogged();  re.reinjected();
#pragma once

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/h5.hpp"
#include "sim/scene/flow_stats.hpp"
#include "sim/scene/h5md_writer.hpp"
#include "sim/scene/scene.hpp"
#include "sim/solver.hpp"

namespace hopper::sim {

class CheckpointAccess;

// The arch that blocks a clogged outlet: the shortest chain of touching grains (gap below
// 1 % of d) from a grain touching the left baffle to one touching the right baffle, among the
// grains within 3 outlet widths above the outlet.
struct Arch {
  bool found = false;
  std::vector<std::uint32_t> ids;
  std::vector<double> x_m, y_m;
  double span_m = 0;    // horizontal distance between the two end grains' centres
  double height_m = 0;  // highest centre of the chain above the outlet line
};
Arch FindArch(const Scene& scene, const Particles& p);

struct TimeSample {
  double time_s = 0;
  double cumulative = 0;      // net crossings so far
  double kinetic_energy_J = 0;
  double max_overlap_m = 0;   // of the last force evaluation
};

class FlowCounter : public Observer {
 public:
  friend class CheckpointAccess;  // saves and restores the state (checkpoint.cpp)
  FlowCounter(const Scene& scene, double dt_s);
  void OnStart(Solver& solver) override;
  void AfterStep(Solver& solver) override;

  const std::vector<Crossing>& crossings() const { return crossings_; }
  const std::vector<TimeSample>& samples() const { return samples_; }
  bool clogged() const { return clogged_; }
  double clog_time_s() const { return clog_time_s_; }          // when the last grain passed
  double clog_detected_s() const { return clog_detected_s_; }  // when the no-flow time was reached
  const Arch& arch() const { return arch_; }
  // Clogs whose arch broke again (flow resumed after no_flow_s without a crossing; only with
  // clogging.stop_on_clog = false): clogged() is then false, clog_time_s() that of the last one.
  std::int64_t clogs_broken() const { return clogs_broken_; }
  double max_overlap_m() const { return max_overlap_m_; }      // over every check of the run

 private:
  void Sample(Solver& solver);
  Scene scene_;
  std::int64_t check_every_, sample_every_;
  // y at the last check, by id, of the grains then within one diameter of the outlet line (NaN for
  // the others), and their ids. A crossing counts only when |Δy| < d, so both ends lie within d of
  // the line: grains farther away need no history, and a check reads y sequentially.
  std::vector<double> previous_y_;
  std::vector<std::uint32_t> near_ids_, next_near_ids_;
  std::vector<double> next_near_y_;
  std::vector<Crossing> crossings_;
  std::vector<TimeSample> samples_;
  double start_time_s_ = 0, last_down_s_ = 0;
  bool clogged_ = false;
  double clog_time_s_ = 0, clog_detected_s_ = 0;
  std::int64_t clogs_broken_ = 0;
  double max_overlap_m_ = 0;
  double net_ = 0;
  Arch arch_;
};

// Hexagonal bond order of 2D discs. For grain j with neighbours k (centre distance below
// neighbour_factor (r_j + r_k)), ψ6(j) = (1/n) Σ_k exp(6 i θ_jk), θ_jk the angle of the bond
// j→k to the x axis: |ψ6| = 1 when all bonds are at multiples of 60° (hexagonal), 0 on a square
// lattice (bonds at 90°: 1 − 1 + 1 − 1), ~1/√n for random bond angles. Grains with fewer than 2
// neighbours have no |ψ6| (NaN).
std::vector<double> Psi6Magnitudes(const Particles& p, double neighbour_factor);

struct HexOrder {
  double ordered_fraction = 0;  // share of the counted grains with |ψ6| > ordered_above
  double mean_psi6 = 0;         // mean |ψ6| of the counted grains
  std::int64_t grains = 0;      // counted grains: y >= y_min and at least 2 neighbours
};
// The counted grains are those with y >= y_min_m (in the hopper: the pile above the outlet line,
// not the jet below it) that have at least 2 neighbours (not the free fliers).
HexOrder MeasureHexOrder(const Particles& p, const OrderParams& rule, double y_min_m);

struct OrderSample {
  double time_s = 0;
  HexOrder order;
};

// Ordered fraction at opening and its mean over the steady window t >= from_s with a standard
// error from 10 block means (samples are correlated; needs at least 10 samples, else se = NaN).
struct OrderSummary {
  double at_opening = 0;
  double steady_mean = 0, steady_se = 0;
  std::int64_t steady_samples = 0;
};
OrderSummary SummariseOrder(const std::vector<OrderSample>& samples, double from_s);

// The ψ6 outputs of a run. JSON: {"ordered_fraction_at_opening", "order": {rule, at opening,
// steady mean ± se from steady_from_s, samples, wall_s}}; HDF5: /order/time_s, /order/ordered_fraction,
// /order/mean_psi6, /order/grains (time series) and scalars under /results.
void AddOrderJson(const Scene& scene, const std::vector<OrderSample>& samples, double steady_from_s, double wall_s,
                  nlohmann::json* j);
void WriteOrderH5(hid_t file, const std::vector<OrderSample>& samples, double steady_from_s);

class OrderSampler : public Observer {
 public:
  friend class CheckpointAccess;  // saves and restores the series (checkpoint.cpp)
  OrderSampler(const Scene& scene, double dt_s);
  void OnStart(Solver& solver) override;
  void AfterStep(Solver& solver) override;
  const std::vector<OrderSample>& samples() const { return samples_; }
  double wall_s() const { return wall_s_; }  // wall-clock time spent measuring

 private:
  void Sample(Solver& solver);
  OrderParams rule_;
  double y_min_m_;
  std::int64_t every_;
  std::vector<OrderSample> samples_;
  double wall_s_ = 0;
};

class Reinjector : public Observer {
 public:
  friend class CheckpointAccess;  // saves and restores the state (checkpoint.cpp)
  static constexpr double kGap_d = 0.05;  // height of a placed grain above the pile surface, in d
  static constexpr int kAttempts = 20;    // random x tried per grain and pass
  static constexpr int kMaxShifts = 200;  // periodic: grains passed below an occupied spot at most

  Reinjector(const Scene& scene, double dt_s);
  void AfterStep(Solver& solver) override;
  std::int64_t reinjected() const { return reinjected_; }
  // Grains that found no free spot in a pass (each waits for the next pass: a deferral).
  std::int64_t failures() const { return failures_; }
  // Rejected tries (spot overlapping a grain, or above H − r), placed or deferred.
  std::int64_t failed_attempts() const { return failed_attempts_; }
  // Periodic: re-entries placed below their spot because it was occupied.
  std::int64_t shifted() const { return shifted_; }

 private:
  void ReenterPeriodic(Solver& solver);
  // Lowest y at which a disc of radius r centred at x overlaps no pile grain (in_pile_), or no
  // grain at all (pile_only false); grain `skip` is ignored.
  double ColumnTop(const Particles& p, double x, double r, bool pile_only, std::size_t skip) const;
  // Whether a disc of radius r at (x, y) overlaps any grain other than `skip`.
  bool OverlapsAny(const Particles& p, std::size_t skip, double x, double y, double r) const;
  Scene scene_;
  std::int64_t every_;
  std::mt19937_64 rng_;
  std::vector<char> in_pile_;   // by index, for the current pass
  std::vector<double> placed_at_s_;  // by id: time of placement while in free fall, else −1
  std::int64_t reinjected_ = 0, failures_ = 0, failed_attempts_ = 0, shifted_ = 0;
};

class TrajectoryRecorder : public Observer {
 public:
  // Writes a frame at OnStart and then every `interval_s` (rounded to whole steps).
  TrajectoryRecorder(H5mdWriter* writer, double interval_s, double dt_s);
  void OnStart(Solver& solver) override;
  void AfterStep(Solver& solver) override;

 private:
  void Write(Solver& solver);
  H5mdWriter* writer_;
  std::int64_t every_;
  std::vector<double> x_, y_, vx_, vy_, omega_;
};

}  // namespace hopper::sim
