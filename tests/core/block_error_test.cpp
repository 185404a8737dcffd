// The blocking standard error (core/block_error.hpp) against the exact variance of the mean of
// an AR(1) series, once for every user (sim outlet rate, video outlet rate, outlet profiles):
// one series within its sampling spread, and an ensemble unbiased and covering, while the
// naive sigma/sqrt(n) and the largest estimate over all levels fail the same checks.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "core/block_error.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

// Block standard error against the closed form for AR(1) x_{i+1} = rho x_i + sqrt(1 - rho^2) e_i
// of unit variance (rho = 0: white noise), started from its stationary law:
//   Var(mean of b consecutive values) = V(b) = [(1 + rho)/(1 - rho) - 2 rho (1 - rho^b) / (b (1 - rho)^2)] / b,
// the true standard error of the mean of n values being sqrt(V(n)). The estimate from m blocks
// of length B (m B = n) has the expectation E_B^2 = (V(B) - V(n)) / (m - 1) (the subtracted mean
// takes V(n) from every block; for white noise E_B = 1/sqrt(n) for every B) and, the block
// means being nearly independent Gaussians, a relative spread 1/sqrt(2 (m - 1)) (chi-squared
// with m - 1 degrees of freedom).
double Ar1MeanVariance(double b, double rho) {
  return ((1.0 + rho) / (1.0 - rho) - 2.0 * rho * (1.0 - std::pow(rho, b)) / (b * (1.0 - rho) * (1.0 - rho))) / b;
}

std::vector<double> Ar1Series(int n, double rho, std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> x(n);
  double v = normal(rng);  // stationary start
  for (int i = 0; i < n; ++i) {
    x[i] = v;
    v = rho * v + std::sqrt(1.0 - rho * rho) * normal(rng);
  }
  return x;
}

// sigma / sqrt(n) ignoring correlations: deliberately wrong on correlated series.
double NaiveStandardError(const std::vector<double>& x) {
  const double n = static_cast<double>(x.size());
  double mean = 0.0, var = 0.0;
  for (double v : x) mean += v / n;
  for (double v : x) var += (v - mean) * (v - mean) / (n - 1.0);
  return std::sqrt(var / n);
}

// The former estimator, deliberately wrong: the largest block estimate of all levels down to 8
// blocks (the few-block levels, relative spread up to 27 %, dominate the maximum).
double MaxOverLevelsStandardError(const std::vector<double>& x) {
  std::vector<double> v = x;
  double best = 0.0;
  while (v.size() >= 8) {
    best = std::max(best, NaiveStandardError(v));
    std::vector<double> half(v.size() / 2);
    for (std::size_t i = 0; i < half.size(); ++i) half[i] = 0.5 * (v[2 * i] + v[2 * i + 1]);
    v.swap(half);
  }
  return best;
}

// One series: the estimate `se` claimed for block length `block` must (1) come from a block
// long enough that its expectation E_B is within 10 % of the true standard error (the bias of
// the block choice), (2) use m >= 32 blocks (spread <= 13 %), and (3) lie within 4 relative
// spreads 1/sqrt(2 (m - 1)) of E_B (its sampling error; two-sided 6e-5 for a Gaussian).
::testing::AssertionResult ConsistentWithAr1(double se, int block, int n, double rho) {
  const double truth = std::sqrt(Ar1MeanVariance(n, rho));
  const double m = static_cast<double>(n / std::max(block, 1));
  const double expected = std::sqrt((Ar1MeanVariance(block, rho) - Ar1MeanVariance(n, rho)) / (m - 1.0));
  const double spread = 1.0 / std::sqrt(2.0 * (m - 1.0));
  if (!(std::abs(expected / truth - 1.0) <= 0.10))
    return ::testing::AssertionFailure() << "block " << block << ": E_B = " << expected << " vs true " << truth;
  if (!(m >= 32.0)) return ::testing::AssertionFailure() << "only " << m << " blocks of " << block;
  if (!(std::abs(se / expected - 1.0) <= 4.0 * spread))
    return ::testing::AssertionFailure() << "se " << se << " vs E_B " << expected << " +- " << spread * expected
                                         << " (block " << block << ", true " << truth << ")";
  return ::testing::AssertionSuccess() << "se " << se << " block " << block << " true " << truth;
}

TEST(BlockingStandardError, SingleSeriesWithinItsSamplingSpread) {
  std::mt19937_64 rng(hopper::test::Seed());
  const int n = 1 << 14;
  for (double rho : {0.0, 0.9}) {
    const std::vector<double> x = Ar1Series(n, rho, rng);
    int block = 0;
    const BlockingResult b = BlockingStandardError(x);
    const double se = b.StandardErrorOfAll(x.size());
    block = static_cast<int>(b.block_length());
    EXPECT_TRUE(ConsistentWithAr1(se, block, n, rho)) << "rho " << rho;
    if (rho > 0.0) {
      EXPECT_FALSE(ConsistentWithAr1(NaiveStandardError(x), 1, n, rho)) << "naive passes";
    }
  }
}

// Many series: the second, independent check. Over r = 200 series (i) the scatter of the r
// sample means must agree with the closed form (relative spread 1/sqrt(2 (r - 1)) = 5 %; within
// 4 of them), (ii) the mean of se/true must be within 5 % + 4 standard errors of that mean of 1
// (a 5 % error of an uncertainty moves 2-sigma coverage by < 1.5 points), and (iii) the
// fraction of series with |mean| <= 2 se must be within 4 binomial spreads of 95 %.
struct Ensemble {
  double scatter_ratio = 0.0, mean_ratio = 0.0, mean_ratio_se = 0.0, coverage = 0.0;
  int r = 0;
};

::testing::AssertionResult UnbiasedAndCovering(const Ensemble& e) {
  const double r = e.r;
  if (!(std::abs(e.scatter_ratio - 1.0) <= 4.0 / std::sqrt(2.0 * (r - 1.0))))
    return ::testing::AssertionFailure() << "scatter of the means / closed form = " << e.scatter_ratio;
  if (!(std::abs(e.mean_ratio - 1.0) <= 0.05 + 4.0 * e.mean_ratio_se))
    return ::testing::AssertionFailure() << "mean se/true = " << e.mean_ratio << " +- " << e.mean_ratio_se;
  if (!(std::abs(e.coverage - 0.95) <= 4.0 * std::sqrt(0.95 * 0.05 / r)))
    return ::testing::AssertionFailure() << "coverage of +-2 se = " << e.coverage;
  return ::testing::AssertionSuccess() << "mean se/true " << e.mean_ratio << ", coverage " << e.coverage;
}

TEST(BlockingStandardError, EnsembleIsUnbiasedAndCovers) {
  std::mt19937_64 rng(hopper::test::Seed() + 17);
  const int n = 1 << 14, r = 200;
  for (double rho : {0.0, 0.9}) {
    const double truth = std::sqrt(Ar1MeanVariance(n, rho));
    std::vector<double> means, ratio[3];  // blocking, naive, max over levels
    int covered[3] = {0, 0, 0};
    for (int k = 0; k < r; ++k) {
      const std::vector<double> x = Ar1Series(n, rho, rng);
      double mean = 0.0;
      for (double v : x) mean += v / n;
      means.push_back(mean);
      const double se[3] = {BlockingStandardError(x).StandardErrorOfAll(x.size()), NaiveStandardError(x), MaxOverLevelsStandardError(x)};
      for (int e = 0; e < 3; ++e) {
        ratio[e].push_back(se[e] / truth);
        covered[e] += std::abs(mean) <= 2.0 * se[e];
      }
    }
    double scatter = 0.0;
    for (double m : means) scatter += m * m / r;  // the true mean is 0
    Ensemble ens[3];
    for (int e = 0; e < 3; ++e) {
      double s = 0.0, s2 = 0.0;
      for (double q : ratio[e]) s += q / r;
      for (double q : ratio[e]) s2 += (q - s) * (q - s) / (r - 1.0);
      ens[e] = {std::sqrt(scatter) / truth, s, std::sqrt(s2 / r), static_cast<double>(covered[e]) / r, r};
    }
    EXPECT_TRUE(UnbiasedAndCovering(ens[0])) << "rho " << rho;
    if (rho > 0.0) {
      EXPECT_FALSE(UnbiasedAndCovering(ens[1])) << "naive passes";
    } else {
      EXPECT_FALSE(UnbiasedAndCovering(ens[2])) << "max over all levels passes";
    }
  }
}

TEST(BlockingStandardError, UsesTheLastPowerOfTwoValuesAndScalesToAll) {
  // 20 values: the last 16 are used; their mean and the error scaled by sqrt(16 / 20).
  std::vector<double> x(20, 0.0);
  for (int i = 0; i < 20; ++i) x[i] = (i % 2 == 0 ? 1.0 : -1.0) + (i < 4 ? 100.0 : 0.0);
  const BlockingResult b = BlockingStandardError(x);
  EXPECT_EQ(b.samples_used, 16u);
  EXPECT_DOUBLE_EQ(b.mean, 0.0);
  EXPECT_DOUBLE_EQ(b.StandardErrorOfAll(20), b.standard_error * std::sqrt(16.0 / 20.0));
  EXPECT_DOUBLE_EQ(b.Dof(), static_cast<double>(16 >> b.used_level) - 1.0);
}

}  // namespace
}  // namespace hopper
