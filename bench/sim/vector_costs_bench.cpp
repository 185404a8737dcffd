// Throughput of the 512-bit instructions that decide the design of the AVX-512 pair kernel
// (sim/src/pair_forces_avx512.hpp): gather of 8 doubles, square root, division, FMA and the
// approximate reciprocal square root. Four independent instructions per iteration, inputs
// re-made opaque every iteration (empty asm), so each figure is the reciprocal throughput in ns.
// Built only with AVX-512 (HOPPER_SIM_MARCH=native on such a CPU).
//
//   build/bench/sim/vector_costs_bench        # docs/performance.md quotes it
#include <benchmark/benchmark.h>

#if defined(__AVX512F__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12 bug 105593 (see pair_forces_avx512.hpp)
#include <immintrin.h>
#pragma GCC diagnostic pop

#include <vector>

namespace {

template <typename Op>
void Run(benchmark::State& state, Op op) {
  __m512d a0 = _mm512_set1_pd(1.1), a1 = _mm512_set1_pd(1.2), a2 = _mm512_set1_pd(1.3), a3 = _mm512_set1_pd(1.4);
  for (auto _ : state) {
    asm volatile("" : "+v"(a0), "+v"(a1), "+v"(a2), "+v"(a3));
    __m512d b0 = op(a0, a1), b1 = op(a1, a2), b2 = op(a2, a3), b3 = op(a3, a0);
    asm volatile("" : "+v"(b0), "+v"(b1), "+v"(b2), "+v"(b3));
  }
  state.SetItemsProcessed(4 * state.iterations());  // instructions
}

void BM_Sqrt(benchmark::State& s) { Run(s, [](__m512d a, __m512d) { return _mm512_sqrt_pd(a); }); }
void BM_Div(benchmark::State& s) { Run(s, [](__m512d a, __m512d b) { return _mm512_div_pd(a, b); }); }
void BM_Fma(benchmark::State& s) { Run(s, [](__m512d a, __m512d b) { return _mm512_fmadd_pd(a, b, a); }); }
void BM_Rsqrt14(benchmark::State& s) { Run(s, [](__m512d a, __m512d) { return _mm512_rsqrt14_pd(a); }); }

// Gathers of 8 doubles at fixed, spread indices of a 512 kB table (L1/L2 hits).
void BM_Gather(benchmark::State& state) {
  std::vector<double> table(1 << 16, 1.0);
  __m256i idx = _mm256_setr_epi32(1, 500, 77, 9000, 123, 4000, 60000, 33);
  const double* base = table.data();
  for (auto _ : state) {
    asm volatile("" : "+v"(idx));
    __m512d q0 = _mm512_i32gather_pd(idx, base, 8), q1 = _mm512_i32gather_pd(idx, base + 1, 8);
    __m512d q2 = _mm512_i32gather_pd(idx, base + 2, 8), q3 = _mm512_i32gather_pd(idx, base + 3, 8);
    asm volatile("" : "+v"(q0), "+v"(q1), "+v"(q2), "+v"(q3));
  }
  state.SetItemsProcessed(4 * state.iterations());
}

}  // namespace

BENCHMARK(BM_Sqrt);
BENCHMARK(BM_Div);
BENCHMARK(BM_Fma);
BENCHMARK(BM_Rsqrt14);
BENCHMARK(BM_Gather);
#endif

BENCHMARK_MAIN();
