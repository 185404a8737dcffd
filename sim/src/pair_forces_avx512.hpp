// Pass A of the force evaluation (solver.cpp) with AVX-512 intrinsics: eight listed pairs at a
// time, the same equations as HertzMindlinForce / HertzNormalForce (hertz_mindlin_kernel.hpp).
// Used when the engine is compiled for a CPU with AVX-512 (HOPPER_SIM_MARCH=native on such a
// machine); otherwise solver.cpp's plain loop, which the compiler vectorises, does the same work.
//
// Why a hand-written kernel: measured on the benchmark machine (AMD EPYC, 2026-12-12), a 512-bit
// gather of 8 doubles costs 1.76 ns, a 512-bit square root 2.08 ns, a division 1.14 ns, and an
// FMA or an approximate reciprocal square root (vrsqrt14pd) 0.14 ns. The compiled loop spent most
// of its time in 10 gathers, 3 square roots and 2 divisions per 8 pairs. Here:
//   - the square roots and divisions are replaced by approximate reciprocal square roots refined
//     by Newton steps: 1/r from r² (two steps, relative error ≤ 2e-16 against 1.1e-16 for a
//     correctly rounded square root) and √(R*δ) (one step and one Heron correction, ≤ 2e-16), so
//     the distance, the overlap and the Hertz force are as exact as before; the damping factor
//     √(S_n m*) and 1/S_t = 1/(8 G* √(R*δ)) of the Cundall–Strack rewrite take one step (≤ 6e-9):
//     that changes γ_n by less than 1e-8 of itself, far below what e is known to, and the force
//     stays a deterministic function of the contact state (measured: one step instead of two
//     there makes the one-thread paper benchmark 6 % faster);
//   - grain i's operands are not gathered: the pairs are listed by ascending i, so the i of eight
//     consecutive pairs usually lie within 16 consecutive grains; two loads and one permutation
//     give them (a gather only when they do not).
// Results differ from the plain loop by rounding only; the analytic collision tests and the
// brute-force comparison in tests/sim run through whichever kernel the build uses.
#pragma once

#if defined(__AVX512F__)

// GCC 12 reports the undefined source registers inside the intrinsics' own definitions as
// -Wmaybe-uninitialized when they are inlined (GCC bug 105593, fixed in GCC 13).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop

#include <cstddef>
#include <cstdint>

#include "sim/contact/hertz_mindlin_kernel.hpp"

namespace hopper::sim::avx512 {

// 1/√x for x > 0: vrsqrt14pd (relative error < 2^-14) and kSteps Newton steps
// y ← y (3 − x y²)/2, each squaring the error: 1 step ≤ 6e-9, 2 steps ≤ 2e-16.
template <int kSteps>
inline __m512d InvSqrt(__m512d x) {
  const __m512d half = _mm512_set1_pd(0.5), three = _mm512_set1_pd(3.0);
  __m512d y = _mm512_rsqrt14_pd(x);
  for (int step = 0; step < kSteps; ++step) {
    const __m512d hy = _mm512_mul_pd(half, y);
    y = _mm512_mul_pd(hy, _mm512_fnmadd_pd(_mm512_mul_pd(x, y), y, three));
  }
  return y;
}

// v[idx[l]] for the eight lanes.
inline __m512d Gather(__m256i idx, const double* v) { return _mm512_i32gather_pd(idx, v, 8); }

// v[i[l]] for the eight lanes, where i are the ascending grain indices of eight consecutive pairs
// (i0 = i[0] ≤ i[l]) and v has n entries: from the 16 values v[i0 .. i0 + 15] when they cover them.
struct RowWindow {
  std::uint32_t i0 = 0;
  bool fits = false;          // i[7] − i0 < 16
  __mmask8 lo_mask = 0, hi_mask = 0;
  __m512i rel;                // i[l] − i0, 64-bit lanes
  __m256i idx;                // i[l], 32-bit lanes (the gather when it does not fit)

  RowWindow(const std::uint32_t* i, std::size_t n) {
    idx = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(i));
    i0 = i[0];
    fits = i[7] - i0 < 16;
    const std::size_t rest = n - i0;
    lo_mask = rest >= 8 ? __mmask8(0xFF) : __mmask8((1u << rest) - 1u);
    hi_mask = rest >= 16 ? __mmask8(0xFF) : rest > 8 ? __mmask8((1u << (rest - 8)) - 1u) : __mmask8(0);
    rel = _mm512_cvtepu32_epi64(_mm256_sub_epi32(idx, _mm256_set1_epi32(static_cast<int>(i0))));
  }
  __m512d Get(const double* v) const {
    if (!fits) return Gather(idx, v);
    const __m512d lo = _mm512_maskz_loadu_pd(lo_mask, v + i0);
    const __m512d hi = _mm512_maskz_loadu_pd(hi_mask, v + i0 + 8);
    return _mm512_permutex2var_pd(lo, rel, hi);
  }
};

// Pairs k0 .. k0 + 8·groups − 1 of the half list (see solver.cpp PairForces for the arguments);
// the results of pair k go to pfx, pfy, pft, pov at k − out0.
template <bool kTangential, bool kMono>
void PairForces8(const HertzMindlinParams& gg, double mono_r_star, double mono_m_star, double dt, std::size_t n,
                 const double* __restrict x, const double* __restrict y, const double* __restrict vx,
                 const double* __restrict vy, const double* __restrict om, const double* __restrict rad,
                 const double* __restrict mass, const std::uint32_t* __restrict pi, const std::uint32_t* __restrict pj,
                 double* __restrict spring, double* __restrict pfx, double* __restrict pfy, double* __restrict pft,
                 double* __restrict pov, std::size_t out0, std::size_t k0, std::size_t groups) {
  const __m512d zero = _mm512_setzero_pd(), one = _mm512_set1_pd(1.0), tiny = _mm512_set1_pd(1e-300);
  const __m512d two_e = _mm512_set1_pd(2.0 * gg.e_star_Pa);
  const __m512d damp = _mm512_set1_pd(-2.0 * kSqrtFiveSixths * gg.beta);
  const __m512d two_thirds = _mm512_set1_pd(2.0 / 3.0);
  const __m512d mono_r = _mm512_set1_pd(2.0 * mono_r_star);
  const __m512d mono_rs = _mm512_set1_pd(mono_r_star), mono_ms = _mm512_set1_pd(mono_m_star);
  for (std::size_t group = 0; group < groups; ++group) {
    const std::size_t k = k0 + 8 * group, o = k - out0;
    const RowWindow wi(pi + k, n);
    const __m256i j = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(pj + k));
    const __m512d dx = _mm512_sub_pd(wi.Get(x), Gather(j, x));
    const __m512d dy = _mm512_sub_pd(wi.Get(y), Gather(j, y));
    const __m512d dvx = _mm512_sub_pd(wi.Get(vx), Gather(j, vx));
    const __m512d dvy = _mm512_sub_pd(wi.Get(vy), Gather(j, vy));
    __m512d ri = mono_r, rj = mono_r, r_star = mono_rs, m_star = mono_ms;
    if constexpr (!kMono) {
      ri = wi.Get(rad);
      rj = Gather(j, rad);
      r_star = _mm512_div_pd(_mm512_mul_pd(ri, rj), _mm512_add_pd(ri, rj));
      const __m512d mi = wi.Get(mass), mj = Gather(j, mass);
      m_star = _mm512_div_pd(_mm512_mul_pd(mi, mj), _mm512_add_pd(mi, mj));
    }
    const __m512d r2 = _mm512_max_pd(_mm512_fmadd_pd(dx, dx, _mm512_mul_pd(dy, dy)), tiny);
    const __m512d inv_r = InvSqrt<2>(r2);
    const __m512d overlap = _mm512_sub_pd(_mm512_add_pd(ri, rj), _mm512_mul_pd(r2, inv_r));
    const __mmask8 touching = _mm512_cmp_pd_mask(overlap, zero, _CMP_GT_OQ);
    const __m512d nx = _mm512_mul_pd(dx, inv_r), ny = _mm512_mul_pd(dy, inv_r);
    // v_n = −(Δv·n), approaching > 0
    const __m512d v_n = _mm512_sub_pd(zero, _mm512_fmadd_pd(dvx, nx, _mm512_mul_pd(dvy, ny)));
    // a = √(R* δ) and 1/a, zero when apart
    const __m512d ov = _mm512_max_pd(overlap, zero);
    const __m512d rd = _mm512_mask_blend_pd(touching, one, _mm512_mul_pd(r_star, ov));
    const __m512d inv_a = InvSqrt<1>(rd);  // relative error ≤ 6e-9: used for 1/S_t only
    // √(R*δ) from it with one Newton (Heron) correction a ← a + (R*δ − a²)/(2a): ≤ 2e-16
    const __m512d a1 = _mm512_mul_pd(rd, inv_a);
    const __m512d a = _mm512_maskz_mov_pd(
        touching, _mm512_fmadd_pd(_mm512_mul_pd(_mm512_set1_pd(0.5), inv_a), _mm512_fnmadd_pd(a1, a1, rd), a1));
    const __m512d s_n = _mm512_mul_pd(two_e, a);
    // √(S_n m*), zero when apart
    const __m512d q = _mm512_mask_blend_pd(touching, one, _mm512_mul_pd(s_n, m_star));
    const __m512d sq = _mm512_maskz_mul_pd(touching, q, InvSqrt<1>(q));  // damping only: ≤ 6e-9
    const __m512d gamma_n = _mm512_mul_pd(damp, sq);
    __m512d f_n = _mm512_fmadd_pd(_mm512_mul_pd(two_thirds, s_n), ov, _mm512_mul_pd(gamma_n, v_n));
    f_n = _mm512_max_pd(f_n, zero);
    __m512d f_t = zero;
    if constexpr (kTangential) {
      const __m512d eight_g = _mm512_set1_pd(8.0 * gg.g_star_Pa);
      const __m512d inv_eight_g = _mm512_set1_pd(1.0 / (8.0 * gg.g_star_Pa));
      const __m512d ratio = _mm512_set1_pd(gg.tangential_ratio), mu = _mm512_set1_pd(gg.mu);
      const __m512d vdt = _mm512_set1_pd(dt), sign_bit = _mm512_set1_pd(-0.0);
      const __m512d wi_om = wi.Get(om), wj_om = Gather(j, om);
      // v_t = Δv·t − r_i ω_i − r_j ω_j, t = (−n_y, n_x)
      __m512d v_t = _mm512_fmsub_pd(dvy, nx, _mm512_mul_pd(dvx, ny));
      v_t = _mm512_fnmadd_pd(ri, wi_om, v_t);
      v_t = _mm512_fnmadd_pd(rj, wj_om, v_t);
      const __m512d s_t = _mm512_mul_pd(eight_g, a);
      const __m512d gamma_t = _mm512_mul_pd(ratio, gamma_n);
      __m512d sp = _mm512_maskz_mov_pd(touching, _mm512_fmadd_pd(v_t, vdt, _mm512_loadu_pd(spring + k)));
      const __m512d f_trial = _mm512_sub_pd(_mm512_sub_pd(zero, _mm512_mul_pd(s_t, sp)), _mm512_mul_pd(gamma_t, v_t));
      const __m512d f_max = _mm512_mul_pd(mu, f_n);
      const __m512d f_abs = _mm512_andnot_pd(sign_bit, f_trial);
      const __mmask8 sliding = _mm512_cmp_pd_mask(f_abs, f_max, _CMP_GT_OQ);
      // capped: ±f_max with the sign of f_trial (f_trial ≠ 0 when sliding)
      const __m512d f_capped = _mm512_or_pd(f_max, _mm512_and_pd(sign_bit, f_trial));
      f_t = _mm512_mask_blend_pd(sliding, f_trial, f_capped);
      // Cundall–Strack: S_t δ_t = −F_t, with 1/S_t = (1/a)/(8 G*)
      const __m512d sp_slide = _mm512_mul_pd(_mm512_sub_pd(zero, f_t), _mm512_mul_pd(inv_a, inv_eight_g));
      sp = _mm512_mask_blend_pd(sliding, sp, sp_slide);
      _mm512_storeu_pd(spring + k, sp);
      _mm512_storeu_pd(pft + o, f_t);
    }
    // F on i = F_n n + F_t t
    _mm512_storeu_pd(pfx + o, _mm512_fnmadd_pd(f_t, ny, _mm512_mul_pd(f_n, nx)));
    _mm512_storeu_pd(pfy + o, _mm512_fmadd_pd(f_t, nx, _mm512_mul_pd(f_n, ny)));
    _mm512_storeu_pd(pov + o, overlap);
  }
}

}  // namespace hopper::sim::avx512

#endif  // __AVX512F__
