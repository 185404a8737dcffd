// Structure-of-arrays grain storage (see sim/particles.hpp).
#include "sim/particles.hpp"

#include <cmath>

#include "core/error.hpp"
#include "core/units.hpp"

namespace hopper::sim {

std::uint32_t Particles::Add(double x, double y, double radius, double density, double vx, double vy,
                             double omega) {
  HOPPER_CHECK(radius > 0.0 && density > 0.0) << "radius " << radius << " density " << density;
  // Ids are 0..n-1 in order of Add (grains are never removed, sorting only permutes them).
  const auto new_id = static_cast<std::uint32_t>(id.size());
  const double mass = SphereMass_kg(2.0 * radius, density);
  const double inertia = 0.4 * mass * radius * radius;  // I = 2/5 m r² = m d²/10
  x_m.push_back(x);
  y_m.push_back(y);
  vx_m_s.push_back(vx);
  vy_m_s.push_back(vy);
  omega_rad_s.push_back(omega);
  fx_N.push_back(0.0);
  fy_N.push_back(0.0);
  torque_N_m.push_back(0.0);
  radius_m.push_back(radius);
  mass_kg.push_back(mass);
  inv_mass.push_back(1.0 / mass);
  inertia_kg_m2.push_back(inertia);
  inv_inertia.push_back(1.0 / inertia);
  id.push_back(new_id);
  return new_id;
}

double Particles::KineticEnergy_J() const {
  double e = 0.0;
  for (std::size_t i = 0; i < size(); ++i)
    e += 0.5 * mass_kg[i] * (vx_m_s[i] * vx_m_s[i] + vy_m_s[i] * vy_m_s[i]) +
         0.5 * inertia_kg_m2[i] * omega_rad_s[i] * omega_rad_s[i];
  return e;
}

namespace {
template <typename T>
void Permute(std::vector<T>& v, const std::vector<std::uint32_t>& order, std::vector<T>& scratch) {
  scratch.resize(v.size());
  for (std::size_t k = 0; k < order.size(); ++k) scratch[k] = v[order[k]];
  v.swap(scratch);
}
}  // namespace

void Particles::Reorder(const std::vector<std::uint32_t>& order) {
  HOPPER_CHECK(order.size() == size()) << order.size() << " vs " << size();
  std::vector<double> s;
  for (auto* v : {&x_m, &y_m, &vx_m_s, &vy_m_s, &omega_rad_s, &fx_N, &fy_N, &torque_N_m, &radius_m, &mass_kg,
                  &inv_mass, &inertia_kg_m2, &inv_inertia})
    Permute(*v, order, s);
  std::vector<std::uint32_t> si;
  Permute(id, order, si);
}

}  // namespace hopper::sim
