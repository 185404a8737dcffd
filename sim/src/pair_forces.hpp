// Pass A of the force evaluation (solver.cpp): every listed pair of a range, contact or not,
// through the branch-free contact law; the force on i, F_t and the overlap are stored per pair.
//
// Written once over the value type V, like the laws themselves (hertz_mindlin_kernel.hpp):
//   V = double       one pair at a time: the plain loop, which the compiler vectorises
//   V = SimdPairs    kSimdWidth pairs at a time (std::experimental::simd, GCC ≥ 11), the
//                    geometry gathered lane by lane; the law is evaluated on whole vectors.
// Both compute the same expressions with correctly rounded square roots and divisions, so they
// agree to rounding (the differential test in tests/sim/pair_kernel_test.cpp holds them to 1e-12
// relative on dense, damped, frictional, polydisperse states with walls and tangential history).
// Per pair k (i < j, n from j to i, t = (−n_y, n_x)):
//   d = x_i − x_j, r = |d| (≥ 1e-150: coincident centres get a finite, arbitrary normal), n = d / r
//   δ = r_i + r_j − r, v_n = −(v_i − v_j)·n, v_t = (v_i − v_j)·t − r_i ω_i − r_j ω_j
//   R* = r_i r_j / (r_i + r_j), m* = m_i m_j / (m_i + m_j) (or the constants of a monodisperse run)
//   F on i = F_n n + F_t t
#pragma once

#include <cstddef>
#include <cstdint>
#include <experimental/simd>
#include <type_traits>

#include "sim/contact/hertz_mindlin_kernel.hpp"

namespace hopper::sim {

namespace stdx = std::experimental;

// The SIMD batch of the pair pass: 8 doubles (one 512-bit register with AVX-512, two with AVX2).
inline constexpr int kSimdWidth = 8;
using SimdPairs = stdx::fixed_size_simd<double, kSimdWidth>;

template <>
struct Lanes<SimdPairs> {
  using Mask = SimdPairs::mask_type;
  static SimdPairs Select(const Mask& m, const SimdPairs& a, SimdPairs b) {
    stdx::where(m, b) = a;
    return b;
  }
  static SimdPairs Sqrt(const SimdPairs& x) { return stdx::sqrt(x); }
};

// Loads and stores of the pair pass for V: the values of grains idx[0 .. width) and of pairs
// k .. k + width.
template <typename V>
struct PairAccess;
template <>
struct PairAccess<double> {
  static constexpr std::size_t kWidth = 1;
  static double Gather(const double* v, const std::uint32_t* idx) { return v[*idx]; }
  static double Load(const double* v) { return *v; }
  static void Store(double* v, double x) { *v = x; }
};
template <>
struct PairAccess<SimdPairs> {
  static constexpr std::size_t kWidth = kSimdWidth;
  static SimdPairs Gather(const double* v, const std::uint32_t* idx) {
    return SimdPairs([&](auto l) { return v[idx[l]]; });
  }
  static SimdPairs Load(const double* v) { return SimdPairs(v, stdx::element_aligned); }
  static void Store(double* v, const SimdPairs& x) { x.copy_to(v, stdx::element_aligned); }
};

// Whether the solver takes the SIMD batches by default (SolverOptions::pair_pass = kAuto): when
// the engine is compiled for AVX-512, where a batch is one register.
#if defined(__AVX512F__)
inline constexpr bool kSimdPairsByDefault = true;
#else
inline constexpr bool kSimdPairsByDefault = false;
#endif

// The pairs to evaluate and where their results go.
struct PairPassData {
  const double *x, *y, *vx, *vy, *om, *rad, *mass;  // per grain
  const std::uint32_t *pi, *pj;                        // per pair: i < j
  double* spring;                                      // per pair: tangential history δ_t
  double *pfx, *pfy, *pft, *pov;                       // results of pair k at k − out0
  std::size_t out0;
  double mono_r_star, mono_m_star;                     // R*, m* of a monodisperse run
};

// Pairs k0, k0 + W, … of [k0, k1) in whole batches of W = PairAccess<V>::kWidth; returns the
// first pair not evaluated (k1 for V = double). Restrict pointer parameters (no aliasing between
// the inputs and the results), so that the loop for V = double vectorises.
template <typename V, typename Law, bool kMono>
[[gnu::flatten]] std::size_t PairForcesRange(const HertzMindlinParams& gg, double dt, double mono_r_star,
                                             double mono_m_star, const double* __restrict x,
                                             const double* __restrict y, const double* __restrict vx,
                                             const double* __restrict vy, const double* __restrict om,
                                             const double* __restrict rad, const double* __restrict mass,
                                             const std::uint32_t* __restrict pi, const std::uint32_t* __restrict pj,
                                             double* __restrict spring, double* __restrict pfx,
                                             double* __restrict pfy, double* __restrict pft, double* __restrict pov,
                                             std::size_t out0, std::size_t k0, std::size_t k1) {
  using A = PairAccess<V>;
  constexpr bool kTangential = Law::kTangential;
  const double mono_r = 2.0 * mono_r_star;
  std::size_t k = k0;
  for (; k + A::kWidth <= k1; k += A::kWidth) {
    const std::uint32_t* i = pi + k;
    const std::uint32_t* j = pj + k;
    const V dx = A::Gather(x, i) - A::Gather(x, j), dy = A::Gather(y, i) - A::Gather(y, j);
    V r2 = dx * dx + dy * dy;
    r2 = Lanes<V>::Select(r2 > 1e-300, r2, V(1e-300));  // coincident centres: finite, arbitrary normal
    V ri = mono_r, rj = mono_r;
    if constexpr (!kMono) {
      ri = A::Gather(rad, i);
      rj = A::Gather(rad, j);
    }
    const V r = Lanes<V>::Sqrt(r2);
    const V inv_r = 1.0 / r;
    const V nx = dx * inv_r, ny = dy * inv_r;  // from j to i
    PairGeometryT<V> g;
    g.overlap_m = ri + rj - r;
    const V dvx = A::Gather(vx, i) - A::Gather(vx, j), dvy = A::Gather(vy, i) - A::Gather(vy, j);
    g.v_n_m_s = -(dvx * nx + dvy * ny);
    // contact-point velocity of i relative to j along t = (−n_y, n_x): (v_i − v_j)·t − r_i ω_i − r_j ω_j
    if constexpr (kTangential) g.v_t_m_s = -dvx * ny + dvy * nx - ri * A::Gather(om, i) - rj * A::Gather(om, j);
    if constexpr (kMono) {
      g.r_star_m = mono_r_star;
      g.m_star_kg = mono_m_star;
    } else {
      g.r_star_m = ri * rj / (ri + rj);
      const V mi = A::Gather(mass, i), mj = A::Gather(mass, j);
      g.m_star_kg = mi * mj / (mi + mj);
    }
    const std::size_t o = k - out0;
    ContactForceT<V> f;
    if constexpr (std::is_same_v<V, double>) {
      f = Law::Evaluate(gg, g, dt, spring + k);  // the spring in place
    } else {
      V s = A::Load(spring + k);
      f = Law::Evaluate(gg, g, dt, &s);
      if constexpr (kTangential) A::Store(spring + k, s);
    }
    // F on i = F_n n + F_t t
    A::Store(pfx + o, f.f_n_N * nx - f.f_t_N * ny);
    A::Store(pfy + o, f.f_n_N * ny + f.f_t_N * nx);
    if constexpr (kTangential) A::Store(pft + o, f.f_t_N);
    A::Store(pov + o, g.overlap_m);  // the maximum is taken after the loop (a reduction here blocks vectorisation)
  }
  return k;
}

template <typename V, typename Law, bool kMono>
std::size_t PairForces(const HertzMindlinParams& gg, double dt, const PairPassData& d, std::size_t k0,
                       std::size_t k1) {
  return PairForcesRange<V, Law, kMono>(gg, dt, d.mono_r_star, d.mono_m_star, d.x, d.y, d.vx, d.vy, d.om, d.rad,
                                        d.mass, d.pi, d.pj, d.spring, d.pfx, d.pfy, d.pft, d.pov, d.out0, k0, k1);
}

}  // namespace hopper::sim
