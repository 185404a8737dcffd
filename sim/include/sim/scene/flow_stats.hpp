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
// Error: the blocking standard error of core/block_error.hpp (Flyvbjerg & Petersen; Jonsson's
// automated plateau choice, taken conservatively over three levels), over the last 2^k bins.
//
// Slow fluctuations (no plateau): when Q fluctuates on time scales that are a sizeable part
// of the window, the blocking curve has not levelled off at the levels that keep >= 32 blocks
// and the estimate above is biased low (by 2x on the dt_study scene, docs/scene.md). The
// whole blocking curve is therefore also fitted by the variance of block means of a rate that
// is white noise plus an exponentially correlated (AR(1)/Ornstein-Uhlenbeck) modulation:
//   g(B) = B Var(mean of a block of duration B) = A + C h(B),
//   h(B) = 2 tau (1 - (tau/B)(1 - e^{-B/tau})),        g(inf) = A + 2 C tau,
// A [1/s] the white (short-time) part (A = Q for Poisson crossings), C [1/s²] the variance of
// the slow modulation, tau [s] its correlation time. Blocking with m blocks of B over the
// span T_m = m B estimates e = s²/m (s² with 1/m), whose expectation includes the loss to the
// subtracted mean: E[e] = (g(B) - g(T_m) B/T_m) / T_m. (A, C) are fitted by weighted linear
// least squares for each tau (weights (m-1)/(2 E[e]²), iterated), A, C >= 0,
// over block sizes 2^j and 3·2^j bins with >= 4 blocks; tau is the point of least chi² on a
// log grid from bin/2 to T/4 (a slower modulation is hidden by the subtracted mean: for
// tau >> T only C/tau is seen and g(T) is not determined).
// The standard error of the mean over the window T is then sqrt(g(T)/T) — the finite-window
// value, not the asymptote. The plateau counts as NOT reached when (i) the slow part is
// significant — it lowers the chi² of the white-only fit by more than 10 (about the 90th
// percentile for Poisson streams) — and (ii) the fitted g at the block duration the blocking
// used is below 90 % of g(T). Otherwise the blocking result stands (as before); if not, σ_Q
// comes from the fit and `se_plateau` is false.
// Its uncertainty: the slow part is measured by about T/(4 tau) independent stretches, so it
// gets nu_slow = max(1, T/(4 tau) - 1) degrees of freedom; with the white part (known almost
// exactly) Satterthwaite's rule gives nu = nu_slow (g(T)/(C h(T)))². The 68 % and 95 %
// intervals use Student's t with nu: Q ± t_nu σ_Q (rate_ci68_per_s, rate_ci95_per_s are the
// half-widths). With the plateau, nu = blocks - 1 at the level used. The factor 4 (rather
// than the 2 of batch means with batches of 2 tau) was chosen on synthetic streams
// (tests/sim/scene_flow_stats_test.cpp): it absorbs the scatter of the fitted tau.
// Coverage reached there (300-400 realisations, Q = 1000/s, 5 % Ornstein-Uhlenbeck
// modulation): T/tau = 40: 95 % -> 0.95, 68 % -> 0.74; T/tau = 20: 0.92 / 0.71;
// T/tau = 10: 0.88 / 0.70 (the old blocking rule: 0.62-0.77 at 95 %). Below T/tau ~ 20 no
// estimate from one window covers fully: a window in which the slow part happened to stay
// near one value looks white and keeps the blocking error.
// Stationarity: the two halves of the steady window must agree within 3 standard deviations
// of their difference, otherwise kNotSteady (a slow drift that MSER does not cut). With the
// plateau, and when the fitted tau sits at its limit T/4 (a fluctuation that slow cannot be
// told from a drift), that deviation combines the blocking errors of the halves; otherwise
// it is the fitted model's, Var = 2 g(L)/L - 2 C tau² (1 - e^{-L/tau})²/L² for halves of
// L = T/2 (the covariance of adjacent windows).
//
//   hopper::sim::FlowRateEstimate q = hopper::sim::EstimateFlowRate(events, 0.0, 10.0, 0.01, 0.5);
//   if (q.status == hopper::sim::FlowStatus::kSteady) use(q.rate_per_s, q.rate_se_per_s);
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "core/block_error.hpp"
#include "core/flow_result.hpp"

namespace hopper::sim {

// One crossing of the outlet line: time and direction (+1 down, −1 up).
struct Crossing {
  double time_s = 0;
  int sign = +1;
};

// BlockingResult, BlockingStandardError: core/block_error.hpp.

// The fit of the blocking curve to white noise plus an exponentially correlated modulation
// (see the top of this file). ok = false with fewer than 64 values or when no tau fits.
struct BlockingCurveFit {
  bool ok = false;
  double white_per_s = 0;          // A [1/s] (for a rate series in 1/s)
  double slow_variance = 0;        // C [1/s²]
  double correlation_time_s = 0;   // tau [s]
  double chi2_per_point = 0;       // of the final weighted fit (levels are correlated: a guide only)
  int points = 0;                  // block sizes fitted
  double chi2 = 0, white_only_chi2 = 0;  // of the fit and of the best fit with C = 0
  double G(double block_s) const;  // g(B) = A + C h(B)
  // Standard error of the mean over a window of duration T: sqrt(g(T)/T).
  double StandardError(double window_s) const;
  // Satterthwaite degrees of freedom of that standard error (see the top of this file).
  double Dof(double window_s) const;
};
BlockingCurveFit FitBlockingCurve(const std::vector<double>& series, double bin_s);

// MSER-5 truncation: index of the first value of the steady part (multiple of `batch`), and
// whether a proper minimum was found (false when the minimum sits at the n/2 limit).
struct MserResult {
  std::size_t truncation = 0;
  bool settled = false;
};
MserResult MserTruncation(const std::vector<double>& series, std::size_t batch = 5);

// kNoFlow: not one grain crossed the outlet line after the minimum warm-up (an outlet barely
// wider than the grains, g* = 0, a pile that never reached the outlet): never "steady", Q = 0.
// The flow statuses are the first five words of hopper::ResultStatus (core/flow_result.hpp:
// kSteady, kNotSteady, kTooShort, kClogged, kNoFlow), with their strings there.
using FlowStatus = ResultStatus;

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
  // The plateau check (see the top of this file). se_plateau = false: σ_Q is the blocking
  // curve's extrapolation, itself uncertain — use the t intervals below.
  bool se_plateau = true;
  std::string se_method = "blocking";  // or "blocking_curve_fit"
  double correlation_time_s = 0;       // tau of the fit (0 when no slow part was found)
  double se_dof = 0;                   // degrees of freedom of σ_Q
  double rate_ci68_per_s = 0;          // half-width of the 68 % interval, t_nu(0.84) σ_Q
  double rate_ci95_per_s = 0;          // half-width of the 95 % interval, t_nu(0.975) σ_Q
};

// The cumulative net count at the end of each bin [t_begin + i bin, t_begin + (i+1) bin).
std::vector<double> CumulativeCount(const std::vector<Crossing>& events, double t_begin, double t_end, double bin_s);

// Q ± σ_Q from crossings in [t_begin, t_end]; the steady window starts at or after
// t_begin + warmup_min_s (MSER-5 decides where). Needs at least 32 bins after the warm-up.
FlowRateEstimate EstimateFlowRate(const std::vector<Crossing>& events, double t_begin, double t_end, double bin_s,
                                  double warmup_min_s);

}  // namespace hopper::sim
