// Standard error of the mean of a correlated time series by blocking — the one implementation
// used for the simulated outlet rate (sim/scene/flow_stats.hpp), the video's outlet rate
// (exp/video/analyse.hpp) and the simulated outlet-profile flux (sim/scene/fields.hpp).
//
// The automated blocking method (Flyvbjerg & Petersen 1989, J. Chem. Phys. 91, 461; plateau
// choice by Jonsson 2018, Phys. Rev. E 98, 043304). The series is truncated to its last 2^k
// values (the ones furthest from a warm-up), then repeatedly averaged in pairs. At level j
// with n_j values, variance s_j² (1/n_j) and lag-1 autocovariance γ_j,
//   M_j = Σ_{i≥j} n_i ((n_i−1) s_i²/n_i² + γ_i)² / s_i⁴
// is compared with the 99 % quantile of χ² with (k − j) degrees of freedom (GSL's
// gsl_cdf_chisq_Pinv); the first level where M_j is below it is where the block means are
// uncorrelated, and σ = sqrt(s_j² / n_j). Because the first acceptable level is still biased
// low by about τ/B (the correlation across block boundaries), the estimate taken is the
// largest of levels j, j+1, j+2 that keep >= 32 blocks (`used_level`; with fewer, level j).
// The error is that of the mean of the 2^k values used; the mean of all n values has about
// standard_error · sqrt(samples_used / n) (StandardErrorOfAll). Degrees of freedom of σ: the
// blocks at the level used minus one (Dof).
//
// Units are those of the series (grains/s for a rate series). Tested once, against the exact
// variance of the mean of an AR(1) series: tests/core/block_error_test.cpp.
//
//   hopper::BlockingResult b = hopper::BlockingStandardError(rate_per_bin);  // >= 16 values
//   double se = b.StandardErrorOfAll(rate_per_bin.size());
#pragma once

#include <cstddef>
#include <vector>

namespace hopper {

struct BlockingResult {
  double mean = 0;                // of the samples used
  double standard_error = 0;      // of that mean
  int level = 0;                  // level j chosen by the χ² test (block size 2^j values)
  int used_level = 0;             // the level whose estimate was taken (level .. level+2)
  std::size_t samples_used = 0;   // 2^k values used (the last ones of the series)
  std::vector<double> standard_error_by_level;  // sqrt(s_j²/(n_j − 1)) for every level (diagnostic)
  double naive_standard_error = 0;  // level 0: what one would get ignoring correlations
  // σ scaled to the mean of all n values of the series: standard_error · sqrt(samples_used / n).
  double StandardErrorOfAll(std::size_t n) const;
  // Degrees of freedom of σ: the number of blocks at used_level minus one.
  double Dof() const { return static_cast<double>(samples_used >> used_level) - 1.0; }
  std::size_t block_length() const { return std::size_t{1} << used_level; }
};

// The smallest series blocking accepts.
inline constexpr std::size_t kBlockingMinValues = 16;
// Needs at least kBlockingMinValues values; HOPPER_CHECK on fewer (callers check first).
BlockingResult BlockingStandardError(const std::vector<double>& series);

}  // namespace hopper
