// Material parameters and the helpers that turn them into contact coefficients and a time step
// (STYLE.md §9, in the spirit of MercuryDPM's setCollisionTimeAndRestitutionCoefficient).
//
// Mixing rules (DESIGN.md §2):
//   1/E* = (1−ν_i²)/E_i + (1−ν_j²)/E_j        1/G* = 2(2−ν_i)(1+ν_i)/E_i + 2(2−ν_j)(1+ν_j)/E_j
// Hertz contact duration of an elastic head-on impact at relative speed v (Johnson 1985, §11.4):
//   δ_max = (15 m* v² / (16 E* sqrt(R*)))^{2/5},   t_c = 2.9432 δ_max / v
// (2.9432 = 2 ∫₀¹ dx / sqrt(1 − x^{5/2})). Time-step rule: dt_max = t_c(v_impact) / kStepsPerContact
// with kStepsPerContact = 40, evaluated for the stiffest pair (two smallest grains). The source
// study's dt = 1e-6 s is t_c/51 for its 2 mm steel beads at 1 m/s, i.e. inside the bound.
//
//   auto gg = hopper::sim::FromMaterial(1e9, 0.3, 0.9, 0.5);               // grain–grain
//   double dt_max = hopper::sim::StableTimeStep_s(gg, 1e-3, 3.27e-5, 1.0);   // r_min, m_min, v
#pragma once

#include <string>

#include "sim/contact/hertz_mindlin_kernel.hpp"

namespace hopper::sim {

// Elastic constants of one material.
struct Material {
  double youngs_modulus_Pa = 1.0e9;
  double poisson_ratio = 0.3;
};

// Number of time steps that must fit in one Hertz contact at the expected impact speed.
inline constexpr double kStepsPerContact = 40.0;
// Constant of the Hertz contact duration, 2 ∫₀¹ dx / sqrt(1 − x^{5/2}).
inline constexpr double kHertzDurationConstant = 2.9432;

// Contact coefficients between two materials with restitution e ∈ (0, 1] and friction μ ≥ 0.
HertzMindlinParams FromMaterials(const Material& a, const Material& b, double restitution, double mu);
// Same material on both sides.
HertzMindlinParams FromMaterial(double youngs_modulus_Pa, double poisson_ratio, double restitution, double mu);

// Elastic Hertz contact duration (s) of a head-on impact at relative normal speed v.
double HertzContactTime_s(const HertzMindlinParams& p, double r_star_m, double m_star_kg, double impact_speed_m_s);
// Maximum overlap (m) of that impact.
double HertzMaxOverlap_m(const HertzMindlinParams& p, double r_star_m, double m_star_kg, double impact_speed_m_s);

// The documented time-step bound for grains of radius ≥ r_min and mass ≥ m_min colliding at
// `impact_speed_m_s`: t_c(R* = r_min/2, m* = m_min/2, v) / kStepsPerContact.
double StableTimeStep_s(const HertzMindlinParams& p, double r_min_m, double m_min_kg, double impact_speed_m_s);

// Checks ranges (E > 0, −1 < ν < 0.5, 0 < e ≤ 1, μ ≥ 0); on failure writes "what = value violates rule".
bool ValidateMaterial(const Material& m, const std::string& name, std::string* why);
bool ValidateContact(double restitution, double mu, const std::string& name, std::string* why);

}  // namespace hopper::sim
