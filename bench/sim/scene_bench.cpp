// Google Benchmark of the hopper scene layer: steps of a filled hopper with the flow observers
// attached (particle-steps/s as the items-per-second counter), and the cost of the statistics.
// `hopper bench` is the user-facing benchmark (docs/performance.md); this binary isolates the
// scene-layer pieces:  build/bench/sim/scene_bench --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <random>

#include "sim/scene/filling.hpp"
#include "sim/scene/flow_stats.hpp"
#include "sim/scene/observers.hpp"
#include "sim/scene/scene.hpp"

namespace hopper::sim {
namespace {

Scene BenchScene(double width_mm, double fill_mm) {
  Scene s = ParseScene(fmt::format("[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 18\nwidth_mm = {}\nfill_height_mm = {}\n[time]\nstep_s = 1e-6\n"
                                   "[fill]\nlattice_gap = 0.01\njitter = 0.0\n",
                                   width_mm, fill_mm),
                       "bench.toml");
  return s;
}

// Hopper steps with FlowCounter + Reinjector, threads = range(1); the pile is the compact lattice
// after 2000 untimed steps (as in `hopper bench`).
void BM_HopperSteps(benchmark::State& state) {
  const Scene scene = BenchScene(78, static_cast<double>(state.range(0)));
  const SolverOptions options = MakeSolverOptions(scene, static_cast<int>(state.range(1)), false);
  FillReport fill;
  Solver solver(FillHopper(scene, options, &fill, true), options);
  FlowCounter counter(scene, options.time_step_s);
  Reinjector reinjector(scene, options.time_step_s);
  solver.AddObserver(&counter);
  solver.AddObserver(&reinjector);
  solver.Run(2000);
  for (auto _ : state) {
    const StepStatus s = solver.Step();
    if (!s.ok()) state.SkipWithError(s.message.c_str());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(solver.particles().size()));
  state.counters["grains"] = static_cast<double>(solver.particles().size());
}
BENCHMARK(BM_HopperSteps)->Args({148, 1})->Args({148, 2})->Args({400, 1})->Args({400, 2})->Unit(benchmark::kMillisecond);

// Q ± σ_Q from 10 s of Poisson crossings at 500 /s (blocking + MSER + drift check).
void BM_EstimateFlowRate(benchmark::State& state) {
  std::mt19937_64 rng(1);
  std::exponential_distribution<double> gap(500.0);
  std::vector<Crossing> events;
  for (double t = gap(rng); t < 10.0; t += gap(rng)) events.push_back({t, +1});
  for (auto _ : state) benchmark::DoNotOptimize(EstimateFlowRate(events, 0.0, 10.0, 0.01, 0.5));
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(events.size()));
}
BENCHMARK(BM_EstimateFlowRate);

}  // namespace
}  // namespace hopper::sim

BENCHMARK_MAIN();
