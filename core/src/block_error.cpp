// Blocking standard error of a correlated series (equations in core/block_error.hpp).
#include "core/block_error.hpp"

#include <gsl/gsl_cdf.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "core/error.hpp"

namespace hopper {

double BlockingResult::StandardErrorOfAll(std::size_t n) const {
  return n > 0 ? standard_error * std::sqrt(static_cast<double>(samples_used) / static_cast<double>(n)) : standard_error;
}

BlockingResult BlockingStandardError(const std::vector<double>& series) {
  HOPPER_CHECK(series.size() >= kBlockingMinValues) << "blocking needs >= " << kBlockingMinValues << " values, got " << series.size();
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
  // still have >= 32 blocks (the first acceptable level is biased low by about tau/B).
  double se = std::sqrt(s2[chosen] / n[chosen]);
  r.used_level = chosen;
  for (int j = chosen + 1; j < std::min(k, chosen + 3); ++j)
    if (n[j] >= 32 && std::sqrt(s2[j] / n[j]) > se) se = std::sqrt(s2[j] / n[j]), r.used_level = j;
  r.standard_error = se;
  return r;
}

}  // namespace hopper
