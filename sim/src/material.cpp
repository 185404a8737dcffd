// Material mixing, Hertz contact duration and the time-step rule (see sim/material.hpp).
#include "sim/material.hpp"

#include <cmath>

#include <fmt/format.h>

namespace hopper::sim {

HertzMindlinParams FromMaterials(const Material& a, const Material& b, double restitution, double mu) {
  HertzMindlinParams p;
  const double inv_e = (1.0 - a.poisson_ratio * a.poisson_ratio) / a.youngs_modulus_Pa +
                       (1.0 - b.poisson_ratio * b.poisson_ratio) / b.youngs_modulus_Pa;
  const double inv_g = 2.0 * (2.0 - a.poisson_ratio) * (1.0 + a.poisson_ratio) / a.youngs_modulus_Pa +
                       2.0 * (2.0 - b.poisson_ratio) * (1.0 + b.poisson_ratio) / b.youngs_modulus_Pa;
  p.e_star_Pa = 1.0 / inv_e;
  p.g_star_Pa = 1.0 / inv_g;
  p.beta = DampingBeta(restitution);
  p.mu = mu;
  p.restitution = restitution;
  p.tangential_ratio = std::sqrt(4.0 * p.g_star_Pa / p.e_star_Pa);
  return p;
}

HertzMindlinParams FromMaterial(double youngs_modulus_Pa, double poisson_ratio, double restitution, double mu) {
  const Material m{youngs_modulus_Pa, poisson_ratio};
  return FromMaterials(m, m, restitution, mu);
}

double HertzMaxOverlap_m(const HertzMindlinParams& p, double r_star_m, double m_star_kg, double impact_speed_m_s) {
  // ½ m* v² = ∫ 4/3 E* √R* δ^{3/2} dδ = 8/15 E* √R* δ_max^{5/2}
  return std::pow(15.0 * m_star_kg * impact_speed_m_s * impact_speed_m_s / (16.0 * p.e_star_Pa * std::sqrt(r_star_m)),
                  0.4);
}

double HertzContactTime_s(const HertzMindlinParams& p, double r_star_m, double m_star_kg, double impact_speed_m_s) {
  return kHertzDurationConstant * HertzMaxOverlap_m(p, r_star_m, m_star_kg, impact_speed_m_s) / impact_speed_m_s;
}

double StableTimeStep_s(const HertzMindlinParams& p, double r_min_m, double m_min_kg, double impact_speed_m_s) {
  return HertzContactTime_s(p, 0.5 * r_min_m, 0.5 * m_min_kg, impact_speed_m_s) / kStepsPerContact;
}

bool ValidateMaterial(const Material& m, const std::string& name, std::string* why) {
  if (!(m.youngs_modulus_Pa > 0.0) || !std::isfinite(m.youngs_modulus_Pa)) {
    *why = fmt::format("{}.youngs_modulus_Pa = {} violates 0 < E < inf", name, m.youngs_modulus_Pa);
    return false;
  }
  if (!(m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5)) {
    *why = fmt::format("{}.poisson_ratio = {} violates -1 < nu < 0.5", name, m.poisson_ratio);
    return false;
  }
  return true;
}

bool ValidateContact(double restitution, double mu, const std::string& name, std::string* why) {
  if (!(restitution > 0.0 && restitution <= 1.0)) {
    *why = fmt::format("{} restitution = {} violates 0 < e <= 1", name, restitution);
    return false;
  }
  if (!(mu >= 0.0) || !std::isfinite(mu)) {
    *why = fmt::format("{} friction = {} violates 0 <= mu < inf", name, mu);
    return false;
  }
  return true;
}

}  // namespace hopper::sim
