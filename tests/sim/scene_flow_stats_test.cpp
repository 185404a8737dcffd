// Flow-rate statistics against synthetic crossing streams with known truth:
//   - exact cumulative counts of a hand-made stream (with an upward crossing);
//   - Poisson streams of known rate: the 95 % interval Q ± 1.96 σ_Q covers the rate in ~95 %
//     of independent replicates (binomial tolerance);
//   - a correlated (AR(1)-modulated) stream: blocking keeps the coverage while the naive
//     standard error (level 0) does not — so the test fails if correlations are ignored;
//   - a ramp-up then constant rate: the detected warm-up ends near the end of the ramp, and a
//     stream still drifting is reported not steady.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "sim/scene/flow_stats.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

// Poisson stream of rate `rate(t)` (thinning of a homogeneous stream of rate rate_max).
template <typename RateFn>
std::vector<Crossing> Stream(std::mt19937_64& rng, double t_end, double rate_max, RateFn rate) {
  std::exponential_distribution<double> gap(rate_max);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Crossing> events;
  for (double t = gap(rng); t < t_end; t += gap(rng))
    if (u(rng) * rate_max < rate(t)) events.push_back({t, +1});
  return events;
}

TEST(FlowStats, CumulativeCountIsExact) {
  const std::vector<Crossing> events = {{0.05, +1}, {0.15, +1}, {0.16, -1}, {0.17, +1}, {0.35, +1}, {0.95, +1}};
  const std::vector<double> c = CumulativeCount(events, 0.1, 0.5, 0.1);
  ASSERT_EQ(c.size(), 4u);
  EXPECT_EQ(c[0], 2);  // 1 before t_begin + (+1 −1 +1)
  EXPECT_EQ(c[1], 2);
  EXPECT_EQ(c[2], 3);
  EXPECT_EQ(c[3], 3);
}

TEST(FlowStats, PoissonCoverageAtTheRightRate) {
  std::mt19937_64 rng(test::Seed());
  constexpr double kRate = 400.0, kT = 10.0;
  constexpr int kReplicates = 300;
  int covered = 0, steady = 0;
  double sum = 0, se_ratio_sum = 0;
  for (int k = 0; k < kReplicates; ++k) {
    const auto events = Stream(rng, kT, kRate, [](double) { return kRate; });
    const FlowRateEstimate q = EstimateFlowRate(events, 0.0, kT, 0.01, 0.0);
    if (q.status != FlowStatus::kSteady) continue;
    ++steady;
    sum += q.rate_per_s;
    if (std::abs(q.rate_per_s - kRate) < 1.96 * q.rate_se_per_s) ++covered;
    // σ_Q of a Poisson count over the window T_w is sqrt(λ / T_w): on average, and never off by 2×.
    const double ratio = q.rate_se_per_s / std::sqrt(kRate / (kT - q.warmup_s));
    se_ratio_sum += ratio;
    EXPECT_GT(ratio, 0.5);
    EXPECT_LT(ratio, 2.0);
  }
  // The conservative plateau rule (max of three levels) inflates σ_Q a little for white noise.
  EXPECT_NEAR(se_ratio_sum / steady, 1.05, 0.1);
  // A stationary stream is almost always accepted as steady (MSER finds an interior minimum).
  EXPECT_GE(steady, 0.9 * kReplicates);
  const double coverage = static_cast<double>(covered) / steady;
  // Binomial: sd of the coverage is sqrt(0.95 0.05 / 300) = 1.3 %; ±4 sd.
  EXPECT_GT(coverage, 0.90) << coverage;
  EXPECT_LT(coverage, 0.995) << coverage;
  EXPECT_NEAR(sum / steady, kRate, 4 * std::sqrt(kRate / kT / steady) * 1.5);
}

TEST(FlowStats, BlockingCoversCorrelatedStreamWhereNaiveErrorFails) {
  std::mt19937_64 rng(test::Seed() + 1);
  std::normal_distribution<double> normal(0.0, 1.0);
  constexpr double kRate = 400.0, kBin = 0.01, kPhi = 0.95, kAmplitude = 0.3;
  constexpr int kBins = 4096, kReplicates = 200;
  int covered = 0, naive_covered = 0;
  for (int k = 0; k < kReplicates; ++k) {
    // Rate modulated by a stationary AR(1) process of unit variance (correlation time ~20 bins).
    std::vector<double> z(kBins);
    z[0] = normal(rng);
    for (int i = 1; i < kBins; ++i) z[i] = kPhi * z[i - 1] + std::sqrt(1 - kPhi * kPhi) * normal(rng);
    std::vector<double> rates(kBins);
    for (int i = 0; i < kBins; ++i) {
      std::poisson_distribution<int> count(std::max(0.0, kRate * (1 + kAmplitude * z[i])) * kBin);
      rates[i] = count(rng) / kBin;
    }
    const BlockingResult b = BlockingStandardError(rates);
    if (std::abs(b.mean - kRate) < 1.96 * b.standard_error) ++covered;
    if (std::abs(b.mean - kRate) < 1.96 * b.naive_standard_error) ++naive_covered;
    EXPECT_GT(b.level, 2);  // blocks longer than the correlation time were needed
  }
  const double coverage = static_cast<double>(covered) / kReplicates;
  const double naive = static_cast<double>(naive_covered) / kReplicates;
  // Measured ≈ 0.89 (blocking is still slightly optimistic at a correlation time of 0.5 % of
  // the series); 200 replicates give sd ≈ 2 %, so 0.84 is a 2.5 sd margin.
  EXPECT_GT(coverage, 0.84) << coverage;
  EXPECT_LT(naive, 0.75) << naive;  // about 45 % for these parameters
}

TEST(FlowStats, WarmupDetectedAtTheEndOfTheRamp) {
  std::mt19937_64 rng(test::Seed() + 2);
  constexpr double kRate = 500.0, kRamp = 1.0, kT = 10.0;
  int detected = 0;
  std::vector<double> warmups;
  for (int k = 0; k < 20; ++k) {
    const auto events = Stream(rng, kT, kRate, [](double t) { return t < kRamp ? kRate * t / kRamp : kRate; });
    const FlowRateEstimate q = EstimateFlowRate(events, 0.0, kT, 0.01, 0.0);
    ASSERT_EQ(q.status, FlowStatus::kSteady) << q.message;
    // The ramp's last part is within noise of the plateau: MSER may stop a little early or cut a
    // little of the plateau; never far off, and the median near the end of the ramp.
    EXPECT_GT(q.warmup_s, 0.3);
    EXPECT_LT(q.warmup_s, 3.0);
    warmups.push_back(q.warmup_s);
    if (std::abs(q.rate_per_s - kRate) < 3 * q.rate_se_per_s) ++detected;
  }
  EXPECT_GE(detected, 19);
  std::sort(warmups.begin(), warmups.end());
  EXPECT_GT(warmups[10], 0.6);
  EXPECT_LT(warmups[10], 1.6);

  // A rate that keeps growing is not steady: no Q is given.
  const auto drifting = Stream(rng, kT, 2 * kRate, [](double t) { return kRate * (0.2 + t / kT); });
  const FlowRateEstimate q = EstimateFlowRate(drifting, 0.0, kT, 0.01, 0.0);
  EXPECT_EQ(q.status, FlowStatus::kNotSteady) << q.warmup_s;

  // Too short a window: explicit status.
  const FlowRateEstimate s = EstimateFlowRate({}, 0.0, 0.2, 0.01, 0.0);
  EXPECT_EQ(s.status, FlowStatus::kTooShort);
}

TEST(FlowStats, RunEndingBeforeTheMinimumWarmupIsTooShort) {
  // --duration-s shorter than time.warmup_min_s: a status, not a failed check.
  const std::vector<Crossing> events = {{0.01, +1}, {0.02, +1}};
  const FlowRateEstimate q = EstimateFlowRate(events, 0.0, 0.05, 0.01, 0.5);
  EXPECT_EQ(q.status, FlowStatus::kTooShort);
  EXPECT_NE(q.message.find("before the minimum warm-up"), std::string::npos) << q.message;
  EXPECT_EQ(q.net_crossings, 2);
}

}  // namespace
}  // namespace hopper::sim
