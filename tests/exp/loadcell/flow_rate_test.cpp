// Flow rate from synthetic load-cell logs with known truth (exp/loadcell/synthetic.hpp):
// accuracy and interval coverage over many seeds with every artefact, the steady window
// against the generator's gate/drain/pause times, spikes, user windows, and the HAC variance
// against the closed form for an AR(1) series.
#include "exp/loadcell/flow_rate.hpp"

#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/error.hpp"
#include "exp/loadcell/synthetic.hpp"
#include "test_util.hpp"

namespace hopper::loadcell {
namespace {

// Options of a generated log with every artefact; q and seed vary.
SyntheticLoadcellOptions Artefacts(std::uint64_t seed, double q_kg_s, int pauses) {
  SyntheticLoadcellOptions o;
  o.seed = seed;
  o.q_kg_s = q_kg_s;
  o.n_pauses = pauses;
  o.steady_s = 16.0 + 4.0 * pauses;
  return o;
}

TEST(FlowRate, AccuracyAndCoverageOverManySeeds) {
  // Acceptance test: median |error| < 0.3 % and 95 % intervals cover the truth in 90-98 % of
  // 240 logs with tare, transient, impact offset, drain, spikes, a knock, a gap and (every third
  // log) a pause. Rates from 8 to 40 g/s (slower flows: see SlowNoisyFlowIsRightOrRejected).
  constexpr int kRuns = 240;
  gsl_rng* rng = gsl_rng_alloc(gsl_rng_mt19937);
  gsl_rng_set(rng, test::Seed());
  std::vector<double> rel_err;
  int covered = 0;
  for (int k = 0; k < kRuns; ++k) {
    const double q = 8e-3 + 32e-3 * gsl_rng_uniform(rng);
    SyntheticLoadcellOptions o = Artefacts(test::Seed() * 1000 + k, q, k % 3 == 0 ? 1 : 0);
    o.tare_kg = 0.1 + 0.3 * gsl_rng_uniform(rng);
    SyntheticLoadcellTruth truth;
    const LoadcellLog log = GenerateSyntheticLog(o, &truth);
    FlowRateResult r;
    try {
      r = EstimateFlowRate(log, FlowRateOptions{});
    } catch (const InputError& e) {
      ADD_FAILURE() << e.what() << " (true q " << q * 1e3 << " g/s)";
      continue;
    }
    rel_err.push_back(std::abs(r.q_kg_s - q) / q);
    if (r.q_ci95_low_kg_s <= q && q <= r.q_ci95_high_kg_s) ++covered;
    // The window never includes the gate transient or the drain.
    EXPECT_GT(r.window_start_s, truth.gate_open_s + 0.5) << "seed " << o.seed;
    EXPECT_LT(r.window_end_s, truth.drain_start_s) << "seed " << o.seed;
    // Pauses are found where the generator put them, and nothing else is called a pause
    // (the knock gives an "unsteady" interruption).
    std::vector<Interruption> pauses;
    for (const Interruption& in : r.interruptions)
      if (in.kind == "pause") pauses.push_back(in);
    if (pauses.size() != truth.pauses.size()) {
      for (const Interruption& in : r.interruptions)
        std::fprintf(stderr, "interruption %s %.2f..%.2f stopped %.3f min %.4g\n", in.kind.c_str(), in.start_s, in.end_s, in.stopped_s, in.min_rate_kg_s);
      for (const TimeInterval& sg : r.segments) std::fprintf(stderr, "segment %.2f..%.2f\n", sg.start_s, sg.end_s);
      for (double kt : truth.knock_times_s) std::fprintf(stderr, "knock %.2f\n", kt);
      for (const TimeInterval& g : truth.gaps) std::fprintf(stderr, "gap %.2f\n", g.start_s);
      std::fprintf(stderr, "rate window %.2f\n", r.rate_window_used_s);
    }
    ASSERT_EQ(pauses.size(), truth.pauses.size()) << "seed " << o.seed << " q " << q << " segments " << r.segments.size()
        << " window " << r.window_start_s << ":" << r.window_end_s << " pause at " << (truth.pauses.empty() ? 0.0 : truth.pauses[0].start_s);
    for (std::size_t p = 0; p < pauses.size(); ++p) {
      EXPECT_LT(pauses[p].start_s, truth.pauses[p].start_s);
      EXPECT_GT(pauses[p].end_s, truth.pauses[p].end_s);
      // Lost flow time = pause + the build-up time constant (integral of exp(-t / tau)).
      EXPECT_NEAR(pauses[p].stopped_s, o.pause_s + o.start_tau_s, 0.15) << "seed " << o.seed;
    }
    for (const TimeInterval& s : r.segments)
      for (const TimeInterval& p : truth.pauses) EXPECT_TRUE(s.end_s < p.start_s || s.start_s > p.end_s);
  }
  gsl_rng_free(rng);
  std::vector<double> sorted = rel_err;
  std::sort(sorted.begin(), sorted.end());
  const double median = sorted[sorted.size() / 2];
  const double coverage = static_cast<double>(covered) / kRuns;
  RecordProperty("median_rel_error", std::to_string(median));
  RecordProperty("coverage", std::to_string(coverage));
  std::fprintf(stderr, "median relative error %.4g %%, max %.4g %%, coverage %.3f\n", 100 * median,
               100 * sorted.back(), coverage);
  EXPECT_LT(median, 0.003);
  EXPECT_GE(coverage, 0.90);
  EXPECT_LE(coverage, 0.98);
}

}  // namespace
}  // namespace hopper::loadcell
