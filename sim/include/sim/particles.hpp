// Grains of the 2D DEM solver as a structure of arrays (one array per field, for vectorised loops), SI units.
//
// Grains are spheres that translate in the x–y plane and rotate about the axis normal to it, so
// the angular velocity ω and the torque are scalars (z components). Moment of inertia of a solid
// sphere: I = 2/5 m r² = m d²/10. Index i addresses grain i in every array; the index changes when
// the solver sorts grains for cache locality (at neighbour-list rebuilds), `id` never does.
//
//   hopper::sim::Particles p;
//   p.Add(0.01, 0.02, 1e-3, 7800.0);       // x_m, y_m, radius_m, density_kg_m3 -> returns the id
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace hopper::sim {

struct Particles {
  std::vector<double> x_m, y_m;           // centre position
  std::vector<double> vx_m_s, vy_m_s;     // velocity
  std::vector<double> omega_rad_s;        // in-plane spin (about z)
  std::vector<double> fx_N, fy_N;         // total contact (+ plate) force of the last evaluation
  std::vector<double> torque_N_m;         // torque about z of the last evaluation
  std::vector<double> radius_m, mass_kg, inv_mass, inertia_kg_m2, inv_inertia;
  std::vector<std::uint32_t> id;          // stable across sorting and re-injection

  std::size_t size() const { return x_m.size(); }
  // Appends a grain at rest; returns its id (ids are assigned 0, 1, 2, ... in order of Add).
  std::uint32_t Add(double x_m, double y_m, double radius_m, double density_kg_m3, double vx_m_s = 0.0,
                    double vy_m_s = 0.0, double omega_rad_s = 0.0);
  // Kinetic energy ½ m v² + ½ I ω² summed over all grains (J).
  double KineticEnergy_J() const;
  // Swaps grains into the order `order[new_index] = old_index` (all arrays).
  void Reorder(const std::vector<std::uint32_t>& order);
};

}  // namespace hopper::sim
