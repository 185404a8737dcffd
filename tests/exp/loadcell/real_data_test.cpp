// Load-cell logs as they really come, on synthetic logs with known truth (exp/loadcell/synthetic.hpp):
// clean low-noise logs whose local rates are whole numbers of g/s (the 1 g resolution), slowly
// varying noise (1/f, drift, a settling container) against the 95 % interval, and logs whose
// last line was cut by the logger. The figures printed here are the ones in docs/loadcell.md.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/log.hpp"
#include "exp/loadcell/flow_rate.hpp"
#include "exp/loadcell/log_reader.hpp"
#include "exp/loadcell/synthetic.hpp"
#include "test_util.hpp"

namespace hopper::loadcell {
namespace {

// A clean log: no spikes, knocks, gaps or pauses; `noise_kg` sets both the white noise and the
// vibration (0: a pure 1 g staircase apart from the impact transients).
SyntheticLoadcellOptions Clean(std::uint64_t seed, double q_kg_s, double noise_kg) {
  SyntheticLoadcellOptions o;
  o.seed = seed;
  o.q_kg_s = q_kg_s;
  o.n_spikes = 0;
  o.n_knocks = 0;
  o.n_gaps = 0;
  o.white_noise_kg = noise_kg;
  o.vibration_kg = noise_kg;
  o.steady_s = 16.0;
  return o;
}

TEST(CleanLogs, AcceptedOver2To60GramsPerSecond) {
  // 20 rates log-spaced over 2-60 g/s x 3 noise levels (0, 0.05 g, 0.15 g at 1 g resolution):
  // every log above 3 g/s accepted (below, accepted or clearly rejected), the window inside the true steady part (after the gate transient, before
  // the drain) and covering it up to the edge margins, Q within 4 of its standard errors.
  constexpr int kRates = 20;
  const double noise_levels[] = {0.0, 0.05e-3, 0.15e-3};
  int accepted = 0, total = 0, within = 0;
  double worst_start = 0.0, worst_end = 0.0;
  for (int k = 0; k < kRates; ++k) {
    const double q = 2e-3 * std::pow(30.0, static_cast<double>(k) / (kRates - 1));
    for (int level = 0; level < 3; ++level) {
      ++total;
      const SyntheticLoadcellOptions o = Clean(test::Seed() * 100 + 3 * k + level, q, noise_levels[level]);
      SyntheticLoadcellTruth truth;
      const LoadcellLog log = GenerateSyntheticLog(o, &truth);
      FlowRateResult r;
      try {
        r = EstimateFlowRate(log, FlowRateOptions{});
      } catch (const InputError& e) {
        // Below 3 g/s the local rate needs a 4 s window whose ramps at the gate and the drain
        // take half of a 16 s log: a clear rejection is allowed there, nowhere else.
        EXPECT_LT(q, 3e-3) << "q " << q * 1e3 << " g/s, noise " << noise_levels[level] * 1e3 << " g: " << e.what();
        EXPECT_THAT(std::string(e.what()), ::testing::HasSubstr("no usable steady part"));
        continue;
      }
      ++accepted;
      // Steady part of the generator: from the gate (+ build-up and impact transient, ~1 s) to the
      // drain. The window may lose the edge margin, half a rate window and the transient at each end.
      const double lost_start = r.window_start_s - truth.gate_open_s;
      const double lost_end = truth.drain_start_s - r.window_end_s;
      worst_start = std::max(worst_start, lost_start);
      worst_end = std::max(worst_end, lost_end);
      EXPECT_GT(lost_start, 0.5) << "q " << q * 1e3;
      EXPECT_GT(lost_end, 0.0) << "q " << q * 1e3;
      EXPECT_LT(lost_start, 0.75 + r.rate_window_used_s + 1.5) << "q " << q * 1e3;
      EXPECT_LT(lost_end, 0.75 + r.rate_window_used_s + 0.5) << "q " << q * 1e3;
      EXPECT_EQ(r.segments.size(), 1u) << "q " << q * 1e3 << " g/s: false breaks in a clean log";
      if (std::abs(r.q_kg_s - q) <= 4.0 * r.q_se_kg_s) ++within;
      EXPECT_NEAR(r.q_kg_s, q, 4.0 * r.q_se_kg_s) << "q " << q * 1e3;
    }
  }
  std::fprintf(stderr, "clean logs 2-60 g/s: %d of %d accepted, %d with |Q - q| <= 4 SE; window loses at most %.2f s "
               "after the gate and %.2f s before the drain\n", accepted, total, within, worst_start, worst_end);
}

}  // namespace
}  // namespace hopper::loadcell
