// Flow-rate statistics: cumulative count, MSER-5 warm-up detection, blocking error and its
// curve fit (the blocking itself: core/block_error.cpp).
// Equations and references in sim/include/sim/scene/flow_stats.hpp.
#include "sim/scene/flow_stats.hpp"

#include <fmt/format.h>
#include <gsl/gsl_cdf.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "core/error.hpp"

namespace hopper::sim {

// The drift test: the two half-window means may differ by up to 3 standard deviations.
constexpr double kDriftLimit = 3.0;
// The slow part of the blocking-curve fit counts only when it lowers chi² (of the white-noise
// fit) by more than this: about the 90th percentile of that drop for Poisson streams of
// 1 000-2 000 bins (the levels are correlated, so it is not a chi² quantile). Lower values
// make white noise look slow more often; higher ones miss real slow parts (the blocking
// estimate is then kept and under-covers; tests/sim/scene_flow_stats_test.cpp).
constexpr double kSlowSignificance = 10.0;
// Independent stretches of the slow part: one per kStretch correlation times.
constexpr double kStretch = 4.0;
// The largest correlation time fitted, as a fraction of the window.
constexpr double kTauMaxFraction = 0.25;

namespace {

// h(B) = 2 tau (1 - (tau/B)(1 - e^{-B/tau})): B Var(block mean) of a unit-variance
// exponentially correlated process; h -> B for B << tau, -> 2 tau for B >> tau.
double SlowShape(double block_s, double tau_s) {
  const double r = block_s / tau_s;
  if (r < 1e-6) return block_s * (1.0 - r / 3.0);
  return 2.0 * tau_s * (1.0 + std::expm1(-r) / r);
}

// One blocking level of the curve fit: m blocks of duration B over the span T_m = m B, and
// e = s²/m of the block means.
struct CurvePoint {
  double block_s, span_s, e, blocks;
};

}  // namespace

double BlockingCurveFit::G(double block_s) const {
  return white_per_s + (correlation_time_s > 0 ? slow_variance * SlowShape(block_s, correlation_time_s) : 0.0);
}

double BlockingCurveFit::StandardError(double window_s) const { return std::sqrt(G(window_s) / window_s); }

double BlockingCurveFit::Dof(double window_s) const {
  constexpr double kLarge = 1e6;
  const double slow = correlation_time_s > 0 ? slow_variance * SlowShape(window_s, correlation_time_s) : 0.0;
  if (!(slow > 0)) return kLarge;
  const double nu_slow = std::max(1.0, window_s / (kStretch * correlation_time_s) - 1.0);
  return std::min(kLarge, nu_slow * std::pow(G(window_s) / slow, 2));
}

BlockingCurveFit FitBlockingCurve(const std::vector<double>& series, double bin_s) {
  BlockingCurveFit fit;
  const std::size_t n = series.size();
  if (n < 64 || !(bin_s > 0)) return fit;
  // Block sizes 1, 2, 3, 4, 6, 8, 12, ... bins with >= 4 blocks, each over the last m k values.
  std::vector<CurvePoint> points;
  std::vector<std::size_t> sizes = {1};
  for (std::size_t base = 2; base <= n / 4; base *= 2) sizes.push_back(base), sizes.push_back(3 * base / 2);
  for (std::size_t k : sizes) {
    if (n / k < 4) continue;
    const std::size_t m = n / k, offset = n - m * k;
    std::vector<double> y(m, 0.0);
    for (std::size_t i = 0; i < m; ++i) {
      for (std::size_t j = 0; j < k; ++j) y[i] += series[offset + i * k + j];
      y[i] /= static_cast<double>(k);
    }
    const double mean = std::accumulate(y.begin(), y.end(), 0.0) / static_cast<double>(m);
    double ss = 0;
    for (double v : y) ss += (v - mean) * (v - mean);
    const double md = static_cast<double>(m);
    points.push_back({static_cast<double>(k) * bin_s, md * static_cast<double>(k) * bin_s, ss / (md * md), md});
  }
  double e_max = 0;
  for (const CurvePoint& p : points) e_max = std::max(e_max, p.e);
  if (points.size() < 4 || !(e_max > 0)) return fit;
  const double total_s = static_cast<double>(n) * bin_s;
  constexpr int kTauGrid = 80;
  // tau <= T/4: a slower modulation is hidden by the subtracted mean (for tau >> T only C/tau
  // is seen, and g(T) = A + C T is not determined), so such a curve is fitted at tau = T/4.
  const double tau_min = 0.5 * bin_s, tau_max = kTauMaxFraction * total_s;
  double best = std::numeric_limits<double>::infinity();
  const std::size_t np = points.size();
  // E[e] = (g(B) - g(T_m) B/T_m) / T_m with g = A + C h: x1 is the white part's term (h = B),
  // x2 (per tau) the slow part's.
  // Every fit starts from weights of the measured e (Var e = 2 e² / (m - 1)), then iterates
  // with those of its model.
  std::vector<double> x1(np), x2(np), w0(np), w(np), model(np);
  for (std::size_t i = 0; i < np; ++i) {
    x1[i] = (1.0 - points[i].block_s / points[i].span_s) / points[i].span_s;
    w0[i] = (points[i].blocks - 1.0) / (2.0 * std::pow(std::max(points[i].e, 1e-9 * e_max), 2));
  }
  // White noise only (C = 0), the reference for the significance of the slow part.
  double white_chi2 = std::numeric_limits<double>::infinity();
  {
    w = w0;
    double a = 0;
    for (int iteration = 0; iteration < 5; ++iteration) {
      double s11 = 0, b1 = 0;
      for (std::size_t i = 0; i < np; ++i) s11 += w[i] * x1[i] * x1[i], b1 += w[i] * x1[i] * points[i].e;
      a = b1 / s11;
      for (std::size_t i = 0; i < np; ++i) w[i] = (points[i].blocks - 1.0) / (2.0 * std::pow(a * x1[i], 2));
    }
    if (a > 0) {
      white_chi2 = 0;
      for (std::size_t i = 0; i < np; ++i) white_chi2 += w[i] * std::pow(points[i].e - a * x1[i], 2);
    }
  }
  for (int it = 0; it < kTauGrid; ++it) {
    const double tau = tau_min * std::pow(tau_max / tau_min, it / (kTauGrid - 1.0));
    for (std::size_t i = 0; i < np; ++i) {
      const CurvePoint& p = points[i];
      x2[i] = (SlowShape(p.block_s, tau) - SlowShape(p.span_s, tau) * p.block_s / p.span_s) / p.span_s;
    }
    w = w0;
    double a = 0, c = 0;
    bool valid = true;
    for (int iteration = 0; iteration < 5 && valid; ++iteration) {
      double s11 = 0, s12 = 0, s22 = 0, b1 = 0, b2 = 0;
      for (std::size_t i = 0; i < np; ++i) {
        s11 += w[i] * x1[i] * x1[i], s12 += w[i] * x1[i] * x2[i], s22 += w[i] * x2[i] * x2[i];
        b1 += w[i] * x1[i] * points[i].e, b2 += w[i] * x2[i] * points[i].e;
      }
      const double det = s11 * s22 - s12 * s12;
      a = det > 0 ? (b1 * s22 - b2 * s12) / det : -1.0;
      c = det > 0 ? (s11 * b2 - s12 * b1) / det : -1.0;
      if (a < 0 || c < 0) {  // the best fit on the boundary A = 0 or C = 0
        const double a_only = s11 > 0 ? std::max(0.0, b1 / s11) : 0.0;
        const double c_only = s22 > 0 ? std::max(0.0, b2 / s22) : 0.0;
        double chi_a = 0, chi_c = 0;
        for (std::size_t i = 0; i < np; ++i) {
          chi_a += w[i] * std::pow(points[i].e - a_only * x1[i], 2);
          chi_c += w[i] * std::pow(points[i].e - c_only * x2[i], 2);
        }
        if (chi_a <= chi_c) a = a_only, c = 0.0;
        else a = 0.0, c = c_only;
      }
      for (std::size_t i = 0; i < np; ++i) {
        model[i] = a * x1[i] + c * x2[i];
        if (!(model[i] > 0)) valid = false;
        w[i] = (points[i].blocks - 1.0) / (2.0 * model[i] * model[i]);
      }
    }
    if (!valid) continue;
    double chi2 = 0;
    for (std::size_t i = 0; i < np; ++i) chi2 += w[i] * std::pow(points[i].e - model[i], 2);
    if (chi2 < best) {
      best = chi2;
      fit.ok = true;
      fit.white_per_s = a;
      fit.slow_variance = c;
      fit.correlation_time_s = c > 0 ? tau : 0.0;
      fit.chi2_per_point = chi2 / static_cast<double>(np);
      fit.points = static_cast<int>(np);
    }
  }
  fit.white_only_chi2 = white_chi2;
  fit.chi2 = best;
  return fit;
}

MserResult MserTruncation(const std::vector<double>& series, std::size_t batch) {
  HOPPER_CHECK(batch >= 1);
  std::vector<double> b;
  for (std::size_t i = 0; i + batch <= series.size(); i += batch)
    b.push_back(std::accumulate(series.begin() + i, series.begin() + i + batch, 0.0) / static_cast<double>(batch));
  MserResult r;
  if (b.size() < 4) return r;
  const std::size_t nb = b.size();
  // Suffix sums make every MSER(d) O(1).
  std::vector<double> s1(nb + 1, 0.0), s2(nb + 1, 0.0);
  for (std::size_t i = nb; i-- > 0;) {
    s1[i] = s1[i + 1] + b[i];
    s2[i] = s2[i + 1] + b[i] * b[i];
  }
  const std::size_t d_max = nb / 2;
  double best = std::numeric_limits<double>::infinity();
  std::size_t best_d = 0;
  for (std::size_t d = 0; d <= d_max; ++d) {
    const double m = static_cast<double>(nb - d);
    const double mean = s1[d] / m;
    const double ss = std::max(0.0, s2[d] - m * mean * mean);
    const double mser = ss / (m * m);
    if (mser < best) best = mser, best_d = d;
  }
  r.truncation = best_d * batch;
  r.settled = best_d < d_max;
  return r;
}

std::vector<double> CumulativeCount(const std::vector<Crossing>& events, double t_begin, double t_end, double bin_s) {
  HOPPER_CHECK(bin_s > 0 && t_end >= t_begin);
  const std::size_t bins = static_cast<std::size_t>(std::floor((t_end - t_begin) / bin_s + 1e-9));
  std::vector<double> per_bin(bins, 0.0);
  double before = 0;
  for (const Crossing& c : events) {
    if (c.time_s < t_begin) {
      before += c.sign;
      continue;
    }
    const auto i = static_cast<std::size_t>((c.time_s - t_begin) / bin_s);
    if (i < bins) per_bin[i] += c.sign;
  }
  std::vector<double> cumulative(bins);
  double sum = before;
  for (std::size_t i = 0; i < bins; ++i) cumulative[i] = (sum += per_bin[i]);
  return cumulative;
}

FlowRateEstimate EstimateFlowRate(const std::vector<Crossing>& events, double t_begin, double t_end, double bin_s,
                                  double warmup_min_s) {
  FlowRateEstimate q;
  q.bin_s = bin_s;
  q.window_end_s = t_end;
  for (const Crossing& c : events) q.net_crossings += c.sign;
  const double start = t_begin + warmup_min_s;
  constexpr std::size_t kMinBins = 32;
  if (start >= t_end) {  // e.g. --duration-s shorter than time.warmup_min_s
    q.status = FlowStatus::kTooShort;
    q.message = fmt::format("the run ends at t = {:.4g} s, before the minimum warm-up ends (t = {:.4g} s); need >= {} bins of {} s after it",
                            t_end, start, kMinBins, bin_s);
    return q;
  }
  const std::vector<double> cumulative = CumulativeCount(events, start, t_end, bin_s);
  std::vector<double> rate(cumulative.size());
  // Net count before `start`, so the first bin's rate is its own crossings only.
  double previous = 0;
  for (const Crossing& c : events)
    if (c.time_s < start) previous += c.sign;
  for (std::size_t i = 0; i < cumulative.size(); ++i) {
    rate[i] = (cumulative[i] - previous) / bin_s;
    previous = cumulative[i];
  }
  long long crossings_after_start = 0;
  for (const Crossing& c : events)
    if (c.time_s >= start) crossings_after_start += c.sign;
  if (crossings_after_start <= 0) {  // nothing flowed: a zero series is no steady flow
    q.status = FlowStatus::kNoFlow;
    q.message = fmt::format("no grain passed the outlet from t = {:.4g} s (the end of the minimum warm-up) to t = {:.4g} s "
                            "({} net crossings in the whole run): the outlet is blocked or nothing drives the flow "
                            "(outlet barely wider than the grains, g* = 0, the pile not reaching the outlet)",
                            start, t_end, q.net_crossings);
    return q;
  }
  if (rate.size() < kMinBins) {
    q.status = FlowStatus::kTooShort;
    q.message = fmt::format("only {} bins of {} s after the minimum warm-up; need >= {}", rate.size(), bin_s, kMinBins);
    return q;
  }
  const MserResult mser = MserTruncation(rate, 5);
  q.warmup_s = start + static_cast<double>(mser.truncation) * bin_s;
  if (!mser.settled) {
    q.status = FlowStatus::kNotSteady;
    q.message = fmt::format("the flow rate is still drifting (MSER-5 truncation at the half-way limit, t = {:.3f} s); run longer",
                            q.warmup_s);
    return q;
  }
  const std::vector<double> steady(rate.begin() + static_cast<std::ptrdiff_t>(mser.truncation), rate.end());
  if (steady.size() < kMinBins) {
    q.status = FlowStatus::kTooShort;
    q.message = fmt::format("only {} steady bins after the detected warm-up; need >= {}", steady.size(), kMinBins);
    return q;
  }
  const BlockingResult b = BlockingStandardError(steady);
  const double window_s = static_cast<double>(steady.size()) * bin_s;
  const double subset = std::sqrt(static_cast<double>(b.samples_used) / static_cast<double>(steady.size()));  // to all bins
  // Plateau check: the fitted blocking curve at the block duration the blocking used must be
  // within 10 % of its value at the window (see the header).
  const BlockingCurveFit fit = FitBlockingCurve(steady, bin_s);
  const double used_block_s = static_cast<double>(b.block_length()) * bin_s;
  q.se_plateau = !fit.ok || !(fit.slow_variance > 0) || fit.white_only_chi2 - fit.chi2 < kSlowSignificance ||
                 fit.G(used_block_s) >= 0.9 * fit.G(window_s);
  q.correlation_time_s = fit.ok ? fit.correlation_time_s : 0.0;
  double se = b.StandardErrorOfAll(steady.size());
  if (q.se_plateau) {
    q.se_method = "blocking";
    q.se_dof = b.Dof();
  } else {
    q.se_method = "blocking_curve_fit";
    se = fit.StandardError(window_s);
    q.se_dof = fit.Dof(window_s);
  }
  // Stationarity of the window: its two halves must agree within 3 combined standard errors
  // (MSER cuts a transient at the start but does not detect a slow drift).
  const std::size_t half = steady.size() / 2;
  const std::vector<double> first_half(steady.begin(), steady.begin() + static_cast<std::ptrdiff_t>(half));
  const std::vector<double> second_half(steady.end() - static_cast<std::ptrdiff_t>(half), steady.end());
  const double first_mean = std::accumulate(first_half.begin(), first_half.end(), 0.0) / static_cast<double>(half);
  const double second_mean = std::accumulate(second_half.begin(), second_half.end(), 0.0) / static_cast<double>(half);
  // A fit at the largest correlation time allowed cannot tell a slow fluctuation from a
  // drift: then the blocking errors of the halves are used, as with the plateau.
  const bool tau_at_limit = !q.se_plateau && fit.correlation_time_s >= 0.99 * kTauMaxFraction * window_s;
  double combined = 0;
  if (q.se_plateau || tau_at_limit) {
    combined = std::hypot(BlockingStandardError(first_half).standard_error, BlockingStandardError(second_half).standard_error);
  } else {
    // Var(m2 - m1) = 2 g(L)/L - 2 Cov, Cov = C tau² (1 - e^{-L/tau})² / L² for adjacent windows.
    const double l = static_cast<double>(half) * bin_s, tau = fit.correlation_time_s;
    const double cov = fit.slow_variance * std::pow(tau * -std::expm1(-l / tau), 2) / (l * l);
    combined = std::sqrt(std::max(0.0, 2.0 * fit.G(l) / l - 2.0 * cov));
  }
  q.drift_z = combined > 0 ? std::abs(second_mean - first_mean) / combined : 0.0;
  if (q.drift_z > kDriftLimit) {
    q.status = FlowStatus::kNotSteady;
    q.message = fmt::format(
        "the flow rate drifts: the two halves of the window after t = {:.3f} s give {:.4g} and {:.4g} grains/s "
        "({:.1f} standard errors apart){}; run longer",
        q.warmup_s, first_mean, second_mean, q.drift_z,
        tau_at_limit ? fmt::format(" and Q fluctuates on time scales of a quarter of the window (>= {:.3g} s) or slower, "
                                   "which cannot be told from a drift",
                                   fit.correlation_time_s)
                     : std::string());
    return q;
  }
  q.status = FlowStatus::kSteady;
  // The mean over all steady bins (the blocking uses the last 2^k of them for the error).
  q.rate_per_s = std::accumulate(steady.begin(), steady.end(), 0.0) / static_cast<double>(steady.size());
  q.rate_se_per_s = se;
  q.rate_ci68_per_s = gsl_cdf_tdist_Pinv(0.5 + 0.5 * 0.6827, q.se_dof) * se;
  q.rate_ci95_per_s = gsl_cdf_tdist_Pinv(0.975, q.se_dof) * se;
  q.naive_se_per_s = b.naive_standard_error * subset;
  q.blocking_level = b.level;
  q.bins_used = steady.size();
  return q;
}

}  // namespace hopper::sim
