// Derivatives of the law functors: Ceres automatic derivatives checked against Ceres' numeric
// differentiation (Ridders) of the same functor and against hand-derived derivatives, plus the closed-form values and the
// "cannot be evaluated" cases (D <= k d, non-positive decay lengths).
#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <random>

#include "fit/laws.hpp"
#include "test_util.hpp"

namespace hopper::fit {
namespace {

constexpr double kGStar = 2.5364;
// Ridders' extrapolated central differences reach ~1e-10 relative on these smooth laws; 1e-7
// leaves room for the steep decay directions and is far below any real derivative mistake (a
// wrong factor or sign is an O(1) error). The hand-derived check below is tighter, 1e-10.
constexpr double kDerivativeTolerance = 1e-7;
constexpr double kAnalyticTolerance = 1e-10;

// Autodiff Jacobian of one residual.
std::array<double, 3> AutodiffGradient(ceres::CostFunction* cost, std::array<double, 3> p) {
  std::unique_ptr<ceres::CostFunction> owner(cost);
  const double* params[3] = {&p[0], &p[1], &p[2]};
  double residual = 0;
  std::array<double, 3> g{};
  double* jacobians[3] = {&g[0], &g[1], &g[2]};
  EXPECT_TRUE(cost->Evaluate(params, &residual, jacobians));
  return g;
}

void ExpectNearRelative(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(a[j], b[j], kAnalyticTolerance * std::max(1.0, std::abs(b[j]))) << j;
}

// Automatic derivatives of `Functor` against Ceres' numeric differentiation (Ridders) of the
// same functor at `p`. (ceres::GradientChecker does the same comparison; it is not used here
// because under AddressSanitizer its Probe() reads outside a buffer inside Ceres 2.1.)
template <typename Functor>
void ExpectGradientsMatch(const Functor& functor, std::array<double, 3> p) {
  ceres::AutoDiffCostFunction<Functor, 1, 1, 1, 1> autodiff(new Functor(functor));
  ceres::NumericDiffOptions numeric_options;
  numeric_options.ridders_relative_initial_step_size = 1e-3;
  ceres::NumericDiffCostFunction<Functor, ceres::RIDDERS, 1, 1, 1, 1> numeric(new Functor(functor), ceres::TAKE_OWNERSHIP,
                                                                             1, numeric_options);
  const double* params[3] = {&p[0], &p[1], &p[2]};
  double r_auto = 0, r_numeric = 0;
  std::array<double, 3> g_auto{}, g_numeric{};
  double* j_auto[3] = {&g_auto[0], &g_auto[1], &g_auto[2]};
  double* j_numeric[3] = {&g_numeric[0], &g_numeric[1], &g_numeric[2]};
  ASSERT_TRUE(autodiff.Evaluate(params, &r_auto, j_auto));
  ASSERT_TRUE(numeric.Evaluate(params, &r_numeric, j_numeric));
  EXPECT_DOUBLE_EQ(r_auto, r_numeric);
  const double scale = std::max({std::abs(g_auto[0]) * std::abs(p[0]), std::abs(g_auto[1]) * std::abs(p[1]),
                                 std::abs(g_auto[2]) * std::abs(p[2])});
  for (int j = 0; j < 3; ++j) {
    // Compared as changes of the residual per relative parameter change, so that a derivative
    // that is tiny because its parameter barely matters is not held to a relative standard.
    EXPECT_NEAR(g_auto[j] * p[j], g_numeric[j] * p[j], kDerivativeTolerance * scale)
        << "parameter " << j << " at (" << p[0] << ", " << p[1] << ", " << p[2] << ")";
  }
}

TEST(LawsTest, BeverlooGradientMatchesNumeric) {
  std::mt19937_64 rng(test::Seed());
  std::uniform_real_distribution<double> outlet(8.0, 30.0), c(3.0, 12.0), k(0.5, 2.5), n(1.2, 1.8);
  for (int trial = 0; trial < 20; ++trial) {
    ExpectGradientsMatch(BeverlooResidual(outlet(rng), 2.0, kGStar, 400.0, 5.0), {c(rng), k(rng), n(rng)});
  }
}

TEST(LawsTest, JandaGradientMatchesNumeric) {
  std::mt19937_64 rng(test::Seed() + 1);
  std::uniform_real_distribution<double> outlet(4.0, 40.0), c(3.0, 12.0), a1(0.1, 0.9), a2(1.0, 10.0);
  for (int trial = 0; trial < 20; ++trial)
    ExpectGradientsMatch(JandaResidual(outlet(rng), kGStar, 400.0, 5.0), {c(rng), a1(rng), a2(rng)});
}

TEST(LawsTest, SaturatingGradientMatchesNumeric) {
  std::mt19937_64 rng(test::Seed() + 2);
  // W_B/(b2 d) <= 10 keeps d/d(b1) well above the round-off of the numeric derivative.
  std::uniform_real_distribution<double> baffle(0.0, 10.0), y0(100.0, 600.0), b1(0.05, 1.0), b2(0.5, 5.0);
  for (int trial = 0; trial < 20; ++trial)
    ExpectGradientsMatch(SaturatingResidual(baffle(rng), 2.0, 500.0, 5.0), {y0(rng), b1(rng), b2(rng)});
}

// Hand-derived derivatives of (model - y)/sigma against the automatic ones.
TEST(LawsTest, AutodiffMatchesHandDerivatives) {
  const double sg = std::sqrt(kGStar), sigma = 5.0;
  {  // Beverloo: u = D - k d; dQ/dC = sg u^n, dQ/dk = -C sg n u^(n-1) d, dQ/dn = C sg u^n ln u.
    const double c = 5.3, k = 1.6, n = 1.45, outlet = 18.0, d = 2.0, u = outlet - k * d;
    const std::array<double, 3> expected = {sg * std::pow(u, n) / sigma, -c * sg * n * std::pow(u, n - 1) * d / sigma,
                                            c * sg * std::pow(u, n) * std::log(u) / sigma};
    ExpectNearRelative(AutodiffGradient(MakeCostFunction(Law::kBeverloo, outlet, d, kGStar, 400, sigma), {c, k, n}),
                       expected);
  }
  {  // Janda: e = exp(-R/a2); dQ/dC = sg (1 - a1 e) R^1.5, dQ/da1 = -C sg e R^1.5,
     // dQ/da2 = -C sg a1 e (R/a2^2) R^1.5.
    const double c = 6.0, a1 = 0.6, a2 = 4.0, outlet = 14.0, r = 7.0, e = std::exp(-r / a2), r15 = std::pow(r, 1.5);
    const std::array<double, 3> expected = {sg * (1 - a1 * e) * r15 / sigma, -c * sg * e * r15 / sigma,
                                            -c * sg * a1 * e * r / (a2 * a2) * r15 / sigma};
    ExpectNearRelative(AutodiffGradient(MakeCostFunction(Law::kJanda, outlet, 2.0, kGStar, 400, sigma), {c, a1, a2}),
                       expected);
  }
  {  // Saturating: e = exp(-x/(b2 d)); dy/dy0 = 1 + b1 e, dy/db1 = y0 e, dy/db2 = y0 b1 e x/(b2^2 d).
    const double y0 = 477, b1 = 0.29, b2 = 1.3, x = 3.0, d = 2.0, e = std::exp(-x / (b2 * d));
    const std::array<double, 3> expected = {(1 + b1 * e) / sigma, y0 * e / sigma, y0 * b1 * e * x / (b2 * b2 * d) / sigma};
    ExpectNearRelative(AutodiffGradient(MakeCostFunction(Law::kWidth, x, d, kGStar, 500, sigma), {y0, b1, b2}),
                       expected);
  }
}

TEST(LawsTest, ClosedFormValues) {
  double q = 0;
  // Beverloo: C = 5, k = 1.5, d = 2, D = 18 -> (18 - 3)^1.5 = 58.09475...
  ASSERT_TRUE(EvaluateLaw(Law::kBeverloo, {5.0, 1.5, 1.5}, 18.0, 2.0, kGStar, &q));
  EXPECT_NEAR(q, 5.0 * std::sqrt(kGStar) * std::pow(15.0, 1.5), 1e-9);
  // Janda: R = 9 mm; with a1 = 0 it is C' sqrt(g) R^1.5.
  ASSERT_TRUE(EvaluateLaw(Law::kJanda, {5.0, 0.0, 3.0}, 18.0, 2.0, kGStar, &q));
  EXPECT_NEAR(q, 5.0 * std::sqrt(kGStar) * 27.0, 1e-9);
  ASSERT_TRUE(EvaluateLaw(Law::kJanda, {5.0, 0.5, 9.0}, 18.0, 2.0, kGStar, &q));
  EXPECT_NEAR(q, 5.0 * std::sqrt(kGStar) * 27.0 * (1.0 - 0.5 / std::exp(1.0)), 1e-9);
  // Width law at W_B = 0 is Q0 (1 + beta1); at W_B = beta2 d it is Q0 (1 + beta1/e).
  ASSERT_TRUE(EvaluateLaw(Law::kWidth, {477.0, 0.29, 1.3}, 0.0, 2.0, kGStar, &q));
  EXPECT_NEAR(q, 477.0 * 1.29, 1e-9);
  ASSERT_TRUE(EvaluateLaw(Law::kWidth, {477.0, 0.29, 1.3}, 2.6, 2.0, kGStar, &q));
  EXPECT_NEAR(q, 477.0 * (1.0 + 0.29 / std::exp(1.0)), 1e-9);
}

TEST(LawsTest, UnevaluableModelsReturnFalseNotNaN) {
  double q = 0;
  EXPECT_FALSE(EvaluateLaw(Law::kBeverloo, {5.0, 3.0, 1.5}, 6.0, 2.0, kGStar, &q));  // D = k d
  EXPECT_FALSE(EvaluateLaw(Law::kBeverloo, {5.0, 4.0, 1.5}, 6.0, 2.0, kGStar, &q));  // D < k d
  EXPECT_FALSE(EvaluateLaw(Law::kJanda, {5.0, 0.5, 0.0}, 6.0, 2.0, kGStar, &q));
  EXPECT_FALSE(EvaluateLaw(Law::kWidth, {477.0, 0.29, -1.0}, 6.0, 2.0, kGStar, &q));
  // Through Ceres: the cost function reports failure instead of a NaN residual.
  std::unique_ptr<ceres::CostFunction> cost(MakeCostFunction(Law::kBeverloo, 6.0, 2.0, kGStar, 100.0, 1.0));
  double c = 5.0, k = 3.5, n = 1.5, residual = 0.0;
  const double* params[3] = {&c, &k, &n};
  EXPECT_FALSE(cost->Evaluate(params, &residual, nullptr));
}

TEST(LawsTest, ParseAndPrintAreInverse) {
  for (Law law : {Law::kBeverloo, Law::kJanda, Law::kWidth, Law::kVelocity, Law::kHeight}) {
    Law parsed;
    ASSERT_TRUE(ParseLaw(ToString(law), &parsed));
    EXPECT_EQ(parsed, law);
    EXPECT_NE(std::string(LawSpellings()).find(ToString(law)), std::string::npos);
  }
  Law parsed;
  EXPECT_FALSE(ParseLaw("Beverloo", &parsed));
  EXPECT_FALSE(ParseLaw("", &parsed));
}

}  // namespace
}  // namespace hopper::fit
