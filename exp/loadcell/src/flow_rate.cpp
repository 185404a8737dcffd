// Steady window, robust (Huber) slope and its batch sandwich standard error of a load-cell log
// (equations in flow_rate.hpp, step 5; docs/loadcell.md). Everything is O(n) except the Huber
// fit, O(n) per iteration. The AR(p) spectrum of the residuals (LongRunVariance) gives only the
// diagnostic noise_ar_order; the error itself comes from the batches.
//
// References: Huber (1981) Robust Statistics; den Haan & Levin (1997), "A practitioner's guide to
// robust covariance matrix estimation", Handbook of Statistics 15 (the AR spectral estimate at
// frequency zero with the order chosen by AIC, n ln σ² + 2p, used for the diagnostic).
#include "exp/loadcell/flow_rate.hpp"

#include <fmt/format.h>
#include <gsl/gsl_cdf.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "core/error.hpp"
#include "core/log.hpp"
#include "core/numbers.hpp"

namespace hopper::loadcell {
namespace {

constexpr double kMadToSigma = 1.482602218505602;  // 1 / Phi^-1(3/4): MAD -> sigma for normal data
constexpr std::size_t kMaxArOrder = 60;             // longest autoregression tried for the residual spectrum
constexpr double kMinArDenominator = 0.02;          // 1 - sum(phi) floor: caps the variance inflation at 2500
constexpr double kHuberK = 1.345;                   // Huber threshold in robust sigmas (95 % efficiency)
constexpr int kHuberMaxIterations = 200;
constexpr int kHuberScaleIterations = 5;            // iterations that re-estimate the scale
constexpr double kMaxRelativeTolerance = 0.25;      // largest steady-rate tolerance, relative to Q_ref
// Variance-ratio test of the error (WidenForSlowNoise): the quantile of F(G_L - 1, G_1 - 1)
// above which the longer batches are taken, and the smallest ratio that counts. With ~16 s of
// steady flow there are only 4-8 long batches, so the test has little power at 95 %: the level
// was chosen on synthetic logs (tests/exp/loadcell/real_data_test.cpp); it widens the interval on
// about half of the logs with the standard noise too (coverage 95 % -> 97-98 %).
constexpr double kVarianceRatioLevel = 0.5;
constexpr double kMinVarianceRatio = 1.1;
// Leverage cap of the CR3 correction for the long batches: near the end of a run a long batch
// has h ~ 0.7-0.9, and (1 - h)^-2 = 10-100 blew the SE up 20-fold on honest two-run logs.
constexpr double kMaxLongBatchLeverage = 0.5;
// Trend allowance (ApplyTrendAllowance and docs/loadcell.md): a change of the local rate across
// the steady part counts when it exceeds kTrendMinZ of its standard errors, and then
// kTrendAllowance times the change is added to the interval's half-width in quadrature. Chosen
// on synthetic logs with random-walk drift, a drifting rate and a settling container
// (tests/exp/loadcell/real_data_test.cpp): a slow trend and the slope's own error are hard to tell
// apart on ~16 s of steady flow, so the bar is low.
constexpr double kTrendMinZ = 1.0;
constexpr double kTrendAllowance = 1.0;
constexpr double kTrendEvidentZ = 2.0;  // a trend this clear is flagged (and logged)
constexpr double kPauseMin_s = 0.2;                 // lost flow time above which an interruption is a pause

double MedianInPlace(std::vector<double>& v) {
  HOPPER_CHECK(!v.empty());
  const std::size_t h = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + h, v.end());
  double m = v[h];
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + h));
  return m;
}

double Median(std::vector<double> v) { return MedianInPlace(v); }

double Quantile(std::vector<double> v, double q) {
  HOPPER_CHECK(!v.empty());
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// Robust standard deviation about `center`.
double RobustSigma(const std::vector<double>& v, double center) {
  std::vector<double> d(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) d[i] = std::abs(v[i] - center);
  return kMadToSigma * MedianInPlace(d);
}

double Lag1Correlation(const std::vector<double>& x) {
  double num = 0.0, den = 0.0;
  for (std::size_t i = 1; i < x.size(); ++i) {
    num += x[i] * x[i - 1];
    den += x[i - 1] * x[i - 1];
  }
  return den > 0.0 ? num / den : 0.0;
}

// Blocks of fixed duration: sample ranges, mean time and median mass (of the samples not masked).
struct Blocks {
  std::vector<std::size_t> first, last;  // [first, last) sample range of each bin
  std::vector<double> time_s, mass_kg;   // NaN for a bin without (unmasked) samples
  std::vector<int> count;
};

Blocks MakeBlocks(const LoadcellLog& log, double block_s) {
  Blocks b;
  const double t0 = log.time_s.front();
  const std::size_t nb = static_cast<std::size_t>(std::floor((log.time_s.back() - t0) / block_s)) + 1;
  b.first.assign(nb, 0);
  b.last.assign(nb, 0);
  std::size_t i = 0;
  for (std::size_t j = 0; j < nb; ++j) {
    b.first[j] = i;
    const double end = t0 + (j + 1) * block_s;
    while (i < log.size() && (log.time_s[i] < end || j + 1 == nb)) ++i;
    b.last[j] = i;
  }
  b.time_s.assign(nb, kNaN);
  b.mass_kg.assign(nb, kNaN);
  b.count.assign(nb, 0);
  return b;
}

void FillBlockMedians(const LoadcellLog& log, const std::vector<char>& spike, Blocks* b) {
  std::vector<double> values;
  for (std::size_t j = 0; j < b->first.size(); ++j) {
    values.clear();
    double tsum = 0.0;
    for (std::size_t i = b->first[j]; i < b->last[j]; ++i) {
      if (spike[i]) continue;
      values.push_back(log.mass_kg[i]);
      tsum += log.time_s[i];
    }
    b->count[j] = static_cast<int>(values.size());
    if (values.empty()) {
      b->time_s[j] = b->mass_kg[j] = kNaN;
    } else {
      b->time_s[j] = tsum / values.size();
      b->mass_kg[j] = MedianInPlace(values);
    }
  }
}

// Baseline at sample i of bin j: the line through the medians of bin j and its nearest
// non-empty neighbour on the side of t_i.
double Baseline(const Blocks& b, const std::vector<std::size_t>& existing, std::size_t k, double t) {
  const std::size_t j = existing[k];
  std::size_t other;
  if (t < b.time_s[j]) {
    if (k == 0) return b.mass_kg[j];
    other = existing[k - 1];
  } else {
    if (k + 1 == existing.size()) return b.mass_kg[j];
    other = existing[k + 1];
  }
  const double s = (t - b.time_s[j]) / (b.time_s[other] - b.time_s[j]);
  return b.mass_kg[j] + s * (b.mass_kg[other] - b.mass_kg[j]);
}

[[noreturn]] void NoSteadyPart(const LoadcellLog& log, const std::string& why) {
  throw InputError(fmt::format("{}: no usable steady part: {}", log.source, why));
}

// Median mass and its standard error of the samples in [t_from, t_to), spikes excluded.
// `quantum_kg`: the reading's resolution; a median of quantised readings is not known better
// than quantum / sqrt(12) (the error floor when all readings are equal).
bool Plateau(const LoadcellLog& log, const std::vector<char>& spike, double t_from, double t_to, double quantum_kg,
             double* value, double* se) {
  std::vector<double> v;
  for (std::size_t i = 0; i < log.size(); ++i)
    if (!spike[i] && log.time_s[i] >= t_from && log.time_s[i] < t_to) v.push_back(log.mass_kg[i]);
  if (v.size() < 10) return false;
  const double med = Median(v);
  std::vector<double> d(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) d[i] = v[i] - med;
  const double rho = std::clamp(Lag1Correlation(d), 0.0, 0.95);
  // Standard error of a median: 1.2533 sigma / sqrt(n), inflated for AR(1)-like correlation.
  *value = med;
  double sigma = RobustSigma(v, med);
  if (!(sigma > 0.0)) {  // more than half the readings equal: use the standard deviation
    double ss = 0.0;
    for (double x : d) ss += x * x;
    sigma = std::sqrt(ss / static_cast<double>(v.size() - 1));
  }
  *se = 1.2533 * sigma / std::sqrt(static_cast<double>(v.size())) * std::sqrt((1 + rho) / (1 - rho));
  *se = std::max(*se, quantum_kg / std::sqrt(12.0));
  return true;
}

// Robust noise sd of a local rate over `rate_window_s` from the second differences at lag `lag`
// (in blocks) of the block medians (see EstimatePlateau); +inf when there are too few blocks.
double LocalRateNoise(const Blocks& b, const std::vector<std::size_t>& existing, std::size_t lag, double rate_window_s) {
  std::vector<double> d;
  const std::size_t nb = b.count.size();
  for (std::size_t j : existing) {
    if (j < lag || j + lag >= nb || b.count[j - lag] == 0 || b.count[j + lag] == 0) continue;
    d.push_back(b.mass_kg[j] - 0.5 * (b.mass_kg[j - lag] + b.mass_kg[j + lag]));
  }
  if (d.size() < 10) return std::numeric_limits<double>::infinity();
  return RobustSigma(d, 0.0) * std::sqrt(2.0 / 1.5) / rate_window_s;
}

// The resolution q of the reading: the smallest non-zero step between consecutive samples, when
// (nearly) every step is a whole multiple of it; 0 for a reading that is not quantised.
double ReadingQuantum(const LoadcellLog& log) {
  double q = std::numeric_limits<double>::infinity();
  for (std::size_t i = 1; i < log.size(); ++i) {
    const double dm = std::abs(log.mass_kg[i] - log.mass_kg[i - 1]);
    if (dm > 0.0) q = std::min(q, dm);
  }
  if (!std::isfinite(q)) return 0.0;
  std::size_t steps = 0, whole = 0;
  for (std::size_t i = 1; i < log.size(); ++i) {
    const double r = std::abs(log.mass_kg[i] - log.mass_kg[i - 1]) / q;
    ++steps;
    whole += std::abs(r - std::round(r)) < 1e-3;
  }
  return whole >= 0.99 * static_cast<double>(steps) ? q : 0.0;
}

// Change of the local rate across the steady part, from the curvature b of the mass line:
// m_i = c_k + Q (t_i - t_ref) + b z_i, z_i = (t_i - tbar_k)^2 made orthogonal to the run
// intercepts and the slope, so b = sum z_i psi_i / sum z_i^2 from the Huber scores psi of the
// linear fit (a score test: the linear fit is left as it is). The rate dm/dt then changes by
// 2 b T over the longest run T. Its standard error: the same batch sandwich as the slope's,
// sum over batches of error_batch_s of (sum_{i in b} z_i psi_i / sum z^2)^2, times G / (G - 1).
struct RateTrend {
  double change_kg_s = 0.0;  // 2 b T, rate at the end minus rate at the start of the longest run
  double z = 0.0;            // b / se(b)
};
RateTrend FitRateTrend(const std::vector<double>& x, const std::vector<double>& tbar, const std::vector<int>& seg_of,
                       const std::vector<double>& psi, const std::vector<std::size_t>& used,
                       const std::vector<double>& time_s, const std::vector<TimeInterval>& runs, double batch_s) {
  const std::size_t nu = x.size();
  std::vector<double> z(nu), z_sum(runs.size(), 0.0), count(runs.size(), 0.0);
  for (std::size_t r = 0; r < nu; ++r) {
    const double d = x[r] - tbar[seg_of[r]];
    z[r] = d * d;
    z_sum[seg_of[r]] += z[r];
    count[seg_of[r]] += 1.0;
  }
  double szx = 0.0, sxx = 0.0;
  for (std::size_t r = 0; r < nu; ++r) {
    z[r] -= z_sum[seg_of[r]] / count[seg_of[r]];
    const double d = x[r] - tbar[seg_of[r]];
    szx += z[r] * d;
    sxx += d * d;
  }
  double szz = 0.0;
  for (std::size_t r = 0; r < nu; ++r) {
    z[r] -= szx / sxx * (x[r] - tbar[seg_of[r]]);
    szz += z[r] * z[r];
  }
  RateTrend trend;
  if (!(szz > 0.0)) return trend;
  double b = 0.0;
  std::vector<double> batch_sum;
  int current = -1;
  double batch_start = 0.0;
  for (std::size_t r = 0; r < nu; ++r) {
    const double t = time_s[used[r]];
    if (seg_of[r] != current || t >= batch_start + batch_s) {
      batch_sum.push_back(0.0);
      current = seg_of[r];
      batch_start = t;
    }
    b += z[r] * psi[r] / szz;
    batch_sum.back() += z[r] * psi[r] / szz;
  }
  if (batch_sum.size() < 2) return trend;
  double v = 0.0;
  for (double s : batch_sum) v += s * s;
  v *= static_cast<double>(batch_sum.size()) / static_cast<double>(batch_sum.size() - 1);
  double longest = 0.0;
  for (const TimeInterval& run : runs) longest = std::max(longest, run.end_s - run.start_s);
  trend.change_kg_s = 2.0 * b * longest;
  trend.z = v > 0.0 ? b / std::sqrt(v) : 0.0;
  return trend;
}

// Slow wander of the reading (a random walk, the slow end of 1/f noise, a container settling):
// the part of the slope's error that batches of a second do not see. Model: the residuals hold a
// random walk W of diffusion s_w^2 [kg^2/s] besides noise correlated over less than a batch.
// Within run k the slope's error from W is q_W = sum_j a_j W(t_j) = int A(u) dW(u), with
// A(u) = sum_{t_j >= u} a_j the tail sum of the slope weights, so
//   Var(q_W) = s_w^2 K,  K = sum_k int A_k(u)^2 du   (K = 6 / (5 T) for one run of length T).
// s_w^2 is read off the variogram of the residual scores, D(tau) = mean (psi_j - psi_i)^2 over
// pairs of one run tau apart: E D = 2 s^2 + s_w^2 g(tau), where for a pair (i, j)
//   g_ij = tau_ij - 2 tau_ij int_{t_i}^{t_j} A du + tau_ij^2 K
// (the fitted line takes part of the wander away: for one run g = tau (1 - 0.8 tau / T)), and the
// short-correlated noise gives the constant 2 s^2 at lags beyond its correlation time. A least-
// squares line of D against g over the lags 1, 2, 3, ... batches (up to half the longest run)
// gives s_w^2 as its slope; a negative slope means no wander (0).
struct Wander {
  double diffusion_kg2_s = 0.0;  // s_w^2
  double slope_variance = 0.0;   // s_w^2 K [kg^2/s^2]
  double k_per_s = 0.0;          // K
  int lags = 0;                  // lags of the variogram fit
};
Wander EstimateWander(const std::vector<double>& x, const std::vector<double>& a, const std::vector<double>& psi,
                      const std::vector<int>& seg_of, double batch_s) {
  const std::size_t nu = x.size();
  Wander w;
  if (nu < 4) return w;
  // Tail sums A after each sample and their running integral CA(t_r) = int_{t_first}^{t_r} A du.
  std::vector<double> tail(nu, 0.0), cum(nu, 0.0);
  double longest = 0.0;
  for (std::size_t r_end = nu; r_end > 0;) {
    std::size_t r_begin = r_end - 1;
    while (r_begin > 0 && seg_of[r_begin - 1] == seg_of[r_end - 1]) --r_begin;
    double s = 0.0;
    for (std::size_t r = r_end; r-- > r_begin;) {
      tail[r] = s;  // A on (t_r, t_{r+1}]: the weights of the later samples
      s += a[r];
    }
    for (std::size_t r = r_begin + 1; r < r_end; ++r) {
      const double dt = x[r] - x[r - 1];
      cum[r] = cum[r - 1] + tail[r - 1] * dt;
      w.k_per_s += tail[r - 1] * tail[r - 1] * dt;
    }
    longest = std::max(longest, x[r_end - 1] - x[r_begin]);
    r_end = r_begin;
  }
  std::vector<double> gs, ds;
  for (int lag = 1; lag * batch_s <= 0.5 * longest; ++lag) {
    const double tau = lag * batch_s;
    double d_sum = 0.0, g_sum = 0.0;
    std::size_t pairs = 0, j = 0;
    for (std::size_t i = 0; i < nu; ++i) {
      if (j < i) j = i;
      while (j + 1 < nu && seg_of[j + 1] == seg_of[i] && x[j] - x[i] < tau - 1e-9) ++j;
      if (seg_of[j] != seg_of[i] || x[j] - x[i] < tau - 1e-9) continue;
      const double t = x[j] - x[i];
      if (t > 1.5 * tau) continue;  // a gap
      d_sum += (psi[j] - psi[i]) * (psi[j] - psi[i]);
      g_sum += t - 2.0 * t * (cum[j] - cum[i]) + t * t * w.k_per_s;
      ++pairs;
    }
    if (pairs < 10) break;
    gs.push_back(g_sum / static_cast<double>(pairs));
    ds.push_back(d_sum / static_cast<double>(pairs));
  }
  w.lags = static_cast<int>(gs.size());
  if (gs.size() < 2) return w;
  double gm = 0.0, dm = 0.0;
  for (std::size_t k = 0; k < gs.size(); ++k) {
    gm += gs[k] / static_cast<double>(gs.size());
    dm += ds[k] / static_cast<double>(gs.size());
  }
  double sgd = 0.0, sgg = 0.0;
  for (std::size_t k = 0; k < gs.size(); ++k) {
    sgd += (gs[k] - gm) * (ds[k] - dm);
    sgg += (gs[k] - gm) * (gs[k] - gm);
  }
  if (!(sgg > 0.0)) return w;
  w.diffusion_kg2_s = std::max(0.0, sgd / sgg);
  w.slope_variance = w.diffusion_kg2_s * w.k_per_s;
  return w;
}

}  // namespace

bool FlowRateOptions::Validate(std::string* why) const {
  auto positive = [&](double v, const char* name) {
    if (std::isfinite(v) && v > 0.0) return true;
    *why = fmt::format("{} = {} violates {} > 0", name, v, name);
    return false;
  };
  if (!positive(block_s, "block_s") || !positive(rate_window_s, "rate_window_s") ||
      !positive(rate_tolerance, "rate_tolerance") || !positive(min_segment_s, "min_segment_s") ||
      !positive(min_steady_s, "min_steady_s") || !positive(spike_sigma, "spike_sigma") ||
      !positive(error_batch_s, "error_batch_s"))
    return false;
  if (!(edge_margin_s >= 0.0)) {
    *why = fmt::format("edge_margin_s = {} violates edge_margin_s >= 0", edge_margin_s);
    return false;
  }
  if (!(spike_floor_kg >= 0.0)) {
    *why = fmt::format("spike_floor_kg = {} violates spike_floor_kg >= 0", spike_floor_kg);
    return false;
  }
  if (!(confidence > 0.0 && confidence < 1.0)) {
    *why = fmt::format("confidence = {} violates 0 < confidence < 1", confidence);
    return false;
  }
  if (rate_window_s < 2.0 * block_s) {
    *why = fmt::format("rate_window_s = {} violates rate_window_s >= 2 block_s = {}", rate_window_s, 2.0 * block_s);
    return false;
  }
  if (window_s && !(std::isfinite(window_s->first) && std::isfinite(window_s->second) && window_s->first < window_s->second)) {
    *why = fmt::format("window {}:{} violates start < end (both in s)", window_s->first, window_s->second);
    return false;
  }
  return true;
}

double LongRunVariance(const std::vector<double>& u, const std::vector<char>& breaks, int* ar_order,
                       double* lag1_correlation) {
  const std::size_t n = u.size();
  HOPPER_CHECK(breaks.size() == n);
  if (n < 3) return 0.0;
  double mean = 0.0;
  for (double x : u) mean += x;
  mean /= static_cast<double>(n);
  std::vector<std::int64_t> run(n);
  std::int64_t r = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (i > 0 && breaks[i]) ++r;
    run[i] = r;
  }
  // Autocovariances (biased 1/n estimator, so the Toeplitz matrix stays positive definite),
  // products only within runs.
  const std::size_t pmax = std::min<std::size_t>(kMaxArOrder, n / 10);
  std::vector<double> gamma(pmax + 1, 0.0);
  for (std::size_t l = 0; l <= pmax; ++l) {
    double g = 0.0;
    for (std::size_t i = l; i < n; ++i)
      if (run[i] == run[i - l]) g += (u[i] - mean) * (u[i - l] - mean);
    gamma[l] = g / static_cast<double>(n);
  }
  if (lag1_correlation) *lag1_correlation = gamma[0] > 0 && pmax >= 1 ? gamma[1] / gamma[0] : 0.0;
  if (!(gamma[0] > 0.0)) {
    if (ar_order) *ar_order = 0;
    return 0.0;
  }
  // Levinson-Durbin recursion for AR(1..pmax); order by AIC (n ln sigma_e^2 + 2 k); S(0) = sigma_e^2 / (1 - sum phi)^2.
  std::vector<double> phi, next;
  double err = gamma[0];
  double best_aic = static_cast<double>(n) * std::log(err);
  double best_s = gamma[0];
  int best_order = 0;
  for (std::size_t k = 1; k <= pmax; ++k) {
    double acc = gamma[k];
    for (std::size_t j = 1; j < k; ++j) acc -= phi[j - 1] * gamma[k - j];
    const double kappa = acc / err;
    next.assign(k, 0.0);
    for (std::size_t j = 1; j < k; ++j) next[j - 1] = phi[j - 1] - kappa * phi[k - j - 1];
    next[k - 1] = kappa;
    phi.swap(next);
    err *= (1.0 - kappa * kappa);
    if (!(err > 0.0)) break;
    const double aic = static_cast<double>(n) * std::log(err) + 2.0 * static_cast<double>(k);
    if (aic < best_aic) {
      double sum = 0.0;
      for (double f : phi) sum += f;
      const double denom = std::max(1.0 - sum, kMinArDenominator);
      best_aic = aic;
      best_s = err / (denom * denom);
      best_order = static_cast<int>(k);
    }
  }
  if (ar_order) *ar_order = best_order;
  return best_s;
}

HuberLineFit FitHuberLine(const std::vector<double>& x, const std::vector<double>& y, const std::vector<int>& group,
                          int n_groups) {
  const std::size_t n = x.size();
  HOPPER_CHECK(y.size() == n && group.size() == n && n_groups >= 1);
  HuberLineFit f;
  f.weights.assign(n, 1.0);
  f.intercepts.assign(n_groups, 0.0);
  std::vector<double> sw(n_groups), sx(n_groups), sy(n_groups), r(n), absr(n);
  double previous = std::numeric_limits<double>::infinity();
  for (f.iterations = 1; f.iterations <= kHuberMaxIterations; ++f.iterations) {
    // Weighted least squares with one intercept per group (Frisch-Waugh: centre per group).
    std::fill(sw.begin(), sw.end(), 0.0);
    std::fill(sx.begin(), sx.end(), 0.0);
    std::fill(sy.begin(), sy.end(), 0.0);
    for (std::size_t i = 0; i < n; ++i) {
      sw[group[i]] += f.weights[i];
      sx[group[i]] += f.weights[i] * x[i];
      sy[group[i]] += f.weights[i] * y[i];
    }
    for (int k = 0; k < n_groups; ++k)
      if (sw[k] > 0) sx[k] /= sw[k], sy[k] /= sw[k];
    double num = 0.0, den = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      const double dx = x[i] - sx[group[i]];
      num += f.weights[i] * dx * (y[i] - sy[group[i]]);
      den += f.weights[i] * dx * dx;
    }
    f.slope = den > 0 ? num / den : std::numeric_limits<double>::quiet_NaN();
    for (int k = 0; k < n_groups; ++k) f.intercepts[k] = sy[k] - f.slope * sx[k];
    for (std::size_t i = 0; i < n; ++i) {
      r[i] = y[i] - f.slope * x[i] - f.intercepts[group[i]];
      absr[i] = std::abs(r[i]);
    }
    // Scale: MAD of the residuals (about 0: each group's weighted mean residual is 0),
    // re-estimated during the first iterations and then frozen: with quantised data the MAD
    // moves in small jumps that would otherwise keep the iteration from settling.
    if (f.iterations <= kHuberScaleIterations) {
      std::vector<double> work = absr;
      f.scale = kMadToSigma * MedianInPlace(work);
      if (!(f.scale > 0.0)) {  // more than half the residuals exactly 0 (e.g. a noiseless ramp)
        double ss = 0.0;
        for (double v : r) ss += v * v;
        f.scale = std::sqrt(ss / static_cast<double>(n));
      }
    }
    if (!std::isfinite(f.slope)) return f;
    const double limit = kHuberK * f.scale;
    for (std::size_t i = 0; i < n; ++i) f.weights[i] = (absr[i] <= limit || limit == 0.0) ? 1.0 : limit / std::abs(r[i]);
    if (f.iterations > kHuberScaleIterations && std::abs(f.slope - previous) <= 1e-9 * std::abs(f.slope) + 1e-300) {
      f.converged = true;
      return f;
    }
    previous = f.slope;
  }
  f.iterations = kHuberMaxIterations;
  return f;
}

namespace {

// The steps of EstimateFlowRate, in order; docs/loadcell.md ("The steady window", "Fit and error
// model") describes each under the same name.

// Number of rate windows tried in step 2: the nominal one, then twice and four times as long.
constexpr int kRateWindowAttempts = 3;

std::vector<std::size_t> NonEmptyBlocks(const Blocks& blocks) {
  std::vector<std::size_t> e;
  for (std::size_t j = 0; j < blocks.count.size(); ++j)
    if (blocks.count[j] > 0) e.push_back(j);
  return e;
}

// Step 1, blocks and spikes. dev_i = m_i - B(t_i), B the line through the block medians of the
// sample's block and its neighbour on the side of t_i; sample i is a spike when
// |dev_i - median(dev)| > max(spike_sigma sigma_dev, spike_floor_kg), sigma_dev = 1.4826 MAD(dev).
// Marks the spikes in `spike` (n entries), counts them in res->n_spikes, and returns the blocks
// with their medians recomputed without the spikes.
Blocks MarkSpikesAndBlock(const LoadcellLog& log, const FlowRateOptions& options, double block_s,
                          std::vector<char>* spike, FlowRateResult* res) {
  const std::size_t n = log.size();
  Blocks blocks = MakeBlocks(log, block_s);
  spike->assign(n, 0);
  FillBlockMedians(log, *spike, &blocks);
  const std::vector<std::size_t> existing = NonEmptyBlocks(blocks);
  std::vector<double> dev(n);
  for (std::size_t k = 0; k < existing.size(); ++k) {
    const std::size_t j = existing[k];
    for (std::size_t i = blocks.first[j]; i < blocks.last[j]; ++i)
      dev[i] = log.mass_kg[i] - Baseline(blocks, existing, k, log.time_s[i]);
  }
  const double dev_center = Median(dev);
  const double sigma_dev = RobustSigma(dev, dev_center);
  const double spike_limit = std::max(options.spike_sigma * sigma_dev, options.spike_floor_kg);
  for (std::size_t i = 0; i < n; ++i) {
    if (std::abs(dev[i] - dev_center) > spike_limit) {
      (*spike)[i] = 1;
      ++res->n_spikes;
    }
  }
  FillBlockMedians(log, *spike, &blocks);
  return blocks;
}

// Step 2, local rate: r_j = (m_hi - m_lo) / (t_hi - t_lo) between the non-empty blocks nearest to
// j -+ rate_window_s / 2 (NaN at the ends, next to empty blocks, or over less than half a window).
std::vector<double> LocalRates(const Blocks& blocks, const std::vector<std::size_t>& existing, double rate_window_s,
                               double block_s) {
  const std::size_t nb = blocks.count.size();
  const std::size_t half = std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(0.5 * rate_window_s / block_s)));
  std::vector<double> rate(nb, kNaN);
  for (std::size_t j : existing) {
    if (j < 1 || j + 1 >= nb) continue;
    std::size_t lo = j >= half ? j - half : 0;
    while (lo < j && blocks.count[lo] == 0) ++lo;
    std::size_t hi = std::min(nb - 1, j + half);
    while (hi > j && blocks.count[hi] == 0) --hi;
    if (lo == j || hi == j) continue;
    const double span = blocks.time_s[hi] - blocks.time_s[lo];
    if (span < 0.5 * rate_window_s) continue;
    rate[j] = (blocks.mass_kg[hi] - blocks.mass_kg[lo]) / span;
  }
  return rate;
}

// The plateau of the local rates: Q_ref, the rates' noise sigma_rate and the steady tolerance
// tol = max(rate_tolerance Q_ref, 4 sigma_rate), for one rate window (steps 2-3).
struct PlateauRate {
  std::vector<double> rate;  // local rate of every block [kg/s], NaN where there is none
  double q_ref_kg_s = 0.0;
  double tol_kg_s = 0.0;
  double sigma_rate_kg_s = 0.0;
  double rate_window_s = 0.0;
  bool Accepted() const { return q_ref_kg_s > 0.0 && tol_kg_s <= kMaxRelativeTolerance * q_ref_kg_s; }
};

// Still too loose (slow flow, long rate window): the scatter may come from the ramps alone. Take
// it once more from the longest run of consecutive blocks whose rate is within the largest
// tolerance allowed (the steady part, with little of the ramps at its ends), and keep it when
// that tolerance passes.
void PlateauFromLongestSteadyRun(const std::vector<std::size_t>& existing, const FlowRateOptions& options,
                                 double sigma_quantum, PlateauRate* p) {
  std::vector<double> run, longest;
  for (std::size_t j : existing) {
    if (std::isfinite(p->rate[j]) && std::abs(p->rate[j] - p->q_ref_kg_s) <= kMaxRelativeTolerance * p->q_ref_kg_s) {
      run.push_back(p->rate[j]);
    } else {
      if (run.size() > longest.size()) longest.swap(run);
      run.clear();
    }
  }
  if (run.size() > longest.size()) longest.swap(run);
  if (longest.size() < 10) return;
  const double center = Median(longest);
  const double sigma_run = std::max(RobustSigma(longest, center), sigma_quantum);
  const double tol_run = std::max(options.rate_tolerance * center, 4.0 * sigma_run);
  if (tol_run <= kMaxRelativeTolerance * center) {
    p->q_ref_kg_s = center;
    p->sigma_rate_kg_s = sigma_run;
    p->tol_kg_s = tol_run;
  }
}

// Step 3, plateau, for the rates p->rate over p->rate_window_s = T. Q_ref = median of the rates
// within [0.5, 1.5] of their 90th percentile, then refined three times with the rates within
// +-tol of it. sigma_rate = max(min(1.4826 MAD of those rates, sigma_d sqrt(2 / 1.5) / T),
// q / (T sqrt 6)): the second differences d_j = m_j - (m_{j-h} + m_{j+h}) / 2 of the block
// medians and the quantisation floor (below).
void EstimatePlateau(const LoadcellLog& log, const Blocks& blocks, const std::vector<std::size_t>& existing,
                     const std::vector<double>& finite_rates, double block_s, double quantum_kg,
                     const FlowRateOptions& options, PlateauRate* p) {
  const double rate_window_s = p->rate_window_s;
  const double r_hi = Quantile(finite_rates, 0.9);
  if (!(r_hi > 0.0))
    NoSteadyPart(log, fmt::format("the mass does not increase (90th percentile of the local rate {:.4g} g/s)", r_hi * 1e3));
  std::vector<double> cand;
  for (double r : finite_rates)
    if (r >= 0.5 * r_hi && r <= 1.5 * r_hi) cand.push_back(r);
  p->q_ref_kg_s = Median(cand);
  // Quantisation floor of the local-rate scatter. A block median of readings quantised to q
  // (1 g) is off the true mass by a rounding error e, about uniform in +-q/2 (variance q^2/12)
  // when the noise is below q; a local rate over T is the difference of two such medians over
  // T, so its quantisation error has variance 2 q^2/12 / T^2: sd q / (T sqrt 6), at most q/T.
  // On a clean log most local rates are then the same whole number of g/s, their MAD is 0, and
  // the scatter must not be taken below this floor (4 sd = 1.63 q/T > q/T, the largest error).
  const double sigma_quantum = quantum_kg / (rate_window_s * std::sqrt(6.0));
  // Noise of a local rate from the block medians themselves: d_j cancels the line wherever the
  // mass rises linearly, so its scatter (Var d = 1.5 s_b^2 for block errors s_b independent over
  // h blocks) is the noise of the blocks, whatever part of the log the rate-window-long ramps of
  // the gate and the drain take; a local rate has Var r = 2 s_b^2 / T^2, i.e. sd_r = sd_d
  // sqrt(2 / 1.5) / T. The scatter of the rates themselves includes those ramps (a large part of
  // the log when T is several seconds), so the smaller of the two is used, never below the
  // quantisation floor. The lag h is at most 0.5 s (5 blocks): long enough for the vibration
  // (0.2 s) to decorrelate, short enough that the curvature at the gate and the drain touches few
  // blocks.
  const std::size_t half = std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(0.5 * rate_window_s / block_s)));
  const std::size_t lag = std::min<std::size_t>(half, std::max<std::size_t>(1, std::lround(0.5 / block_s)));
  const double sigma_from_medians = LocalRateNoise(blocks, existing, lag, rate_window_s);
  for (int iter = 0; iter < 3; ++iter) {
    p->sigma_rate_kg_s = std::max(std::min(RobustSigma(cand, p->q_ref_kg_s), sigma_from_medians), sigma_quantum);
    p->tol_kg_s = std::max(options.rate_tolerance * p->q_ref_kg_s, 4.0 * p->sigma_rate_kg_s);
    std::vector<double> next;
    for (double r : finite_rates)
      if (std::abs(r - p->q_ref_kg_s) <= p->tol_kg_s) next.push_back(r);
    if (next.empty()) break;
    cand.swap(next);
    p->q_ref_kg_s = Median(cand);
  }
  if (p->q_ref_kg_s > 0.0 && p->tol_kg_s > kMaxRelativeTolerance * p->q_ref_kg_s)
    PlateauFromLongestSteadyRun(existing, options, sigma_quantum, p);
}

// Steps 2-3 with the rate window doubled while the local rate is too noisy for the tolerance
// (slow flow, strong vibration): T = rate_window_s, 2 T, 4 T. A tolerance still above Q_ref / 4
// rejects the log, since it would let the start transient or the drain pass for steady flow.
PlateauRate FindPlateauRate(const LoadcellLog& log, const Blocks& blocks, const std::vector<std::size_t>& existing,
                            double nominal_rate_window_s, double block_s, double quantum_kg,
                            const FlowRateOptions& options) {
  PlateauRate plateau;
  plateau.rate.assign(blocks.count.size(), kNaN);
  plateau.rate_window_s = nominal_rate_window_s;
  double rate_window_s = nominal_rate_window_s;
  for (int attempt = 0; attempt < kRateWindowAttempts; ++attempt, rate_window_s *= 2.0) {
    std::vector<double> trial = LocalRates(blocks, existing, rate_window_s, block_s);
    std::vector<double> finite_rates;
    for (std::size_t j : existing)
      if (std::isfinite(trial[j])) finite_rates.push_back(trial[j]);
    if (finite_rates.size() < 5) {
      if (attempt == 0) NoSteadyPart(log, "too short to estimate a local flow rate");
      break;  // keep the last usable window
    }
    plateau.rate.swap(trial);
    plateau.rate_window_s = rate_window_s;
    EstimatePlateau(log, blocks, existing, finite_rates, block_s, quantum_kg, options, &plateau);
    if (plateau.Accepted()) break;
  }
  if (!plateau.Accepted())
    NoSteadyPart(log, fmt::format("the local rate over {:.3g} s scatters by +-{:.4g} g/s around a plateau of {:.4g} g/s "
                                  "(no flow, or too noisy to find the steady part automatically: give --window START:END)",
                                  plateau.rate_window_s, plateau.tol_kg_s * 1e3, plateau.q_ref_kg_s * 1e3));
  return plateau;
}

// Step 4, steady runs (the steady-window detection): runs of consecutive blocks with
// |r_j - Q_ref| <= tol, each shortened by edge_margin_s at both ends and kept when at least
// min_segment_s long. Step 6, user window: inside window_s only stops of the flow
// (r_j < Q_ref / 2) are cut out, and only the ends at such a stop are shortened.
std::vector<TimeInterval> FindSteadyRuns(const LoadcellLog& log, const Blocks& blocks,
                                         const std::vector<std::size_t>& existing, const PlateauRate& plateau,
                                         const FlowRateOptions& options, FlowRateResult* res) {
  const double t_first = log.time_s.front(), t_last = log.time_s.back();
  const double margin = options.edge_margin_s;
  const std::vector<double>& rate = plateau.rate;
  std::vector<TimeInterval> runs;
  auto close_run = [&](double a, double b, bool trim_a, bool trim_b) {
    TimeInterval iv{a + (trim_a ? margin : 0.0), b - (trim_b ? margin : 0.0)};
    if (iv.end_s - iv.start_s >= options.min_segment_s) runs.push_back(iv);
  };
  bool in_run = false;
  double a = 0.0, b = 0.0;
  if (!options.window_s) {
    for (std::size_t j : existing) {
      const bool ok = std::isfinite(rate[j]) && std::abs(rate[j] - plateau.q_ref_kg_s) <= plateau.tol_kg_s;
      if (ok) {
        if (!in_run) a = blocks.time_s[j];
        b = blocks.time_s[j];
        in_run = true;
      } else if (in_run) {
        close_run(a, b, true, true);
        in_run = false;
      }
    }
    if (in_run) close_run(a, b, true, true);
    return runs;
  }
  res->user_window = true;
  const double wa = options.window_s->first, wb = options.window_s->second;
  if (wb <= t_first || wa >= t_last)
    throw InputError(fmt::format("{}: window {}:{} s lies outside the data ({:.4g} .. {:.4g} s)", log.source, wa, wb,
                                 t_first, t_last));
  bool trim_a = false;
  for (std::size_t j : existing) {
    const double t = blocks.time_s[j];
    if (t < wa || t > wb) continue;
    const bool stopped = std::isfinite(rate[j]) && rate[j] < 0.5 * plateau.q_ref_kg_s;
    if (!stopped) {
      if (!in_run) a = trim_a ? t : std::max(wa, t_first);
      b = t;
      in_run = true;
    } else {
      if (in_run) close_run(a, b, trim_a, true);
      in_run = false;
      trim_a = true;
    }
  }
  if (in_run) close_run(a, std::min(wb, t_last), trim_a, false);
  return runs;
}

// Step 5, interruptions: what lies between two kept runs, with the lowest local rate inside
// (stopped_s and kind follow from the fitted intercepts, FitSteadyWindow).
std::vector<Interruption> InterruptionsBetweenRuns(const Blocks& blocks, const std::vector<std::size_t>& existing,
                                                   const std::vector<double>& rate,
                                                   const std::vector<TimeInterval>& runs) {
  std::vector<Interruption> out;
  for (std::size_t k = 1; k < runs.size(); ++k) {
    Interruption in;
    in.start_s = runs[k - 1].end_s;
    in.end_s = runs[k].start_s;
    in.min_rate_kg_s = std::numeric_limits<double>::infinity();
    for (std::size_t j : existing) {
      const double t = blocks.time_s[j];
      if (t <= in.start_s || t >= in.end_s || !std::isfinite(rate[j])) continue;
      in.min_rate_kg_s = std::min(in.min_rate_kg_s, rate[j]);
    }
    if (!std::isfinite(in.min_rate_kg_s)) in.min_rate_kg_s = kNaN;
    out.push_back(in);
  }
  return out;
}

// The robust fit of the steady window and the quantities of its sandwich error.
struct SteadyWindowFit {
  std::vector<std::size_t> used;  // log index of each fitted sample
  std::vector<int> seg_of;        // its run
  std::vector<double> x, y;       // t_i - t_ref [s], m_i - m_first [kg]
  HuberLineFit fit;
  double q_kg_s = kNaN;           // the slope
  std::vector<double> resid;      // r_i = y_i - q x_i - c_k [kg]
  std::vector<double> psi;        // Huber scores psi_i = w_i r_i [kg]
  std::vector<double> tbar;       // per run: mean x of the samples inside the Huber threshold
  std::vector<double> wsum;       // per run: their number
  std::vector<char> breaks;       // 1 at the first sample of each run
  double a00 = 0.0;               // sum over samples inside the threshold of (x_i - tbar_k)^2 [s^2]
  double sum_sq = 0.0;            // sum r_i^2 [kg^2]
};

// Fit (docs: "Fit and error model"): m_i = Q (t_i - t_ref) + c_k over the non-spike samples of
// the runs, one intercept per run, by FitHuberLine; then the terms of the M-estimator sandwich
// q - Q = sum_i a_i psi_i with a_i = (t_i - tbar_k) / a00, a00 = sum psi'_j (t_j - tbar_k)^2
// (Frisch-Waugh: one intercept per run), psi'_i = 1 inside the Huber threshold, else 0. Also the
// naive error scale / sqrt(a00) and the flow time lost in each interruption,
// stopped_s = (c_k - c_{k+1}) / Q (a pause of P seconds shifts the next line down by Q P).
SteadyWindowFit FitSteadyWindow(const LoadcellLog& log, const std::vector<char>& spike,
                                const std::vector<TimeInterval>& runs, FlowRateResult* res) {
  SteadyWindowFit f;
  std::size_t k = 0;
  for (std::size_t i = 0; i < log.size(); ++i) {
    const double t = log.time_s[i];
    while (k < runs.size() && t > runs[k].end_s) ++k;
    if (k == runs.size()) break;
    if (t < runs[k].start_s) continue;
    if (spike[i]) {
      ++res->n_spikes_in_window;
      continue;
    }
    f.used.push_back(i);
    f.seg_of.push_back(static_cast<int>(k));
  }
  const std::size_t nu = f.used.size();
  if (nu < runs.size() + 1 + 10) NoSteadyPart(log, fmt::format("only {} samples in the steady window", nu));
  double t_ref = 0.0;
  for (std::size_t i : f.used) t_ref += log.time_s[i];
  t_ref /= static_cast<double>(nu);
  const double y_ref = log.mass_kg[f.used.front()];
  f.x.resize(nu);
  f.y.resize(nu);
  for (std::size_t r = 0; r < nu; ++r) {
    f.x[r] = log.time_s[f.used[r]] - t_ref;
    f.y[r] = log.mass_kg[f.used[r]] - y_ref;
  }
  f.fit = FitHuberLine(f.x, f.y, f.seg_of, static_cast<int>(runs.size()));
  const double q = f.q_kg_s = f.fit.slope;
  f.resid.resize(nu);
  f.psi.resize(nu);
  std::vector<char> inside(nu);
  std::vector<double> tsum(runs.size(), 0.0);
  f.wsum.assign(runs.size(), 0.0);
  for (std::size_t r = 0; r < nu; ++r) {
    f.resid[r] = f.y[r] - q * f.x[r] - f.fit.intercepts[f.seg_of[r]];
    const double w = f.fit.weights[r];
    f.psi[r] = w * f.resid[r];
    inside[r] = w > 1.0 - 1e-12;
    if (!inside[r]) ++res->n_downweighted;
    if (inside[r]) {
      tsum[f.seg_of[r]] += f.x[r];
      f.wsum[f.seg_of[r]] += 1.0;
    }
    f.sum_sq += f.resid[r] * f.resid[r];
  }
  f.tbar.assign(runs.size(), 0.0);
  for (std::size_t j = 0; j < runs.size(); ++j) f.tbar[j] = f.wsum[j] > 0 ? tsum[j] / f.wsum[j] : 0.0;
  for (std::size_t r = 0; r < nu; ++r)
    if (inside[r]) f.a00 += (f.x[r] - f.tbar[f.seg_of[r]]) * (f.x[r] - f.tbar[f.seg_of[r]]);
  f.breaks.assign(nu, 0);
  for (std::size_t r = 0; r < nu; ++r) f.breaks[r] = (r == 0 || f.seg_of[r] != f.seg_of[r - 1]) ? 1 : 0;
  res->q_se_naive_kg_s = f.fit.scale / std::sqrt(f.a00);  // robust scale, independent residuals
  for (std::size_t j = 0; j < res->interruptions.size(); ++j) {
    Interruption& in = res->interruptions[j];
    in.stopped_s = (f.fit.intercepts[j] - f.fit.intercepts[j + 1]) / q;
    in.kind = in.stopped_s > kPauseMin_s ? "pause" : "unsteady";
  }
  if (!f.fit.converged || !std::isfinite(q) || !(f.a00 > 0.0))
    throw NumericalError(fmt::format("{}: robust fit of the steady part failed: {} (slope {}, {} samples, {} iterations)",
                                     log.source, f.fit.converged ? "degenerate design" : "no convergence", q, nu,
                                     f.fit.iterations));
  return f;
}

// Standard error, batch (cluster) sandwich: the influence sum_i a_i psi_i is summed over
// consecutive batches of `batch_s` inside each run; batches much longer than the noise
// correlation time are nearly independent, so Var(q) = sum_b (sum_{i in b} a_i psi_i)^2 / (1 - h_b)^power
// over the G batches (*batches), and the interval uses Student's t with G - 1 degrees of freedom.
// Residual scores sum to zero over the fit, which biases the batch variance low, most for the
// batches at the ends of a run (high leverage). Each batch is scaled by 1 / (1 - h_b), h_b its
// leverage (intercept + slope, capped at max_h) — the jackknife-like "CR3" correction of
// cluster-robust errors (MacKinnon & White 1985; Bell & McCaffrey 2002).
// `power` 2: CR3, the error estimate; 1: CR2 (each batch / sqrt(1 - h_b)), nearly unbiased for
// independent batches at every batch length, so the variance-ratio test compares like with like.
// A run shorter than two batches keeps the batches of error_batch_s: one batch holding most of a
// run has its residual sum pinned near 0 by the run's own intercept, and the leverage correction
// would blow it up (a 20-fold SE was seen after a knock). NaN with fewer than two batches.
double BatchSandwichVariance(const SteadyWindowFit& f, const LoadcellLog& log, const std::vector<TimeInterval>& runs,
                             double error_batch_s, double batch_s, int power, double max_h, int* batches) {
  std::vector<double> batch_sum, batch_leverage;
  int current_seg = -1;
  double batch_start = 0.0;
  for (std::size_t r = 0; r < f.used.size(); ++r) {
    const double t = log.time_s[f.used[r]];
    const int seg = f.seg_of[r];
    const double run_s = runs[seg].end_s - runs[seg].start_s;
    const double length = run_s >= 2.0 * batch_s ? batch_s : error_batch_s;
    if (seg != current_seg || t >= batch_start + length) {
      batch_sum.push_back(0.0);
      batch_leverage.push_back(0.0);
      current_seg = seg;
      batch_start = t;
    }
    const double d = f.x[r] - f.tbar[seg];
    batch_sum.back() += d / f.a00 * f.psi[r];
    batch_leverage.back() += 1.0 / std::max(f.wsum[seg], 1.0) + d * d / f.a00;
  }
  double v = 0.0;
  for (std::size_t b = 0; b < batch_sum.size(); ++b) {
    const double h = std::min(batch_leverage[b], max_h);
    v += batch_sum[b] * batch_sum[b] / std::pow(1.0 - h, power);
  }
  *batches = static_cast<int>(batch_sum.size());
  return *batches > 1 ? v : kNaN;
}

// The slope's error as it is widened step by step: Var(q) and the batches that give its degrees
// of freedom, and the 1 s estimate it started from.
struct SlopeError {
  double variance = kNaN;        // Var(q) of the interval [kg^2/s^2]
  int batches = 0;               // G: Student's t with G - 1 degrees of freedom
  double short_variance = kNaN;  // the error_batch_s (1 s) estimate, before any widening
  int short_batches = 0;
  double TQuantile(double confidence) const {
    return batches > 1 ? gsl_cdf_tdist_Pinv(0.5 + 0.5 * confidence, batches - 1.0) : kNaN;
  }
};

// Slowly varying noise, the variance-ratio test. Noise correlated over more than a batch (1/f,
// drift, a settling container) makes the batches dependent and Var(q) too small. The same
// estimate with batches of L = 2, 4, 8, ... times error_batch_s (while there are >= 4 of them and
// L <= half the steady duration), CR2 on both sides: without correlation beyond a batch,
// V(L) / V(1) follows about an F(G_L - 1, G_1 - 1) law. A ratio above max(kMinVarianceRatio, its
// kVarianceRatioLevel quantile) means correlation beyond what the error model assumes; the error is
// then the largest such CR3 variance (leverage capped at kMaxLongBatchLeverage) with its own, fewer,
// batches, flagged "error_widened". (Scaling the 1 s estimate by the ratio instead, or asking
// every longer batch length to show a ratio above 1, gave only 83-88 % coverage with drift and
// settling.)
void WidenForSlowNoise(const SteadyWindowFit& f, const LoadcellLog& log, const std::vector<TimeInterval>& runs,
                       const FlowRateOptions& options, SlopeError* err, FlowRateResult* res) {
  res->error_variance_ratio = 1.0;
  res->error_batch_used_s = options.error_batch_s;
  const double var_short = err->variance;
  if (!(std::isfinite(var_short) && var_short > 0.0)) return;
  double best = var_short;
  int g1 = 0;
  const double v1 = BatchSandwichVariance(f, log, runs, options.error_batch_s, options.error_batch_s, 1, 0.9, &g1);
  struct Longer {
    double batch_s, ratio, variance;
    int batches;
  };
  std::vector<Longer> longer;
  for (double batch_s = 2.0 * options.error_batch_s;; batch_s *= 2.0) {
    int gl = 0;
    const double vl2 = BatchSandwichVariance(f, log, runs, options.error_batch_s, batch_s, 1, 0.9, &gl);
    if (gl < 4 || !std::isfinite(vl2) || batch_s > 0.5 * res->steady_duration_s) break;
    int g3 = 0;
    const double v3 = BatchSandwichVariance(f, log, runs, options.error_batch_s, batch_s, 2, kMaxLongBatchLeverage, &g3);
    longer.push_back({batch_s, vl2 / v1, v3, gl});
    res->error_variance_ratio = std::max(res->error_variance_ratio, vl2 / v1);
  }
  int batches = err->batches;
  for (const Longer& l : longer) {
    if (l.ratio > std::max(kMinVarianceRatio, gsl_cdf_fdist_Pinv(kVarianceRatioLevel, l.batches - 1.0, g1 - 1.0)) &&
        l.variance > best) {
      best = l.variance;
      res->error_batch_used_s = l.batch_s;
      batches = l.batches;
    }
  }
  if (!(best > var_short)) return;
  LogInfo("{}: the residuals are correlated beyond {:g} s batches (variance ratio {:.3g}); the standard error "
          "is taken from {:g} s batches ({} of them) and is {:.3g} times larger",
          log.source, options.error_batch_s, best / var_short, res->error_batch_used_s, batches,
          std::sqrt(best / var_short));
  err->variance = best;
  err->batches = batches;
  res->flags.push_back("error_widened");
}

// A trend of the local rate across the steady part (a drifting rate, a wandering or settling
// reading): the curvature b of the mass line, from the same residual scores (FitRateTrend), and
// the rate's change dr = 2 b T over the longest run. When |b / se(b)| > kTrendMinZ the interval's
// half-width is at least sqrt((t_1 SE_1)^2 + (kTrendAllowance dr)^2), SE_1 the 1 s error and t_1
// its Student quantile, used when wider than the interval so far (trend_allowance; the SE is then
// the half-width / t_1); beyond kTrendEvidentZ the trend is flagged "rate_trend".
void ApplyTrendAllowance(const SteadyWindowFit& f, const LoadcellLog& log, const std::vector<TimeInterval>& runs,
                         const FlowRateOptions& options, SlopeError* err, FlowRateResult* res) {
  const RateTrend trend = FitRateTrend(f.x, f.tbar, f.seg_of, f.psi, f.used, log.time_s, runs, options.error_batch_s);
  res->rate_change_kg_s = trend.change_kg_s;
  res->rate_change_z = trend.z;
  if (std::isfinite(err->short_variance) && err->short_batches > 1 && std::abs(trend.z) > kTrendMinZ) {
    const double t1 = gsl_cdf_tdist_Pinv(0.5 + 0.5 * options.confidence, err->short_batches - 1.0);
    const double half = std::hypot(t1 * std::sqrt(err->short_variance), kTrendAllowance * trend.change_kg_s);
    if (!(half <= err->TQuantile(options.confidence) * std::sqrt(err->variance))) {
      err->variance = (half / t1) * (half / t1);
      err->batches = err->short_batches;
      res->error_batch_used_s = options.error_batch_s;
      res->trend_allowance = true;
    }
  }
  if (std::abs(trend.z) > kTrendEvidentZ) {
    LogInfo("{}: the local rate changes by {:.3g} g/s ({:.2g} standard errors) across the steady part{}", log.source,
            trend.change_kg_s * 1e3, trend.z, res->trend_allowance ? "; the interval allows for that change" : "");
    res->flags.push_back("rate_trend");
  }
}

// A slow wander of the reading (EstimateWander): its share s_w^2 K of the slope's error is added
// to the 1 s batch variance (which holds the short-correlated noise; it sees little of the wander,
// so the sum counts it about once), Var = SE_1^2 + s_w^2 K with the 1 s batches' degrees of
// freedom, and used when that interval is wider than the one so far (wander_in_error, flag
// "error_widened").
void ApplyWanderTerm(const SteadyWindowFit& f, const FlowRateOptions& options, SlopeError* err, FlowRateResult* res) {
  const std::size_t nu = f.x.size();
  std::vector<double> a(nu);
  for (std::size_t r = 0; r < nu; ++r) a[r] = (f.x[r] - f.tbar[f.seg_of[r]]) / f.a00;
  const Wander wander = EstimateWander(f.x, a, f.resid, f.seg_of, options.error_batch_s);
  res->wander_kg2_per_s = wander.diffusion_kg2_s;
  res->wander_se_kg_s = std::sqrt(wander.slope_variance);
  if (!(std::isfinite(err->short_variance) && err->short_batches > 1 && wander.slope_variance > 0.0)) return;
  const double v = err->short_variance + wander.slope_variance;
  const double t1 = gsl_cdf_tdist_Pinv(0.5 + 0.5 * options.confidence, err->short_batches - 1.0);
  if (t1 * std::sqrt(v) <= err->TQuantile(options.confidence) * std::sqrt(err->variance)) return;
  err->variance = v;
  err->batches = err->short_batches;
  res->error_batch_used_s = options.error_batch_s;
  res->wander_in_error = true;
  res->trend_allowance = false;  // the interval is now this one
  if (std::find(res->flags.begin(), res->flags.end(), "error_widened") == res->flags.end())
    res->flags.push_back("error_widened");
}

// The slope with its error and interval q +- t_{(1+confidence)/2, G-1} SE, and the residuals'
// diagnostics: RMS, lag-1 correlation within runs, and the order of an AIC autoregression of the
// Huber scores (LongRunVariance; the diagnostic noise_ar_order only, the error is the batches').
void SetSlopeAndDiagnostics(const SteadyWindowFit& f, const LoadcellLog& log, const SlopeError& err,
                            const FlowRateOptions& options, FlowRateResult* res) {
  const std::size_t nu = f.used.size();
  int ar_order = 0;
  LongRunVariance(f.psi, f.breaks, &ar_order, nullptr);
  res->noise_ar_order = ar_order;
  res->error_batches = err.batches;
  const double t_quantile = err.TQuantile(options.confidence);
  const double q = f.q_kg_s;
  res->q_kg_s = q;
  res->q_se_kg_s = std::sqrt(err.variance);
  if (!std::isfinite(res->q_se_kg_s) || !(res->q_se_kg_s > 0.0))
    throw NumericalError(fmt::format("{}: the standard error of the slope is {} (degenerate residuals)", log.source, res->q_se_kg_s));
  res->ci_t_quantile = t_quantile;
  res->q_ci95_low_kg_s = q - t_quantile * res->q_se_kg_s;
  res->q_ci95_high_kg_s = q + t_quantile * res->q_se_kg_s;
  res->n_used = static_cast<std::int64_t>(nu);
  res->residual_rms_kg = std::sqrt(f.sum_sq / static_cast<double>(nu));
  double num = 0.0, den = 0.0;
  for (std::size_t r = 1; r < nu; ++r)
    if (!f.breaks[r]) num += f.resid[r] * f.resid[r - 1];
  for (std::size_t r = 0; r < nu; ++r) den += f.resid[r] * f.resid[r];
  res->residual_lag1_correlation = den > 0.0 ? num / den : 0.0;
}

// The flowing period: the first and the last block whose local rate exceeds Q_ref / 2 (NaN when
// none does).
std::pair<double, double> FlowingPeriod(const Blocks& blocks, const std::vector<std::size_t>& existing,
                                        const PlateauRate& plateau) {
  double t_on = kNaN, t_off = kNaN;
  for (std::size_t j : existing) {
    if (std::isfinite(plateau.rate[j]) && plateau.rate[j] > 0.5 * plateau.q_ref_kg_s) {
      if (!std::isfinite(t_on)) t_on = blocks.time_s[j];
      t_off = blocks.time_s[j];
    }
  }
  return {t_on, t_off};
}

// Flow time lost over a low-rate run of blocks [first, last]: span minus the mass gained over it
// divided by Q_ref, from the block pairs a - i, b + i (i = 0..half; a, b the non-empty blocks
// half a rate window outside the run), the median of them, so that a knock decaying near one end
// does not pass for a step of the mass line.
double LostFlowTime(const Blocks& blocks, std::size_t first, std::size_t last, std::size_t half, double q_ref,
                    std::size_t* a_out, std::size_t* b_out) {
  const std::size_t nb = blocks.count.size();
  std::size_t a = first >= half ? first - half : 0;
  while (a < first && blocks.count[a] == 0) ++a;
  std::size_t b = std::min(nb - 1, last + half);
  while (b > last && blocks.count[b] == 0) --b;
  std::vector<double> losts;
  for (std::size_t i = 0; i <= half; ++i) {
    if (a < i || b + i >= nb || blocks.count[a - i] == 0 || blocks.count[b + i] == 0) continue;
    losts.push_back(blocks.time_s[b + i] - blocks.time_s[a - i] - (blocks.mass_kg[b + i] - blocks.mass_kg[a - i]) / q_ref);
  }
  *a_out = a;
  *b_out = b;
  return losts.empty() ? 0.0 : Median(losts);
}

// Step 5, stops of the flow that do not lie between two fitted runs (e.g. before the first one):
// runs of blocks below Q_ref - tol strictly inside the flowing period [t_on, t_off], whose lost
// flow time (LostFlowTime) exceeds max(kPauseMin_s, 5 sigma_rate T / Q_ref) (the noise of the mass
// difference over the span is about sigma_rate T). Runs within two rate windows + edge margin of
// the start or the end of the flowing period are the start transient and the drain, not pauses;
// a stop overlapping a known interruption or a fitted run is not added again.
void FindPausesOutsideRuns(const LoadcellLog& log, const Blocks& blocks, const std::vector<std::size_t>& existing,
                           const PlateauRate& plateau, double t_on, double t_off, double block_s,
                           const FlowRateOptions& options, FlowRateResult* res) {
  const double rate_window_s = plateau.rate_window_s, q_ref = plateau.q_ref_kg_s;
  const double low = q_ref - plateau.tol_kg_s;
  const std::vector<double>& rate = plateau.rate;
  const std::size_t half = std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(0.5 * rate_window_s / block_s)));
  std::vector<std::size_t> inside_bins;
  for (std::size_t j : existing)
    if (blocks.time_s[j] >= t_on && blocks.time_s[j] <= t_off && std::isfinite(rate[j])) inside_bins.push_back(j);
  // The start transient (impact of the first grains, build-up) lasts about one rate window; the
  // mass differences reach up to two rate windows beyond the run.
  const double guard_s = 2.0 * rate_window_s + options.edge_margin_s;
  std::vector<Interruption> extra;
  std::size_t k = 0;
  while (k < inside_bins.size()) {
    if (rate[inside_bins[k]] >= low) {
      ++k;
      continue;
    }
    std::size_t e = k;
    double min_rate = rate[inside_bins[k]];
    while (e + 1 < inside_bins.size() && rate[inside_bins[e + 1]] < low) {
      ++e;
      min_rate = std::min(min_rate, rate[inside_bins[e]]);
    }
    const double core_a = blocks.time_s[inside_bins[k]], core_b = blocks.time_s[inside_bins[e]];
    const bool after_start = core_a > t_on + guard_s && core_b < t_off - guard_s;
    LogDebug("{}: low-rate run {:.2f}..{:.2f} s (after start: {})", log.source, core_a, core_b, after_start);
    if (k > 0 && e + 1 < inside_bins.size() && after_start) {
      std::size_t a = 0, b = 0;
      const double lost = LostFlowTime(blocks, inside_bins[k], inside_bins[e], half, q_ref, &a, &b);
      LogDebug("{}: low local rate {:.2f}..{:.2f} s, lost flow time {:.3f} s", log.source, blocks.time_s[a], blocks.time_s[b], lost);
      if (lost > std::max(kPauseMin_s, 5.0 * plateau.sigma_rate_kg_s * rate_window_s / q_ref)) {
        Interruption in{blocks.time_s[a], blocks.time_s[b], min_rate, lost, "pause"};
        bool covered = false;
        for (const Interruption& known : res->interruptions)
          covered = covered || (known.start_s < in.end_s && in.start_s < known.end_s);
        for (const TimeInterval& seg : res->segments) covered = covered || (seg.start_s <= core_b && core_a <= seg.end_s);
        if (!covered) extra.push_back(in);
      }
    }
    k = e + 1;
  }
  for (const Interruption& in : extra) res->interruptions.push_back(in);
  std::sort(res->interruptions.begin(), res->interruptions.end(),
            [](const Interruption& x, const Interruption& y) { return x.start_s < y.start_s; });
}

// Tare: the plateau (Plateau: median and its error) before t_on - T/2 - block_s; the final mass:
// the plateau after t_off + T + 2 block_s; discharged mass = final - tare, errors in quadrature.
// Flags "no_tare" and "no_end_of_flow" when either is missing.
void MeasureTareAndDischarge(const LoadcellLog& log, const std::vector<char>& spike, double t_on, double t_off,
                             double rate_window_s, double block_s, double quantum_kg, FlowRateResult* res) {
  const double t_first = log.time_s.front(), t_last = log.time_s.back();
  res->tare_kg = res->tare_se_kg = res->discharged_mass_kg = res->discharged_mass_se_kg = kNaN;
  double final_kg = kNaN, final_se = kNaN;
  const bool have_tare = std::isfinite(t_on) && Plateau(log, spike, t_first, t_on - 0.5 * rate_window_s - block_s,
                                                        quantum_kg, &res->tare_kg, &res->tare_se_kg);
  const bool have_final = std::isfinite(t_off) && Plateau(log, spike, t_off + rate_window_s + 2 * block_s, t_last + 1.0,
                                                          quantum_kg, &final_kg, &final_se);
  if (!have_tare) {
    res->tare_kg = res->tare_se_kg = kNaN;
    res->flags.push_back("no_tare");
  }
  if (!have_final) res->flags.push_back("no_end_of_flow");
  if (have_tare && have_final) {
    res->discharged_mass_kg = final_kg - res->tare_kg;
    res->discharged_mass_se_kg = std::hypot(final_se, res->tare_se_kg);
  }
}

// The remaining flags (pause, unsteady, gaps, spikes, user_window) and the log line of each
// interruption.
void FlagInterruptionsAndArtefacts(const LoadcellLog& log, FlowRateResult* res) {
  bool any_pause = false, any_unsteady = false;
  for (const Interruption& in : res->interruptions) (in.kind == "pause" ? any_pause : any_unsteady) = true;
  if (any_pause) res->flags.push_back("pause");
  if (any_unsteady) res->flags.push_back("unsteady");
  if (log.n_gaps > 0) res->flags.push_back("gaps");
  if (res->n_spikes > 0) res->flags.push_back("spikes");
  if (res->user_window) res->flags.push_back("user_window");
  for (const Interruption& in : res->interruptions)
    LogInfo("{}: flow {} between {:.2f} and {:.2f} s (stopped {:.2f} s), not averaged over", log.source, in.kind,
            in.start_s, in.end_s, in.stopped_s);
}

}  // namespace

// The steps in order (docs/loadcell.md, "The steady window (algorithm)" and "Fit and error model").
FlowRateResult EstimateFlowRate(const LoadcellLog& log, const FlowRateOptions& options) {
  std::string why;
  if (!options.Validate(&why)) throw InputError(fmt::format("{}: flow-rate options: {}", log.source, why));
  const std::size_t n = log.size();
  HOPPER_CHECK(log.mass_kg.size() == n && n >= 3) << "log with " << n << " samples";

  FlowRateResult res;
  res.n_samples = static_cast<std::int64_t>(n);
  double dt = log.median_interval_s;
  if (!(dt > 0.0)) dt = (log.time_s.back() - log.time_s.front()) / static_cast<double>(n - 1);
  const double block_s = std::max(options.block_s, 5.0 * dt);

  // 1. Blocks and spikes.
  std::vector<char> spike;
  const Blocks blocks = MarkSpikesAndBlock(log, options, block_s, &spike, &res);
  const std::vector<std::size_t> existing = NonEmptyBlocks(blocks);
  if (existing.size() < 5) NoSteadyPart(log, fmt::format("the log spans only {} blocks of {:.3g} s", existing.size(), block_s));

  // 2.-3. Local rates and the plateau rate.
  const double quantum_kg = ReadingQuantum(log);
  res.reading_quantum_kg = quantum_kg;
  const PlateauRate plateau = FindPlateauRate(log, blocks, existing, std::max(options.rate_window_s, 2.0 * block_s),
                                              block_s, quantum_kg, options);
  res.q_reference_kg_s = plateau.q_ref_kg_s;
  res.rate_window_used_s = plateau.rate_window_s;

  // 4. Steady runs (or 6. the user window); 5. the interruptions between them.
  const std::vector<TimeInterval> runs = FindSteadyRuns(log, blocks, existing, plateau, options, &res);
  for (const TimeInterval& iv : runs) res.steady_duration_s += iv.end_s - iv.start_s;
  if (runs.empty() || res.steady_duration_s < options.min_steady_s)
    NoSteadyPart(log, fmt::format("{:.3g} s of steady flow found (at plateau rate {:.4g} g/s), expected at least {:.3g} s",
                                  res.steady_duration_s, plateau.q_ref_kg_s * 1e3, options.min_steady_s));
  res.segments = runs;
  res.window_start_s = runs.front().start_s;
  res.window_end_s = runs.back().end_s;
  res.interruptions = InterruptionsBetweenRuns(blocks, existing, plateau.rate, runs);

  // Fit, and the standard error: 1 s batches, the variance-ratio test, the trend allowance, the
  // wander term.
  const SteadyWindowFit fit = FitSteadyWindow(log, spike, runs, &res);
  SlopeError err;
  err.variance = BatchSandwichVariance(fit, log, runs, options.error_batch_s, options.error_batch_s, 2, 0.9, &err.batches);
  err.short_variance = err.variance;
  err.short_batches = err.batches;
  WidenForSlowNoise(fit, log, runs, options, &err, &res);
  ApplyTrendAllowance(fit, log, runs, options, &err, &res);
  ApplyWanderTerm(fit, options, &err, &res);
  SetSlopeAndDiagnostics(fit, log, err, options, &res);
  // Is there a flow at all? Judged with the 1 s error: a trend of the rate widens the interval
  // but does not make the flow doubtful.
  const double se_flow = std::isfinite(err.short_variance) ? std::sqrt(err.short_variance) : res.q_se_kg_s;
  if (fit.q_kg_s < 10.0 * se_flow)
    NoSteadyPart(log, fmt::format("the fitted rate {:.4g} +- {:.2g} g/s is not significantly positive", fit.q_kg_s * 1e3,
                                  se_flow * 1e3));

  // 5. Stops outside the fitted runs; tare and final plateau; flags.
  const auto [t_on, t_off] = FlowingPeriod(blocks, existing, plateau);
  if (std::isfinite(t_on)) FindPausesOutsideRuns(log, blocks, existing, plateau, t_on, t_off, block_s, options, &res);
  MeasureTareAndDischarge(log, spike, t_on, t_off, plateau.rate_window_s, block_s, quantum_kg, &res);
  FlagInterruptionsAndArtefacts(log, &res);
  return res;
}

}  // namespace hopper::loadcell
