// Throughput of the DEM engine (particle-steps per second): a dense packing of N steel beads
// (d = 2 mm, E = 1 GPa, ν = 0.3, e = 0.9, μ = μ_w = 0.5) on a triangular lattice compressed by
// 0.02 % (every grain touches its six neighbours) with random velocities of 0.05 m/s, in a box of
// four walls under the in-plane gravity of the inclined hopper (2.536 m/s²), dt = 1e-6 s: a dense,
// agitated packing with ~6 contacts per grain, the worst case of a dense hopper flow.
//   build-engine/bench/sim/engine_bench --benchmark_counters_tabular=true
// The counter "particle_steps_per_s" is the figure quoted in docs/model.md.
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

#include "sim/solver.hpp"

namespace {

hopper::sim::Solver MakeDensePacking(int n, int threads, bool plate) {
  using namespace hopper::sim;
  const double r = 1e-3, d = 2.0 * r, gap = 0.9998 * d;
  const int columns = static_cast<int>(std::sqrt(n * 1.5));
  const int rows = (n + columns - 1) / columns;
  const double dy = gap * std::sqrt(3.0) / 2.0;
  // walls touch the lattice: left/right at the outermost centres ± r, bottom under the first row
  const double x_left = r - 0.0002 * r, width = x_left + (columns - 0.5) * gap + r;
  const double height = r + rows * dy + 4.0 * d;
  World world;
  std::mt19937_64 rng(12345);
  std::normal_distribution<double> v(0.0, 0.05);
  for (int k = 0; k < n; ++k) {
    const int row = k / columns, col = k % columns;
    const double x = x_left + gap * (col + 0.5 * (row % 2));
    const double y = r - 0.0002 * r + row * dy;
    world.particles.Add(x, y, r, 7800.0, v(rng), v(rng));
  }
  world.walls = {{0, 0, width, 0}, {0, 0, 0, height}, {width, 0, width, height}, {0, height, width, height}};
  SolverOptions o;
  o.time_step_s = 1e-6;
  o.gravity_y_m_s2 = -2.536;
  o.threads = threads;
  o.domain = {-0.01, width + 0.01, -0.01, height + 0.01};
  o.max_overlap_fraction = 0.2;
  if (plate) {
    o.plate.enabled = true;
    o.plate.mu_p = 0.1;
    o.plate.normal_accel_m_s2 = 9.466;
  }
  return Solver(std::move(world), o);
}

void BM_DenseStep(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  hopper::sim::Solver solver = MakeDensePacking(n, threads, state.range(2) != 0);
  for (int k = 0; k < 200; ++k) solver.Step();  // warm-up: first rebuilds, caches
  const std::int64_t rebuilds0 = solver.rebuild_count();
  std::int64_t steps = 0;
  for (auto _ : state) {
    hopper::sim::StepStatus s = solver.Step();
    if (!s.ok()) state.SkipWithError(s.message.c_str());
    ++steps;
  }
  state.counters["particle_steps_per_s"] =
      benchmark::Counter(static_cast<double>(steps) * n, benchmark::Counter::kIsRate);
  state.counters["rebuilds_per_1000_steps"] = 1000.0 * (solver.rebuild_count() - rebuilds0) / std::max<std::int64_t>(steps, 1);
  state.counters["contacts_per_grain"] = 0.0;
  {
    const std::vector<int> c = solver.ContactsPerGrain();
    double sum = 0.0;
    for (int v : c) sum += v;
    state.counters["contacts_per_grain"] = sum / n;
  }
}

}  // namespace

BENCHMARK(BM_DenseStep)
    ->ArgNames({"N", "threads", "plate"})
    ->Args({2500, 1, 0})
    ->Args({2500, 2, 0})
    ->Args({8000, 1, 0})
    ->Args({8000, 2, 0})
    ->Args({8000, 2, 1})
    ->Args({11000, 1, 0})
    ->Args({11000, 2, 0})
    ->Args({100000, 1, 0})
    ->Args({100000, 2, 0})
    ->Unit(benchmark::kMicrosecond)
    ->MinTime(2.0)
    ->UseRealTime();

BENCHMARK_MAIN();
