// Synthetic tables with known truth for the fit tests: y = law(x; truth) + Gaussian noise of
// standard deviation sigma_i, with sigma_i recorded as the measured standard error.
#pragma once

#include <array>
#include <random>
#include <vector>

#include "fit/fit_law.hpp"

namespace hopper::fit::test_data {

inline constexpr double kGStar = 2.5364;  // 9.8 sin 15°

// sigma_i = relative_sigma * |y_true| + absolute_sigma.
inline FitData MakeData(Law law, const std::array<double, 3>& truth, const std::vector<double>& x,
                        double relative_sigma, double absolute_sigma, std::mt19937_64& rng, double grain_mm = 2.0) {
  std::normal_distribution<double> normal(0.0, 1.0);
  FitData data;
  data.grain_mm = {grain_mm};
  for (double xi : x) {
    double y = 0;
    EvaluateLaw(law, truth, xi, grain_mm, kGStar, &y);
    const double sigma = relative_sigma * std::abs(y) + absolute_sigma;
    data.x.push_back(xi);
    data.y.push_back(y + sigma * normal(rng));
    data.sigma.push_back(sigma);
  }
  return data;
}

inline std::vector<double> Range(double first, double last, int count) {
  std::vector<double> v;
  for (int i = 0; i < count; ++i) v.push_back(first + (last - first) * i / (count - 1));
  return v;
}

// Outlets D = 8..26 mm (D/d = 4..13), the usual Beverloo sweep.
inline std::vector<double> Outlets() { return Range(8.0, 26.0, 10); }
// Baffle lengths W_B in mm resolving a decay length beta2 d = 2.6 mm, plus wide hoppers.
inline std::vector<double> Baffles() { return {0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 14.0, 20.0, 30.0, 40.0}; }

}  // namespace hopper::fit::test_data
