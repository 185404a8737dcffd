// The observers that make a DEM run a hopper experiment (STYLE.md §10: hooks by composition).
// Each is a separate unit registered on the solver (sim/solver.hpp) in this order:
//
//   FlowCounter  — counts crossings of the outlet line y = H_b (down +1, up −1), every
//                  `check_every` steps; a move of more than one diameter between two checks is a
//                  re-injection, not a crossing. Samples the cumulative count, the kinetic energy
//                  and the largest overlap every sample interval. Detects clogging: no downward
//                  crossing for `no_flow_s` while grains remain above the outlet -> clogged, with
//                  the time the flow stopped and the arch (FindArch), and stops the run if asked.
//   Reinjector   — every `interval_s`, grains below the re-injection line are moved to the top
//                  of the PILE at a random x (seeded): y = the lowest height at which a disc of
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
  double max_overlap_m_ = 0;
  double net_ = 0;
  Arch arch_;
};

class Reinjector : public Observer {
 public:
  friend class CheckpointAccess;  // saves and restores the state (checkpoint.cpp)
  static constexpr double kGap_d = 0.05;  // height of a placed grain above the pile surface, in d
  static constexpr int kAttempts = 20;    // random x tried per grain and pass

  Reinjector(const Scene& scene, double dt_s);
  void AfterStep(Solver& solver) override;
  std::int64_t reinjected() const { return reinjected_; }
  // Grains that found no free spot in a pass (each waits for the next pass: a deferral).
  std::int64_t failures() const { return failures_; }
  // Rejected tries (spot overlapping a grain, or above H − r), placed or deferred.
  std::int64_t failed_attempts() const { return failed_attempts_; }

 private:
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
  std::int64_t reinjected_ = 0, failures_ = 0, failed_attempts_ = 0;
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
