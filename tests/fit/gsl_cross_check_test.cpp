// Independent second method: GSL's nonlinear least squares (finite-difference Jacobian) on the
// same problems must agree with the Ceres fit (automatic derivatives) to 1e-6 relative in the
// parameters, and closely in the standard errors.
#include <gtest/gtest.h>

#include <random>

#include "fit/fit_law.hpp"
#include "fit/gsl_fit.hpp"
#include "synthetic_data.hpp"
#include "test_util.hpp"

namespace hopper::fit {
namespace {

using test_data::MakeData;
using test_data::Range;

constexpr double kParameterTolerance = 1e-6;  // the requirement
// GSL's covariance uses its central-difference Jacobian (relative error ~1e-7..1e-9).
constexpr double kSigmaTolerance = 1e-4;

struct Case {
  const char* name;
  Law law;
  std::array<double, 3> truth;
  std::vector<double> x;
  bool free_exponent = false;
  bool wide_mean = false;
  bool unweighted = false;
};

class GslCrossCheckTest : public ::testing::TestWithParam<Case> {};

TEST_P(GslCrossCheckTest, AgreesWithCeres) {
  const Case& c = GetParam();
  std::mt19937_64 rng(test::Seed() + 100);
  FitData data = MakeData(c.law, c.truth, c.x, 0.01, 0.0, rng);
  if (c.unweighted) data.sigma.clear();
  FitOptions o;
  o.law = c.law;
  o.g_star_m_s2 = test_data::kGStar;
  o.free_exponent = c.free_exponent;
  if (c.wide_mean) o.y0_mode = Y0Mode::kWideMean;
  const FitReport ceres_fit = FitLaw(data, o);
  ASSERT_TRUE(ceres_fit.converged) << ceres_fit.message;

  std::optional<double> y0;
  if (c.wide_mean) {
    double s;
    int n;
    y0 = WideMean(data, o.wide_min_mm, &s, &n);
  }
  const GslFitResult gsl_fit = FitLawWithGsl(data, o, StartingValues(data, o, y0));
  ASSERT_TRUE(gsl_fit.converged) << gsl_fit.message;
  for (int j = 0; j < 3; ++j) {
    const FitParameter& p = ceres_fit.parameters[j];
    EXPECT_NEAR(gsl_fit.parameters[j], p.value, kParameterTolerance * std::abs(p.value)) << p.name;
    // (with y0 fixed to the wide mean, FitLaw adds the mean's propagated σ, which GSL does not)
    if (!p.fixed && !c.wide_mean) EXPECT_NEAR(gsl_fit.sigma[j], p.sigma, kSigmaTolerance * p.sigma) << p.name;
  }
  EXPECT_NEAR(gsl_fit.chi2, ceres_fit.chi2, 1e-9 * ceres_fit.chi2 + 1e-12);
}

INSTANTIATE_TEST_SUITE_P(
    Laws, GslCrossCheckTest,
    ::testing::Values(Case{"beverloo", Law::kBeverloo, {5.3, 1.6, 1.5}, Range(8.0, 26.0, 10)},
                      Case{"beverloo_free_n", Law::kBeverloo, {5.3, 1.6, 1.5}, Range(6.0, 40.0, 15), true},
                      Case{"beverloo_unweighted", Law::kBeverloo, {5.3, 1.6, 1.5}, Range(8.0, 26.0, 10), false, false,
                           true},
                      Case{"janda", Law::kJanda, {6.0, 0.6, 4.0}, Range(4.0, 40.0, 14)},
                      Case{"width", Law::kWidth, {477.0, 0.29, 1.3}, test_data::Baffles()},
                      Case{"width_wide_mean", Law::kWidth, {477.0, 0.29, 1.3}, test_data::Baffles(), false, true},
                      Case{"velocity", Law::kVelocity, {120.0, 0.4, 2.0}, test_data::Baffles()}),
    [](const ::testing::TestParamInfo<Case>& info) { return std::string(info.param.name); });

}  // namespace
}  // namespace hopper::fit
