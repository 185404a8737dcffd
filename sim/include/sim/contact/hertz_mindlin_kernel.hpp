// Stateless contact laws of the 2D DEM solver, each defined once: Hertz normal force with viscous
// damping derived from the restitution coefficient, Mindlin tangential spring with Cundall–Strack
// history and the Coulomb cap (docs/model.md "Contact law"; LIGGGHTS `hertz` + `tangential
// history`). Written over a value type V (one contact, or a SIMD batch of contacts in the
// solver's pair pass), so the one definition serves both; how to add a law: model_registry.hpp.
//
// Depends on <cmath> only and takes plain structs, so every law can be unit-tested one call at a
// time. All quantities SI: m, m/s, kg, N, Pa. 2D: the tangent is a single direction t = (-n_y, n_x)
// and the tangential spring δ_t, the tangential velocity v_t and the force F_t are scalars along it.
//
// Equations (one contact with overlap δ_n > 0, effective radius R*, effective mass m*):
//   S_n = 2 E* sqrt(R* δ_n)             S_t = 8 G* sqrt(R* δ_n)
//   β   = damping coefficient from e (DampingBeta in material.hpp): by default the β that makes
//         this Hertz law rebound with e exactly, or the linear-spring ln e / sqrt(ln² e + π²)
//         (β < 0 for e < 1, β = 0 for e = 1)
//   γ_n = −2 sqrt(5/6) β sqrt(S_n m*)    γ_t = −2 sqrt(5/6) β sqrt(S_t m*)
//   F_n = 4/3 E* sqrt(R*) δ_n^{3/2} + γ_n v_n,  clamped to F_n ≥ 0 (no cohesion)
//   δ_t ← δ_t + v_t dt                    (spring grows from the start of the contact)
//   F_t = −S_t δ_t − γ_t v_t;  if |F_t| > μ F_n:  F_t = μ F_n sign(F_t),  δ_t = −F_t / S_t
// The last line is the Cundall–Strack truncation (Cundall & Strack 1979; Luding 2008, Granular
// Matter 10:235, eq. 17): while sliding, the stored spring alone holds exactly the sliding force,
// so when sliding stops the grain sticks with that force and no spurious elastic jump.
// v_n > 0 while the grains approach; v_t is the relative tangential velocity of the contact points.
//
//   hopper::sim::HertzMindlinParams p = hopper::sim::FromMaterial(1e9, 0.3, 0.9, 0.5);
//   hopper::sim::PairGeometry g{.overlap_m = 1e-6, .v_n_m_s = 0.1, .v_t_m_s = 0.0,
//                               .r_star_m = 5e-4, .m_star_kg = 1.6e-5};
//   double spring_m = 0.0;
//   hopper::sim::ContactForce f = hopper::sim::HertzMindlinForce(p, g, 1e-6, &spring_m);
#pragma once

#include <cmath>

namespace hopper::sim {

// Material-derived coefficients of one interaction (grain–grain or grain–wall).
struct HertzMindlinParams {
  double e_star_Pa = 0.0;  // effective Young's modulus E* (1/E* = Σ (1−ν²)/E)
  double g_star_Pa = 0.0;  // effective shear modulus G* (1/G* = Σ 2(2−ν)(1+ν)/E)
  double beta = 0.0;       // damping coefficient from e (material.hpp), dimensionless, ≤ 0
  double mu = 0.0;         // Coulomb friction coefficient, dimensionless, ≥ 0
  double restitution = 1.0;  // e, kept for reporting; the kernels use beta
  double tangential_ratio = 0.0;  // sqrt(S_t / S_n) = sqrt(4 G* / E*), so γ_t = ratio · γ_n
};

// The value type of the kernels: V = double evaluates one contact; the solver's pair pass also
// evaluates a batch of contacts at once with V a SIMD vector of doubles (sim/src/pair_forces.hpp
// specialises Lanes for it). Besides + − × ÷ and comparisons with doubles, a kernel uses only:
//   Lanes<V>::Mask                  the result of a comparison (bool for double)
//   Lanes<V>::Select(m, a, b)       m ? a : b, lane by lane
//   Lanes<V>::Sqrt(x)               correctly rounded square root, lane by lane
// so that the one definition of a law below serves both paths with the same rounding.
template <typename V>
struct Lanes;
template <>
struct Lanes<double> {
  using Mask = bool;
  static double Select(bool m, double a, double b) { return m ? a : b; }
  static double Sqrt(double x) { return std::sqrt(x); }
};

// Kinematics of one contact (or of one batch), as the kernels need it.
template <typename V>
struct PairGeometryT {
  V overlap_m = 0.0;  // δ_n > 0 when touching
  V v_n_m_s = 0.0;    // normal relative velocity, positive while approaching
  V v_t_m_s = 0.0;    // tangential relative velocity of the contact points along t
  V r_star_m = 0.0;   // effective radius R*
  V m_star_kg = 0.0;  // effective mass m*
};
using PairGeometry = PairGeometryT<double>;

// Result of one kernel call: F_n along n (on grain i, from j towards i), F_t along t.
template <typename V>
struct ContactForceT {
  V f_n_N = 0.0;
  V f_t_N = 0.0;
  typename Lanes<V>::Mask sliding{};  // true when the Coulomb cap was applied
};
using ContactForce = ContactForceT<double>;

inline constexpr double kSqrtFiveSixths = 0.91287092917527685576;  // sqrt(5/6)
inline constexpr double kKernelPi = 3.14159265358979323846;

// Hertz elastic force 4/3 E* sqrt(R*) δ^{3/2} (N) for δ ≥ 0; zero otherwise.
inline double HertzElasticForce_N(double e_star_Pa, double r_star_m, double overlap_m) {
  if (overlap_m <= 0.0) return 0.0;
  return (4.0 / 3.0) * e_star_Pa * std::sqrt(r_star_m) * overlap_m * std::sqrt(overlap_m);
}

// The kernels are written without branches (selects only), so that the solver's pair loop, which
// calls them once per listed pair, contact or not, compiles to vector instructions. A pair that
// does not touch (overlap ≤ 0) gives exactly zero force and, for the Mindlin law, a zeroed spring.

// The normal part shared by the laws: Hertz + viscous damping, clamped at ≥ 0.
template <typename V>
struct NormalContactT {
  typename Lanes<V>::Mask touching{};
  V overlap_m = 0.0;  // max(δ_n, 0)
  V a_m = 0.0;        // sqrt(R* δ_n)
  V gamma_n = 0.0;    // γ_n (kg/s)
  V f_n_N = 0.0;      // F_n ≥ 0
};
template <typename V>
NormalContactT<V> HertzDampedNormal(const HertzMindlinParams& p, const PairGeometryT<V>& g) {
  using L = Lanes<V>;
  NormalContactT<V> c;
  c.touching = g.overlap_m > 0.0;
  c.overlap_m = L::Select(c.touching, g.overlap_m, V(0.0));
  c.a_m = L::Sqrt(g.r_star_m * c.overlap_m);
  const V s_n = 2.0 * p.e_star_Pa * c.a_m;
  c.gamma_n = -2.0 * kSqrtFiveSixths * p.beta * L::Sqrt(s_n * g.m_star_kg);
  // 4/3 E* sqrt(R*) δ^{3/2} = 2/3 S_n δ
  const V f_n = (2.0 / 3.0) * s_n * c.overlap_m + c.gamma_n * g.v_n_m_s;
  c.f_n_N = L::Select(f_n > 0.0, f_n, V(0.0));
  return c;
}

// The tangential part of the Mindlin law. `spring_m` is the tangential history δ_t of the
// contact: it is advanced by v_t dt, used, and truncated at the Coulomb limit; it is reset to
// zero when the pair does not touch (the contact is forgotten).
template <typename V>
ContactForceT<V> MindlinTangential(const HertzMindlinParams& p, const PairGeometryT<V>& g, const NormalContactT<V>& c,
                                   double dt_s, V* spring_m) {
  using L = Lanes<V>;
  const V s_t = 8.0 * p.g_star_Pa * c.a_m;
  // γ_t = −2 sqrt(5/6) β sqrt(S_t m*) = γ_n sqrt(S_t/S_n): one square root less per contact.
  const V gamma_t = p.tangential_ratio * c.gamma_n;
  V spring = L::Select(c.touching, *spring_m + g.v_t_m_s * dt_s, V(0.0));
  const V f_trial = -s_t * spring - gamma_t * g.v_t_m_s;
  const V f_max = p.mu * c.f_n_N;
  const V f_abs = L::Select(f_trial < 0.0, -f_trial, f_trial);
  const typename L::Mask sliding = f_abs > f_max;
  // Cundall–Strack: cap at the Coulomb limit and rewrite the spring so that S_t δ_t = −F_t.
  const V f_capped = L::Select(f_trial > 0.0, f_max, -f_max);
  const V f_t = L::Select(sliding, f_capped, f_trial);
  const V s_t_safe = L::Select(c.touching, s_t, V(1.0));  // sliding implies touching; no 0/0 in unused lanes
  spring = L::Select(sliding, -f_t / s_t_safe, spring);
  *spring_m = spring;
  ContactForceT<V> out;
  out.f_n_N = c.f_n_N;
  out.f_t_N = f_t;
  out.sliding = sliding;
  return out;
}

// The contact laws: each is defined here once, for one contact and for a batch (any V), and
// registered in model_registry.hpp (its keyword and documentation rows are its members). A law
// has kTangential (false: no tangential force, hence no rotation and no history) and
// Evaluate(params, geometry, dt, spring) → ContactForceT<V>.

// Hertz normal + damping; Mindlin spring with Cundall–Strack history and the Coulomb cap.
struct HertzMindlinLaw {
  static constexpr const char* kKeyword = "hertz_mindlin";
  static constexpr const char* kDescription =
      "Hertz normal + viscous damping from e; Mindlin tangential spring with Cundall-Strack history, Coulomb cap";
  static constexpr const char* kDocSection = "Contact law";
  static constexpr const char* kTestName = "ContactKernel";
  static constexpr bool kTangential = true;
  template <typename V>
  static ContactForceT<V> Evaluate(const HertzMindlinParams& p, const PairGeometryT<V>& g, double dt_s, V* spring_m) {
    return MindlinTangential(p, g, HertzDampedNormal(p, g), dt_s, spring_m);
  }
};

// Hertz normal + damping only (μ = 0: no tangential force, no rotation).
struct HertzFrictionlessLaw {
  static constexpr const char* kKeyword = "hertz_frictionless";
  static constexpr const char* kDescription =
      "Hertz normal + viscous damping from e; no tangential force (mu = 0), no rotation";
  static constexpr const char* kDocSection = "Contact law";
  static constexpr const char* kTestName = "ContactKernel";
  static constexpr bool kTangential = false;
  template <typename V>
  static ContactForceT<V> Evaluate(const HertzMindlinParams& p, const PairGeometryT<V>& g, double /*dt_s*/,
                                   V* /*spring_m*/) {
    ContactForceT<V> out;
    out.f_n_N = HertzDampedNormal(p, g).f_n_N;
    return out;
  }
};

// One contact through each law (for tests and tools).
inline ContactForce HertzNormalForce(const HertzMindlinParams& p, const PairGeometry& g) {
  double unused = 0.0;
  return HertzFrictionlessLaw::Evaluate(p, g, 0.0, &unused);
}
inline ContactForce HertzMindlinForce(const HertzMindlinParams& p, const PairGeometry& g, double dt_s,
                                      double* spring_m) {
  return HertzMindlinLaw::Evaluate(p, g, dt_s, spring_m);
}

// Plate friction as a Coulomb-capped, critically damped anchor spring per grain (per unit mass,
// 2D vector). Returns the acceleration (m/s²) and updates the anchor displacement (m).
//   a_trial = −ω_p² s − 2 ω_p v,  s ← s + v dt first;  if |a_trial| > μ_p g_n: cap, s = −a/ω_p².
// A grain at rest is held by the spring (no creep; the anchor stretch under the full Coulomb load
// is μ_p g_n / ω_p², sub-nanometre for the default ω_p), a sliding grain feels exactly μ_p g_n
// against its velocity, and the transition has no chatter because the spring is damped.
struct PlateAccel {
  double ax_m_s2 = 0.0;
  double ay_m_s2 = 0.0;
};
inline PlateAccel PlateFrictionAccel(double mu_p_g_n_m_s2, double omega_p_rad_s, double vx_m_s, double vy_m_s,
                                     double dt_s, double* anchor_x_m, double* anchor_y_m) {
  double sx = *anchor_x_m + vx_m_s * dt_s;
  double sy = *anchor_y_m + vy_m_s * dt_s;
  const double k = omega_p_rad_s * omega_p_rad_s;
  const double c = 2.0 * omega_p_rad_s;
  double ax = -k * sx - c * vx_m_s;
  double ay = -k * sy - c * vy_m_s;
  const double a2 = ax * ax + ay * ay;
  if (a2 > mu_p_g_n_m_s2 * mu_p_g_n_m_s2) {
    const double scale = mu_p_g_n_m_s2 / std::sqrt(a2);
    ax *= scale;
    ay *= scale;
    sx = -ax / k;
    sy = -ay / k;
  }
  *anchor_x_m = sx;
  *anchor_y_m = sy;
  return {ax, ay};
}

}  // namespace hopper::sim
