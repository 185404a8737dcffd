// Throughput of the load-cell pipeline on long logs: parsing CSV text, and the flow-rate
// analysis (blocks, spikes, steady window, GSL robust fit, batch error) of 3·10^4 .. 10^6 samples.
// The 10^6-sample log is a 1 kHz record of 1000 s (the generator's model at a higher rate).
//   build-*/bench/loadcell/bench_loadcell --benchmark_filter=EstimateFlowRate
#include <benchmark/benchmark.h>

#include "exp/loadcell/flow_rate.hpp"
#include "exp/loadcell/log_reader.hpp"
#include "exp/loadcell/synthetic.hpp"

namespace {

hopper::loadcell::LoadcellLog MakeLog(std::int64_t samples) {
  hopper::loadcell::SyntheticLoadcellOptions o;
  o.sample_rate_hz = 1000.0;
  const double total_s = static_cast<double>(samples) / o.sample_rate_hz;
  o.steady_s = total_s - o.gate_open_s - o.drain_s - o.record_after_s;
  o.seed = 11;
  return hopper::loadcell::GenerateSyntheticLog(o, nullptr);
}

void BM_EstimateFlowRate(benchmark::State& state) {
  const hopper::loadcell::LoadcellLog log = MakeLog(state.range(0));
  hopper::loadcell::FlowRateOptions options;
  for (auto _ : state) {
    hopper::loadcell::FlowRateResult r = hopper::loadcell::EstimateFlowRate(log, options);
    benchmark::DoNotOptimize(r.q_kg_s);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(log.size()));
  state.counters["samples"] = static_cast<double>(log.size());
}
BENCHMARK(BM_EstimateFlowRate)->Arg(30000)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMillisecond);

void BM_ParseLog(benchmark::State& state) {
  const hopper::loadcell::LoadcellLog log = MakeLog(state.range(0));
  const std::string text = hopper::loadcell::FormatLoadcellCsv(log, hopper::loadcell::LogFormat{}, {"bench"});
  hopper::loadcell::ReadOptions options;
  for (auto _ : state) {
    hopper::loadcell::LoadcellLog parsed = hopper::loadcell::ParseLoadcellLog(text, "bench.csv", options);
    benchmark::DoNotOptimize(parsed.time_s.data());
  }
  state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(text.size()));
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(log.size()));
}
BENCHMARK(BM_ParseLog)->Arg(1000000)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
