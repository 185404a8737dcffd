// Building the hopper: its walls, the solver options of a scene, and the filling of the pile.
//
// Walls (docs/scene.md): side walls x = 0 and x = W from y = reinject line − 10 d to y = H; the
// baffles y = H_b for 0 ≤ x ≤ W_B and W_B + D ≤ x ≤ W. While filling, the outlet is closed: the
// baffles are replaced by ONE floor segment y = H_b, 0 ≤ x ≤ W (the engine asks not to split a
// straight wall into collinear pieces), which is removed (a new solver with the open walls) when
// the pile has settled.
//
// Filling: N grains (fill.grains, or N = φ_fill W (H_p − H_b) / (π d² (1 + s²/3)/4)), diameters
// uniform in d (1 ± s) drawn first (seeded), by one of three methods (fill.method):
//   "pour": batches created at random non-overlapping positions (random sequential
//     addition, at most 100 tries per grain) in the insertion band y ∈ [max(H_p, H − pour_band_d
//     d), H] at area fraction pour_fraction, each grain moving down at pour_speed_m_s, falling
//     under gravity with the real contact law; the next batch is created when every grain top is
//     below the band. A new solver is built for every batch (tangential springs of the falling
//     grains restart at zero: they touch little). Then the pile settles as below, for at least the
//     free-fall time from the band to H_b after the last batch.
//   "deposit" (default): random sequential deposition (geometric): each grain in turn is dropped at a
//     uniform random x in [r, W − r], falls vertically to its first contact (floor H_b or a grain),
//     then rolls down around its support grain (steepest descent) until it rests on two grains
//     (its x between theirs), on a grain and a side wall, or on the floor; rolling past the
//     support's equator it falls again. Placed at a contact distance (r_i + r_j)(1 + 1e-4), so
//     nothing overlaps. Then the pile relaxes under the contact law (settling below, at least 2
//     free-fall times over one d).
//   "lattice": a hexagonal lattice of spacing a = d_max (1 + lattice_gap), rows from y = H_b +
//     a/2, each site shifted by a uniform random jitter of at most jitter·d_max (seeded): no two
//     grains touch initially (gap ≥ (lattice_gap − 2 jitter) d_max > 0); settling for at least
//     twice the free-fall time through all lattice gaps.
// Settling: under gravity with the outlet closed until the rms speed drops below
// settle_speed_m_s (or settle_max_s of settling passes). The largest overlap after settling is
// reported; more than 1 % of d is an error (NumericalError).
//
//   std::vector<hopper::sim::LatticeSite> sites = hopper::sim::LatticeFill(scene);
//   std::vector<hopper::sim::LatticeSite> pile = hopper::sim::DepositFill(scene);
//   hopper::sim::FillReport report;
//   hopper::sim::World world = hopper::sim::FillHopper(scene, options, &report);
#pragma once

#include <cstdint>
#include <vector>

#include "sim/scene/scene.hpp"
#include "sim/solver.hpp"

namespace hopper::sim {

// The walls of the hopper (open: two baffles; closed: one floor across the whole width), and
// with `lid` a lid y = H across the top: while pouring (grains rebounding from the pile must not
// leave the box over a side wall) and during the flow with periodic re-entry (re-entered grains
// land from H − H_p; the study's box was periodic in y, so nothing left it at the top either).
std::vector<Wall> HopperWalls(const Scene& scene, bool outlet_closed, bool lid = false);
// Solver options of a scene (gravity, materials, dt, skin, domain, plate friction, threads).
SolverOptions MakeSolverOptions(const Scene& scene, int threads, bool allow_large_time_step);
// Number of grains of a hopper scene (fill.grains or from the fill height).
std::int64_t HopperGrainCount(const Scene& scene);

struct LatticeSite {
  double x_m = 0, y_m = 0, radius_m = 0;
};
// The initial lattice (deterministic for a seed). InputError if it does not fit below H.
std::vector<LatticeSite> LatticeFill(const Scene& scene);

// Diameters of the N grains, uniform in d (1 ± size_spread), from the scene's seed.
std::vector<double> FillDiameters(const Scene& scene);
// The geometric random sequential deposition of "deposit" (deterministic for a seed): resting
// places, no overlap. InputError if the pile would rise above H.
std::vector<LatticeSite> DepositFill(const Scene& scene);

struct FillReport {
  FillMethod method = FillMethod::kLattice;
  std::int64_t grains = 0;
  std::int64_t pour_batches = 0;  // "pour": batches created
  double pour_time_s = 0;         // "pour": simulated time from the first batch to the last one's leaving the band
  double settle_time_s = 0;       // simulated time of the whole filling (pouring and settling)
  std::int64_t settle_steps = 0;  // steps of the whole filling
  double rms_speed_m_s = 0;       // at the end of settling
  double settle_min_s = 0;        // settling time required before a small rms speed counts as settled
  double max_overlap_m = 0;       // after settling, grains and walls
  double max_overlap_d = 0;       // the same as a fraction of the mean diameter d
  double pile_height_m = 0;       // top of the pile (highest grain top) after settling
  double wall_s = 0;              // wall-clock time of filling
  bool settled = false;           // rms speed reached the threshold before settle_max_s
};

// Fills and settles (outlet closed), returns the world with the OPEN hopper walls.
// NumericalError if settling fails numerically or the final overlap exceeds 1 % of d.
// `skip_settling`: returns the lattice as placed, whatever the method (benchmarks of the cost per step only).
World FillHopper(const Scene& scene, const SolverOptions& options, FillReport* report, bool skip_settling = false);

// Largest overlap (m) between any two grains or a grain and a wall, by a cell search
// independent of the engine's neighbour lists (used to check the filling).
double MaxOverlap_m(const Particles& p, const std::vector<Wall>& walls);

}  // namespace hopper::sim
