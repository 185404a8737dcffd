// Flow rate Q from a load-cell log: steady window, robust slope, autocorrelation-aware error.
//
// Stage 2 of exp/loadcell. The container mass grows as m(t) = m_tare + F_imp/g + Q (t - t0)
// while the hopper discharges steadily; Q [kg/s] is the slope of the steady part. The algorithm
// (docs/loadcell.md gives the details and the reasons for each constant):
//   1. Blocks of block_s (default 0.1 s): median time and mass per block. Samples whose distance
//      to the block-median line exceeds max(spike_sigma * sigma, spike_floor_kg) are spikes
//      (sigma = 1.4826 MAD); they are removed and the block medians recomputed.
//   2. Local rate of every block from the block medians rate_window_s apart (centred); the window
//      is doubled (up to 4 times the nominal one) while the tolerance below exceeds Q_ref / 4;
//      if it still does, the log is rejected (give a window by hand) rather than mis-windowed.
//   3. Plateau rate Q_ref = median of the rates near the upper end of their distribution,
//      refined three times; a block is "steady" when |rate - Q_ref| <= max(rate_tolerance Q_ref,
//      4 sigma_rate); sigma_rate is the smaller of the rates' MAD and the noise from second
//      differences of the block medians, never below the quantisation floor q / (T sqrt 6) of a
//      reading with resolution q (on a clean 1 g log the rates are whole g/s and their MAD is 0). Runs of steady blocks are cut by edge_margin_s on both sides (the start
//      transient: gate opening, impact of the first grains; the drain at the end) and kept when
//      longer than min_segment_s. What lies between two kept runs is reported as an interruption
//      ("pause" when the fitted lines on both sides are offset by more than 0.2 s of flow,
//      e.g. a clog that broke, else "unsteady", e.g. a knock on the container).
//      A user window (window_s) replaces the automatic outer limits; interruptions inside it are
//      still detected and excluded.
//   4. Fit m_i = Q (t_i - t_ref) + c_k (one intercept per kept run, so a pause never enters the
//      slope) by iteratively reweighted least squares with the Huber weight (k = 1.345, scale =
//      MAD of the residuals, re-estimated for the first 5 iterations, then fixed) — the estimator of GSL's
//      gsl_multifit_robust with gsl_multifit_robust_huber, written out for this design so that
//      each iteration is O(n) (GSL's general SVD path took 2 s on 10^6 samples); the test suite
//      checks it against gsl_multifit_robust.
//   5. Standard error of Q: M-estimator sandwich q - Q = sum_i a_i psi_i (a_i the slope's
//      influence weights, psi_i the Huber scores), with the variance taken over batches of
//      error_batch_s (1 s): Var(q) = sum_b (sum_{i in b} a_i psi_i / (1 - h_b))^2, h_b the
//      batch's leverage — a cluster-robust ("CR3", jackknife-like) estimate that holds for noise
//      correlated over times << 1 s (the container's vibration). The 95 % interval is q +- t_{0.975, G-1} SE. The naive error
//      (independent residuals) is reported beside it. Kernel (Newey-West/Andrews) and AR(p)
//      spectral estimates were tried first and covered the truth in only 62-90 % of synthetic
//      logs: with ~15 s of data they underestimate the long-run variance.
//      Slowly varying noise (1/f, drift, a settling container) is correlated beyond 1 s: the
//      same variance with batches of 2, 4, ... s (CR2, while >= 4 batches) is compared with the
//      1 s one (variance-ratio test against an F quantile); when it is larger the error is taken
//      from those longer batches (fewer degrees of freedom) and flagged "error_widened".
//      A trend of the local rate (a drifting rate, a wandering or settling reading) is looked for
//      as the curvature of the mass line (a score test from the Huber scores, with the same batch
//      error): the rate changes by dr = 2 b T across the longest run; when |b / se(b)| > 1 the
//      interval's half-width is at least sqrt((t SE_1s)^2 + dr^2); beyond 2 it is flagged
//      "rate_trend". For a drifting rate the slope estimates the mean rate over the fitted runs.
//      A slow wander of the reading (random walk, settling) tilts the line without showing in
//      1 s batches: its diffusion s_w^2 is the slope of the residual variogram against its
//      expectation under a random walk, and s_w^2 K (K = int A(u)^2 du, A the tail sums of the
//      slope weights; 6 / (5 T) for one run) is added to the 1 s batch variance when that gives a
//      wider interval (flag "error_widened", wander_in_error).
// Tare: median of the samples before the flow starts (with an error from their scatter and
// lag-1 correlation); the discharged mass is the median after the flow ends minus the tare.
//
// Errors: InputError when there is no usable steady part (no flow, too short, window outside
// the data); NumericalError when the fit fails (no convergence, non-finite results).
//
//   hopper::loadcell::FlowRateOptions options;           // or options.window_s = {{2.0, 12.5}};
//   hopper::loadcell::FlowRateResult r = hopper::loadcell::EstimateFlowRate(log, options);
//   // r.q_kg_s +- r.q_se_kg_s over r.segments; r.interruptions lists pauses; r.flags.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "exp/loadcell/log_reader.hpp"

namespace hopper::loadcell {

struct FlowRateOptions {
  double block_s = 0.1;           // block length of the median filter [s] (at least 5 samples are used)
  double rate_window_s = 1.0;     // span of the local rate estimate [s]
  double rate_tolerance = 0.08;   // relative deviation of the local rate still called steady
  double edge_margin_s = 0.75;    // removed at both ends of every steady run [s]
  double min_segment_s = 2.0;     // shorter steady runs are not fitted [s]
  double min_steady_s = 3.0;      // total fitted duration below this: no usable steady part [s]
  double spike_sigma = 6.0;       // spike threshold in robust standard deviations
  double spike_floor_kg = 1.5e-3; // and at least this far from the local median [kg]
  double error_batch_s = 1.0;     // batch length of the standard error (>> noise correlation time) [s]
  double confidence = 0.95;       // two-sided level of the interval
  std::optional<std::pair<double, double>> window_s;  // user override of the outer limits [s]

  bool Validate(std::string* why) const;
};

struct TimeInterval {
  double start_s = 0.0;
  double end_s = 0.0;
};

// The time between two fitted runs (it includes the edge margins of both runs).
struct Interruption {
  double start_s = 0.0;
  double end_s = 0.0;
  double min_rate_kg_s = 0.0;  // lowest local rate inside
  double stopped_s = 0.0;      // flow time lost: step between the fitted lines of both runs / Q (~ pause length)
  std::string kind;            // "pause" (stopped_s > 0.2 s: the flow stopped) or "unsteady" (a knock, ...)
};

struct FlowRateResult {
  double q_kg_s = 0.0;             // slope of the steady part
  double q_se_kg_s = 0.0;          // batch sandwich standard error (step 5 above)
  double q_se_naive_kg_s = 0.0;    // OLS standard error assuming white residuals (for comparison)
  double q_ci95_low_kg_s = 0.0;    // q -/+ ci_t_quantile * q_se
  double q_ci95_high_kg_s = 0.0;
  double q_reference_kg_s = 0.0;   // plateau rate used to find the window
  double rate_window_used_s = 0.0; // span of the local rate after any doubling
  double reading_quantum_kg = 0.0; // resolution of the reading (0: not quantised); floors the rate scatter
  double window_start_s = 0.0;     // first fitted time
  double window_end_s = 0.0;       // last fitted time
  double steady_duration_s = 0.0;  // sum of the fitted runs
  std::vector<TimeInterval> segments;       // fitted runs
  std::vector<Interruption> interruptions;  // between fitted runs
  std::int64_t n_samples = 0;      // in the log
  std::int64_t n_used = 0;         // fitted
  std::int64_t n_spikes = 0;       // removed as spikes (whole log)
  std::int64_t n_spikes_in_window = 0;
  std::int64_t n_downweighted = 0; // fitted with Huber weight < 1
  double residual_rms_kg = 0.0;
  double residual_lag1_correlation = 0.0;
  int error_batches = 0;           // G: batches of the standard error
  double error_batch_used_s = 0.0; // their length (> error_batch_s when the error was widened)
  double error_variance_ratio = 1.0;  // largest V(L)/V(error_batch_s) over the longer batch lengths tried
  double rate_change_kg_s = 0.0;   // change of the local rate across the longest fitted run (curvature)
  double rate_change_z = 0.0;      // that change in its standard errors
  bool trend_allowance = false;    // the interval was widened by that change (|z| > 1)
  double wander_kg2_per_s = 0.0;   // diffusion s_w^2 of a slow wander of the reading, from the residual variogram
  double wander_se_kg_s = 0.0;     // the slope's error from that wander, sqrt(s_w^2 K)
  bool wander_in_error = false;    // the error is the 1 s batches' plus the wander's (wider than the rest)
  double ci_t_quantile = 0.0;      // Student t quantile (G - 1 degrees of freedom) of the interval
  int noise_ar_order = 0;          // order of an AIC autoregression of the residuals (diagnostic)
  double tare_kg = 0.0, tare_se_kg = 0.0;                    // NaN if there is no record before the flow
  double discharged_mass_kg = 0.0, discharged_mass_se_kg = 0.0;  // NaN if the end of flow is not recorded
  bool user_window = false;
  std::vector<std::string> flags;  // e.g. "pause", "gaps", "spikes", "user_window", "unsteady", "no_tare"
};

// Throws InputError ("<source>: no usable steady part: ...") or NumericalError (fit failure).
FlowRateResult EstimateFlowRate(const LoadcellLog& log, const FlowRateOptions& options);

// Huber M-estimate of y_i = slope x_i + intercepts[group_i] (groups 0..n_groups-1) by IRLS.
struct HuberLineFit {
  double slope = 0.0;
  std::vector<double> intercepts;
  std::vector<double> weights;  // final Huber weights (1 inside the threshold)
  double scale = 0.0;           // robust residual sigma (1.4826 MAD)
  int iterations = 0;
  bool converged = false;
};
HuberLineFit FitHuberLine(const std::vector<double>& x, const std::vector<double>& y, const std::vector<int>& group,
                          int n_groups);

// Zero-frequency spectrum S(0) = sum_l Cov(u_i, u_{i+l}) of a stationary scalar series (so that
// Var(sum of n values) ~ n S(0)), by an AR(p) fit (Levinson-Durbin, p <= 60 by AIC). `breaks[i]`
// true starts a new independent run at i (no lag products across runs). Reports the order and
// the lag-1 autocorrelation if asked.
double LongRunVariance(const std::vector<double>& u, const std::vector<char>& breaks, int* ar_order,
                       double* lag1_correlation);

}  // namespace hopper::loadcell
