// Flow-rate statistics: cumulative count, MSER-5 warm-up detection, automated blocking error.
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

const char* ToString(FlowStatus status) {
  switch (status) {
    case FlowStatus::kSteady:
      return "steady";
    case FlowStatus::kNotSteady:
      return "not_steady";
    case FlowStatus::kTooShort:
      return "too_short";
    case FlowStatus::kClogged:
      return "clogged";
  }
  return "?";
}

BlockingResult BlockingStandardError(const std::vector<double>& series) {
  HOPPER_CHECK(series.size() >= 16) << "blocking needs >= 16 values, got " << series.size();
  // Largest power of two that fits; keep the last values (furthest from the warm-up).
  int k = 0;
  while ((std::size_t{2} << k) <= series.size()) ++k;
  const std::size_t n0 = std::size_t{1} << k;
  std::vector<double> x(series.end() - static_cast<std::ptrdiff_t>(n0), series.end());

  BlockingResult r;
  r.samples_used = n0;
  r.mean = std::accumulate(x.begin(), x.end(), 0.0) / static_cast<double>(n0);
  std::vector<double> s2(k), gamma(k), n(k);
  for (int j = 0; j < k; ++j) {
    const double nj = static_cast<double>(x.size());
    double var = 0, cov = 0;
    for (std::size_t i = 0; i < x.size(); ++i) var += (x[i] - r.mean) * (x[i] - r.mean);
    for (std::size_t i = 0; i + 1 < x.size(); ++i) cov += (x[i] - r.mean) * (x[i + 1] - r.mean);
    s2[j] = var / nj;
    gamma[j] = cov / nj;
    n[j] = nj;
    r.standard_error_by_level.push_back(std::sqrt(var / (nj * (nj - 1))));
    std::vector<double> half(x.size() / 2);
    for (std::size_t i = 0; i < half.size(); ++i) half[i] = 0.5 * (x[2 * i] + x[2 * i + 1]);
    x.swap(half);
  }
  r.naive_standard_error = std::sqrt(s2[0] / n[0]);
  // Jonsson (2018) eq. (19): M_j = Σ_{i>=j} n_i ((n_i-1) s_i²/n_i² + γ_i)² / s_i⁴.
  std::vector<double> m(k, 0.0);
  for (int j = k - 1; j >= 0; --j) {
    const double term = s2[j] > 0 ? n[j] * std::pow((n[j] - 1) * s2[j] / (n[j] * n[j]) + gamma[j], 2) / (s2[j] * s2[j]) : 0;
    m[j] = term + (j + 1 < k ? m[j + 1] : 0.0);
  }
  int chosen = k - 1;
  for (int j = 0; j < k; ++j) {
    if (m[j] < gsl_cdf_chisq_Pinv(0.99, static_cast<double>(k - j))) {
      chosen = j;
      break;
    }
  }
  r.level = chosen;
  // Conservative plateau: the largest estimate among the chosen level and the next two that
  // still have >= 32 blocks. Jonsson's level alone under-covers strongly correlated series
  // (correlation times ~5 % of the series), because the error estimate at the first
  // acceptable level is still biased low by about tau/B.
  double se = std::sqrt(s2[chosen] / n[chosen]);
  for (int j = chosen + 1; j < std::min(k, chosen + 3); ++j)
    if (n[j] >= 32) se = std::max(se, std::sqrt(s2[j] / n[j]));
  r.standard_error = se;
  return r;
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
  // Stationarity of the window: its two halves must agree within 3 combined standard errors
  // (MSER cuts a transient at the start but does not detect a slow drift).
  const std::size_t half = steady.size() / 2;
  const BlockingResult first = BlockingStandardError(std::vector<double>(steady.begin(), steady.begin() + half));
  const BlockingResult second = BlockingStandardError(std::vector<double>(steady.end() - half, steady.end()));
  const double combined = std::hypot(first.standard_error, second.standard_error);
  q.drift_z = combined > 0 ? std::abs(second.mean - first.mean) / combined : 0.0;
  if (q.drift_z > 3.0) {
    q.status = FlowStatus::kNotSteady;
    q.message = fmt::format(
        "the flow rate drifts: the two halves of the window after t = {:.3f} s give {:.4g} and {:.4g} grains/s "
        "({:.1f} standard errors apart); run longer",
        q.warmup_s, first.mean, second.mean, q.drift_z);
    return q;
  }
  q.status = FlowStatus::kSteady;
  // The mean over all steady bins (the blocking uses the last 2^k of them for the error).
  q.rate_per_s = std::accumulate(steady.begin(), steady.end(), 0.0) / static_cast<double>(steady.size());
  q.rate_se_per_s = b.standard_error * std::sqrt(static_cast<double>(b.samples_used) / static_cast<double>(steady.size()));
  q.naive_se_per_s = b.naive_standard_error * std::sqrt(static_cast<double>(b.samples_used) / static_cast<double>(steady.size()));
  q.blocking_level = b.level;
  q.bins_used = steady.size();
  return q;
}

}  // namespace hopper::sim
