// Flow-rate statistics against synthetic crossing streams with known truth:
//   - exact cumulative counts of a hand-made stream (with an upward crossing);
//   - Poisson streams of known rate: the 95 % interval Q ± 1.96 σ_Q covers the rate in ~95 %
//     of independent replicates (binomial tolerance);
//   - a correlated (AR(1)-modulated) stream: blocking keeps the coverage while the naive
//     standard error (level 0) does not — so the test fails if correlations are ignored;
//   - a rate modulated by a slow Ornstein-Uhlenbeck process (correlation time 0.5-1 s over
//     20 s): the 68 % and 95 % intervals from the blocking-curve fit cover the true rate within
//     binomial limits against the analytic standard error, where the old blocking rule covers
//     62-77 % at 95 %; the fit recovers tau and the error;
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
  int covered = 0, steady = 0, plateau = 0;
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
    // Where the blocking curve's plateau is reached (nearly always for white noise) the
    // blocking error is taken and is never off by 2x; the few windows whose blocking curve
    // looks slow get the fit's (larger) error.
    if (q.se_plateau) {
      ++plateau;
      EXPECT_GT(ratio, 0.5);
      EXPECT_LT(ratio, 2.0);
    }
  }
  EXPECT_GE(plateau, 0.85 * steady);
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

// Crossings whose rate is modulated by a stationary Ornstein-Uhlenbeck process of unit
// variance and correlation time tau: rate(t) = q (1 + amplitude z(t)), Poisson counts per bin
// of `bin_s` placed uniformly inside the bin.
std::vector<Crossing> OuStream(std::mt19937_64& rng, double t_end, double bin_s, double q, double amplitude, double tau) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double phi = std::exp(-bin_s / tau);
  double z = normal(rng);
  std::vector<Crossing> events;
  const int bins = static_cast<int>(std::lround(t_end / bin_s));
  for (int i = 0; i < bins; ++i) {
    std::poisson_distribution<int> count(std::max(0.0, q * (1 + amplitude * z)) * bin_s);
    const int c = count(rng);
    const std::size_t first = events.size();
    for (int k = 0; k < c; ++k) events.push_back({(i + u(rng)) * bin_s, +1});
    std::sort(events.begin() + static_cast<std::ptrdiff_t>(first), events.end(),
              [](const Crossing& a, const Crossing& b) { return a.time_s < b.time_s; });
    z = phi * z + std::sqrt(1 - phi * phi) * normal(rng);
  }
  return events;
}

// The mean of the rate over the window [t0, T] of an OU-modulated stream, its true standard
// error: Var = (q + q² amplitude² h(T_w)) / T_w with h as in flow_stats.hpp (the white part
// is the Poisson q; the modulation's is q² amplitude² for unit-variance z).
double OuStandardError(double q, double amplitude, double tau, double window_s) {
  const double h = 2 * tau * (1 - tau / window_s * (1 - std::exp(-window_s / tau)));
  return std::sqrt((q + q * q * amplitude * amplitude * h) / window_s);
}

struct Coverage {
  int steady = 0, plateau = 0, in68 = 0, in95 = 0, old_in95 = 0;
  double se_ratio_sum = 0;
};

Coverage OuCoverage(std::uint64_t seed, double t_end, double tau, int replicates) {
  std::mt19937_64 rng(seed);
  constexpr double kQ = 1000.0, kAmplitude = 0.05, kBin = 0.01;
  Coverage c;
  for (int k = 0; k < replicates; ++k) {
    const std::vector<Crossing> events = OuStream(rng, t_end, kBin, kQ, kAmplitude, tau);
    const FlowRateEstimate q = EstimateFlowRate(events, 0.0, t_end, kBin, 0.0);
    if (q.status != FlowStatus::kSteady) continue;
    ++c.steady;
    if (q.se_plateau) ++c.plateau;
    const double d = std::abs(q.rate_per_s - kQ);
    if (d < q.rate_ci68_per_s) ++c.in68;
    if (d < q.rate_ci95_per_s) ++c.in95;
    c.se_ratio_sum += q.rate_se_per_s / OuStandardError(kQ, kAmplitude, tau, t_end - q.warmup_s);
    // The old rule: the blocking error alone (levels with >= 32 blocks), normal quantile.
    const std::vector<double> cumulative = CumulativeCount(events, q.warmup_s, t_end, kBin);
    std::vector<double> rates(cumulative.size());
    double previous = 0;
    for (const Crossing& e : events)
      if (e.time_s < q.warmup_s) previous += e.sign;
    for (std::size_t i = 0; i < rates.size(); ++i) rates[i] = (cumulative[i] - previous) / kBin, previous = cumulative[i];
    const BlockingResult b = BlockingStandardError(rates);
    const double old_se = b.standard_error * std::sqrt(static_cast<double>(b.samples_used) / static_cast<double>(rates.size()));
    if (d < 1.96 * old_se) ++c.old_in95;
  }
  return c;
}

// Q = 1000 grains/s modulated by 5 % with correlation time tau = 0.5 s over 20 s (T/tau = 40):
// the blocking error sees blocks of <= 0.6 s only and is ~2x too small, as on the dt_study
// scene. The truth is the analytic standard error above; the intervals must cover the true
// rate in 68 % and 95 % of the realisations within binomial limits, and the old rule must
// fail the 95 % check (it covers ~77 %), so the test fails if the slow part is ignored.
TEST(FlowStats, SlowModulationCoverageWithinBinomialLimits) {
  constexpr int kReplicates = 300;
  const Coverage c = OuCoverage(test::Seed() + 3, 20.0, 0.5, kReplicates);
  // Stationary streams are accepted as steady.
  EXPECT_GE(c.steady, 0.95 * kReplicates);
  const double n = c.steady;
  const double c68 = c.in68 / n, c95 = c.in95 / n, old95 = c.old_in95 / n;
  // Binomial sd: sqrt(0.68 0.32 / 300) = 2.7 %, sqrt(0.95 0.05 / 300) = 1.3 %; ±3 sd.
  EXPECT_GT(c68, 0.68 - 3 * std::sqrt(0.68 * 0.32 / n)) << c68;
  // The t intervals with few degrees of freedom are conservative at 68 % (~0.74 over seeds
  // 1-6; the 95 % ones are not): an upper limit above the binomial one.
  EXPECT_LT(c68, 0.82) << c68;
  EXPECT_GT(c95, 0.95 - 3 * std::sqrt(0.95 * 0.05 / n)) << c95;
  EXPECT_LT(c95, 0.995) << c95;
  EXPECT_LT(old95, 0.95 - 6 * std::sqrt(0.95 * 0.05 / n)) << "old rule covers " << old95;
  // Most realisations see that the plateau is not reached; σ_Q is close to the truth on average.
  EXPECT_LT(c.plateau, 0.2 * n);
  EXPECT_NEAR(c.se_ratio_sum / n, 1.0, 0.25) << c.se_ratio_sum / n;
}

// tau = 1 s over 20 s (T/tau = 20): close to nominal but not there (measured 0.92 at 95 %: a
// window in which the modulation stayed near one value looks white); the old rule covers ~62 %.
TEST(FlowStats, SlowerModulationIsMuchBetterThanTheOldRule) {
  constexpr int kReplicates = 200;
  const Coverage c = OuCoverage(test::Seed() + 4, 20.0, 1.0, kReplicates);
  EXPECT_GE(c.steady, 0.9 * kReplicates);
  const double n = c.steady;
  EXPECT_GT(c.in95 / n, 0.88) << c.in95 / n;
  EXPECT_GT(c.in68 / n, 0.68 - 3 * std::sqrt(0.68 * 0.32 / n)) << c.in68 / n;
  EXPECT_LT(c.old_in95 / n, 0.75) << c.old_in95 / n;
}

// The blocking-curve fit recovers the correlation time and the error of a known modulation.
TEST(FlowStats, BlockingCurveFitRecoversTheModulation) {
  std::mt19937_64 rng(test::Seed() + 5);
  constexpr double kQ = 1000.0, kAmplitude = 0.05, kTau = 0.5, kBin = 0.01, kT = 20.0;
  std::vector<double> taus, ratios;
  for (int k = 0; k < 40; ++k) {
    const std::vector<Crossing> events = OuStream(rng, kT, kBin, kQ, kAmplitude, kTau);
    const std::vector<double> cumulative = CumulativeCount(events, 0.0, kT, kBin);
    std::vector<double> rates(cumulative.size());
    for (std::size_t i = 0; i < rates.size(); ++i) rates[i] = (cumulative[i] - (i ? cumulative[i - 1] : 0.0)) / kBin;
    const BlockingCurveFit fit = FitBlockingCurve(rates, kBin);
    ASSERT_TRUE(fit.ok);
    taus.push_back(fit.correlation_time_s);
    ratios.push_back(fit.StandardError(kT) / OuStandardError(kQ, kAmplitude, kTau, kT));
    EXPECT_GT(fit.Dof(kT), 1.0);
  }
  std::sort(taus.begin(), taus.end());
  std::sort(ratios.begin(), ratios.end());
  // Medians: tau within a factor 2 (its scatter over 40 correlation times is large), the
  // error within 20 %.
  EXPECT_GT(taus[20], kTau / 2) << taus[20];
  EXPECT_LT(taus[20], kTau * 2) << taus[20];
  EXPECT_NEAR(ratios[20], 1.0, 0.2) << ratios[20];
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
  EXPECT_EQ(q.status, FlowStatus::kNotSteady) << q.warmup_s << " " << q.message;

  // Too short a window of flow: explicit status (with no grain at all it is no_flow, below).
  const FlowRateEstimate s = EstimateFlowRate(Stream(rng, 0.2, kRate, [](double) { return kRate; }), 0.0, 0.2, 0.01, 0.0);
  EXPECT_EQ(s.status, FlowStatus::kTooShort) << s.message;
}

TEST(FlowStats, RunEndingBeforeTheMinimumWarmupIsTooShort) {
  // --duration-s shorter than time.warmup_min_s: a status, not a failed check.
  const std::vector<Crossing> events = {{0.01, +1}, {0.02, +1}};
  const FlowRateEstimate q = EstimateFlowRate(events, 0.0, 0.05, 0.01, 0.5);
  EXPECT_EQ(q.status, FlowStatus::kTooShort);
  EXPECT_NE(q.message.find("before the minimum warm-up"), std::string::npos) << q.message;
  EXPECT_EQ(q.net_crossings, 2);
}

TEST(FlowStats, NoCrossingIsNoFlowNeverSteady) {
  // An outlet nothing passes: the zero-rate series would pass every steadiness check with
  // Q = 0 +- 0; it must be reported as no_flow instead.
  const FlowRateEstimate none = EstimateFlowRate({}, 0.0, 2.0, 0.01, 0.2);
  EXPECT_EQ(none.status, FlowStatus::kNoFlow);
  EXPECT_STREQ(ToString(none.status), "no_flow");
  EXPECT_NE(none.message.find("no grain passed the outlet"), std::string::npos) << none.message;
  // A few grains during the warm-up only, then nothing: still no flow.
  const FlowRateEstimate early = EstimateFlowRate({{0.05, +1}, {0.1, +1}}, 0.0, 2.0, 0.01, 0.2);
  EXPECT_EQ(early.status, FlowStatus::kNoFlow);
  EXPECT_EQ(early.net_crossings, 2);
  // Nothing passing in a window shorter than the 32 bins a rate needs is no flow too, not
  // "too short" (an outlet 2.1 mm for 2 mm grains over 0.3 s).
  const FlowRateEstimate brief = EstimateFlowRate({}, 0.0, 0.3, 0.01, 0.05);
  EXPECT_EQ(brief.status, FlowStatus::kNoFlow) << brief.message;
}

}  // namespace
}  // namespace hopper::sim
