// Material parameters and the helpers that turn them into contact coefficients and a time step
// (in the spirit of MercuryDPM's setCollisionTimeAndRestitutionCoefficient).
//
// Mixing rules:
//   1/E* = (1−ν_i²)/E_i + (1−ν_j²)/E_j        1/G* = 2(2−ν_i)(1+ν_i)/E_i + 2(2−ν_j)(1+ν_j)/E_j
// Hertz contact duration of an elastic head-on impact at relative speed v (Johnson 1985, §11.4):
//   δ_max = (15 m* v² / (16 E* sqrt(R*)))^{2/5},   t_c = 2.9432 δ_max / v
// (2.9432 = 2 ∫₀¹ dx / sqrt(1 − x^{5/2})).
//
// The time-step rule (StableTimeStep_s, the one place it is decided; docs/model.md "Time
// integration and the time-step rule"), for each kind of contact (grain–grain at the two smallest
// grains, grain–wall at the smallest grain) and each of its modes:
//   dt ≤ t_c(v) / kStepsPerContact                                          (resolution, elastic)
//   dt ≤ kDampedStabilityFraction · 2 (sqrt(1 + ζ²) − ζ) / ω                  (stability, damped)
// where ω is the frequency of the mode at the deepest overlap δ_max of the impact and ζ its
// damping ratio. 2 (sqrt(1 + ζ²) − ζ) is the stability limit of ω dt for velocity Verlet on a
// damped oscillator whose damping force uses the half-step velocity (as here): ≈ 2 for light
// damping, ≈ 1/ζ for heavy damping (small e). Modes:
//   normal:      ω_n = sqrt(S_n(δ_max) / m*),  ζ_n = γ_n / (2 sqrt(S_n m*)) = −sqrt(5/6) β
//   tangential:  ω_t = sqrt(S_t / m_t) = ratio sqrt(7/2) ω_n,  ζ_t = sqrt(7/2) ζ_n
//                (m_t = 2/7 m*: solid spheres that also roll; only for laws with a tangential force)
// For the usual e ≥ 0.1 the first bound decides (ω_n t_c = 4.03, so ω_n dt = 0.1 at t_c/40, far
// inside the limit); for heavy damping the second one does. The source study's dt = 1e-6 s is
// t_c/51 for its 2 mm steel beads at 1 m/s, i.e. inside the bound.
//
//   auto gg = hopper::sim::FromMaterial(1e9, 0.3, 0.9, 0.5);               // grain–grain
//   double dt_max = hopper::sim::StableTimeStep_s(gg, nullptr, 1e-3, 3.27e-5, 1.0, true);
//   //                                            walls, r_min, m_min, v, tangential force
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
//   kLinearSpring: β = ln e / sqrt(ln² e + π²), the textbook formula that LIGGGHTS uses, exact for a
//                 linear spring only; with Hertz it rebounds with more than e (e = 0.3 → 0.397,
//                 0.6 → 0.632, 0.9 → 0.902; docs/model.md). Kept to compare with LIGGGHTS runs.
enum class RestitutionMapping { kHertzExact, kLinearSpring };
const char* ToString(RestitutionMapping mapping);
bool ParseRestitutionMapping(const std::string& keyword, RestitutionMapping* mapping);

// Restitution of a head-on Hertz impact with damping coefficient β ≤ 0 (integrated as above).
double HertzRestitutionOfBeta(double beta);
// Inverse of HertzRestitutionOfBeta for e ∈ (0, 1]; accurate to 1e-10 in e. Solved once per
// value of e in a process (the result is remembered: a scene and its solver ask for the same e).
double HertzBetaForRestitution(double restitution);
// β(e), the one definition: kHertzExact → HertzBetaForRestitution(e); kLinearSpring →
// ln e / sqrt(ln² e + π²). e ∈ (0, 1]; β ≤ 0, β = 0 for e = 1.
double DampingBeta(double restitution, RestitutionMapping mapping);

// Elastic constants of one material.
struct Material {
  double youngs_modulus_Pa = 1.0e9;
  double poisson_ratio = 0.3;
};

// Number of time steps that must fit in one Hertz contact at the expected impact speed.
inline constexpr double kStepsPerContact = 40.0;
// Fraction of the damped oscillator's stability limit of ω dt that the bound allows.
inline constexpr double kDampedStabilityFraction = 0.5;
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

// The time-step rule above for grains of radius ≥ r_min and mass ≥ m_min colliding at
// `impact_speed_m_s`: grain–grain contacts `gg` (R* = r_min/2, m* = m_min/2) and, when `gw` is
// given, grain–wall contacts (R* = r_min, m* = m_min); `tangential`: the law has a tangential
// force. `steps_per_contact` ≥ kStepsPerContact asks for a finer step than the bound (the scene's
// "auto" step): both limits are then scaled by kStepsPerContact / steps_per_contact.
double StableTimeStep_s(const HertzMindlinParams& gg, const HertzMindlinParams* gw, double r_min_m, double m_min_kg,
                        double impact_speed_m_s, bool tangential, double steps_per_contact = kStepsPerContact);
// The stability limit 2 (sqrt(1 + ζ²) − ζ) of ω dt for a damped oscillator (ζ ≥ 0), see above.
double DampedStabilityLimit(double zeta);

// Checks ranges (E > 0, −1 < ν < 0.5, 0 < e ≤ 1, μ ≥ 0); on failure writes "what = value violates rule".
bool ValidateMaterial(const Material& m, const std::string& name, std::string* why);
bool ValidateContact(double restitution, double mu, const std::string& name, std::string* why);

}  // namespace hopper::sim
