// Flow-rate statistics from outlet-line crossings: the cumulative count, the steady-state
// (warm-up) detector, and the standard error of a correlated time series by blocking.
//
// Q is the number of grains crossing the outlet line y = H_b downwards per second in the
// steady window [t_steady, t_end]; a grain crossing back upwards counts −1. The window is cut
// into bins of width `bin_s`; the bin rates r_i = n_i / bin_s form the series whose mean is Q.
//
// Warm-up: MSER-5 (White 1997; White, Cobb & Spratt 2000): bins are grouped by 5 and the
// truncation point d minimising MSER(d) = Σ_{i>d} (x_i − x̄_d)² / (n − d)² over d ≤ n/2 is the
// end of the warm-up. A minimum at the limit n/2 means the series has not settled: status
// kNotSteady (the run is too short), never a Q over a transient.
//
// Error: the automated blocking method (Flyvbjerg & Petersen 1989, J. Chem. Phys. 91, 461;
// automated plateau choice by Jonsson 2018, Phys. Rev. E 98, 043304). The series is truncated
// to its last 2^k bins, then repeatedly averaged in pairs. At level j with n_j values, variance
// s_j² and lag-1 autocovariance γ_j, M_j = Σ_{i≥j} n_i ((n_i−1) s_i²/n_i² + γ_i)² / s_i⁴ is
// compared with the 99 % quantile of χ² with (k − j) degrees of freedom; the first level
// where M_j is below it is where the blocked values are uncorrelated, and
// σ_Q = sqrt(s_j² / n_j) (s_j² with 1/n; Jonsson's estimator), taken conservatively as the
// largest of levels j, j+1, j+2 that still have >= 32 blocks (see the .cpp for why).
// Stationarity: the two halves of the steady window must agree within 3 combined standard
// errors, otherwise kNotSteady (a slow drift that MSER does not cut).
//
//   hopper::sim::FlowRateEstimate q = hopper::sim::EstimateFlowRate(events, 0.0, 10.0, 0.01, 0.5);
//   if (q.status == hopper::sim::FlowStatus::kSteady) use(q.rate_per_s, q.rate_se_per_s);
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace hopper::sim {

// One crossing of the outlet line: time and direction (+1 down, −1 up).
struct Crossing {
  double time_s = 0;
  int sign = +1;
};

struct BlockingResult {
  double mean = 0;
  double standard_error = 0;      // of the mean
  int level = 0;                  // chosen blocking level j (block size 2^j bins)
  std::size_t samples_used = 0;   // 2^k values used (the last ones of the series)
  std::vector<double> standard_error_by_level;  // sqrt(s_j²/(n_j − 1)) for every level (diagnostic)
  double naive_standard_error = 0;  // level 0: what one would get ignoring correlations
};
// Needs at least 16 values. HOPPER_CHECK on fewer (programmer error: callers check first).
BlockingResult BlockingStandardError(const std::vector<double>& series);

// MSER-5 truncation: index of the first value of the steady part (multiple of `batch`), and
// whether a proper minimum was found (false when the minimum sits at the n/2 limit).
struct MserResult {
  std::size_t truncation = 0;
  bool settled = false;
};
MserResult MserTruncation(const std::vector<double>& series, std::size_t batch = 5);

enum class FlowStatus { kSteady, kNotSteady, kTooShort, kClogged };
const char* ToString(FlowStatus status);

struct FlowRateEstimate {
  FlowStatus status = FlowStatus::kTooShort;
  std::string message;
  double rate_per_s = 0;       // Q (grains/s), valid for kSteady
  double rate_se_per_s = 0;    // σ_Q
  double warmup_s = 0;         // detected start of the steady window (absolute time)
  double window_end_s = 0;
  double bin_s = 0;
  int blocking_level = 0;
  double naive_se_per_s = 0;   // σ_Q ignoring correlations, for comparison
  std::size_t bins_used = 0;
  long long net_crossings = 0;  // in the whole run
  double drift_z = 0;          // |mean(2nd half) − mean(1st half)| / combined σ; > 3 -> kNotSteady
};

// The cumulative net count at the end of each bin [t_begin + i bin, t_begin + (i+1) bin).
std::vector<double> CumulativeCount(const std::vector<Crossing>& events, double t_begin, double t_end, double bin_s);

// Q ± σ_Q from crossings in [t_begin, t_end]; the steady window starts at or after
// t_begin + warmup_min_s (MSER-5 decides where). Needs at least 32 bins after the warm-up.
FlowRateEstimate EstimateFlowRate(const std::vector<Crossing>& events, double t_begin, double t_end, double bin_s,
                                  double warmup_min_s);

}  // namespace hopper::sim
