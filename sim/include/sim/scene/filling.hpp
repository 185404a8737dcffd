// Building the hopper: its walls, the solver options of a scene, and the filling of the pile.
//
// Walls (DESIGN.md §1): side walls x = 0 and x = W from y = reinject line − 10 d to y = H; the
// baffles y = H_b for 0 ≤ x ≤ W_B and W_B + D ≤ x ≤ W. While filling, the outlet is closed: the
// baffles are replaced by ONE floor segment y = H_b, 0 ≤ x ≤ W (the engine asks not to split a
// straight wall into collinear pieces), which is removed (a new solver with the open walls) when
// the pile has settled.
//
// Filling: N grains (fill.grains, or N = φ_fill W (H_p − H_b) / (π d²/4)) on a hexagonal lattice
// of spacing a = d_max (1 + lattice_gap), rows from y = H_b + a/2, each site shifted by a
// uniform random jitter of at most jitter·d_max (seeded): no two grains touch initially
// (gap ≥ (lattice_gap − 2 jitter) d_max > 0). The lattice then settles under gravity with the
// outlet closed until the rms speed drops below settle_speed_m_s (or settle_max_s passes).
// The largest overlap after settling is reported; more than 1 % of d is an error (NumericalError).
//
//   std::vector<hopper::sim::LatticeSite> sites = hopper::sim::LatticeFill(scene);
//   hopper::sim::FillReport report;
//   hopper::sim::World world = hopper::sim::FillHopper(scene, options, &report);
#pragma once

#include <cstdint>
#include <vector>

#include "sim/scene/scene.hpp"
#include "sim/solver.hpp"

namespace hopper::sim {

// The walls of the hopper (open: two baffles; closed: one floor across the whole width).
std::vector<Wall> HopperWalls(const Scene& scene, bool outlet_closed);
// Solver options of a scene (gravity, materials, dt, skin, domain, plate friction, threads).
SolverOptions MakeSolverOptions(const Scene& scene, int threads, bool allow_large_time_step);
// Number of grains of a hopper scene (fill.grains or from the fill height).
std::int64_t HopperGrainCount(const Scene& scene);

struct LatticeSite {
  double x_m = 0, y_m = 0, radius_m = 0;
};
// The initial lattice (deterministic for a seed). InputError if it does not fit below H.
std::vector<LatticeSite> LatticeFill(const Scene& scene);

struct FillReport {
  std::int64_t grains = 0;
  double settle_time_s = 0;       // simulated settling time
  std::int64_t settle_steps = 0;
  double rms_speed_m_s = 0;       // at the end of settling
  double max_overlap_m = 0;       // after settling, grains and walls
  double max_overlap_d = 0;       // the same as a fraction of the mean diameter d
  double pile_height_m = 0;       // top of the pile (highest grain top) after settling
  double wall_s = 0;              // wall-clock time of filling
  bool settled = false;           // rms speed reached the threshold before settle_max_s
};

// Fills and settles (outlet closed), returns the world with the OPEN hopper walls.
// NumericalError if settling fails numerically or the final overlap exceeds 1 % of d.
// `skip_settling`: returns the lattice as placed (benchmarks of the cost per step only).
World FillHopper(const Scene& scene, const SolverOptions& options, FillReport* report, bool skip_settling = false);

// Largest overlap (m) between any two grains or a grain and a wall, by a cell search
// independent of the engine's neighbour lists (used to check the filling).
double MaxOverlap_m(const Particles& p, const std::vector<Wall>& walls);

}  // namespace hopper::sim
