// Material parameters and the helpers that turn them into contact coefficients and a time step
// (in the spirit of MercuryDPM's setCollisionTimeAndRestitutionCoefficient).
//
// Mixing rules (docs/model.md):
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

// How the damping coefficient β of the kernels is obtained from the restitution coefficient e.
//   kHertzExact   (default): β is chosen so that a head-on Hertz impact with the damping law of
//                 hertz_mindlin_kernel.hpp (γ_n ∝ δ^{1/4}, F_n clamped ≥ 0) rebounds with exactly e.
//                 The restitution of that law depends on β only (not on v, m*, R*, E*): with
//                 δ = δ₀ x and t = t₀ s it reads x'' = −x^{3/2} − sqrt(3/2) d x^{1/4} x', x(0) = 0,
//                 x'(0) = 1, d = −2 sqrt(5/6) β, and e = −x' when the force first vanishes (after
//                 which the clamped force is zero and the grains separate at constant speed). We
//                 integrate it with GSL's rk8pd and invert e(β) with GSL's Brent solver.
//   kLinearSpring: β = ln e / sqrt(ln² e + π²), the formula of LIGGGHTS (docs/model.md), exact for a
//                 linear spring only; with Hertz it rebounds with more than e (e = 0.3 → 0.397,
//                 0.6 → 0.632, 0.9 → 0.902; docs/model.md). Kept to compare with LIGGGHTS runs.
enum class RestitutionMapping { kHertzExact, kLinearSpring };
const char* ToString(RestitutionMapping mapping);
bool ParseRestitutionMapping(const std::string& keyword, RestitutionMapping* mapping);

// Restitution of a head-on Hertz impact with damping coefficient β ≤ 0 (integrated as above).
double HertzRestitutionOfBeta(double beta);
// Inverse of HertzRestitutionOfBeta for e ∈ (0, 1]; accurate to 1e-10 in e.
double HertzBetaForRestitution(double restitution);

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
HertzMindlinParams FromMaterials(const Material& a, const Material& b, double restitution, double mu,
                                 RestitutionMapping mapping = RestitutionMapping::kHertzExact);
// Same material on both sides.
HertzMindlinParams FromMaterial(double youngs_modulus_Pa, double poisson_ratio, double restitution, double mu,
                                RestitutionMapping mapping = RestitutionMapping::kHertzExact);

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
