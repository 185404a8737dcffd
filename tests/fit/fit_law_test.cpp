// Ceres fits of the flow laws on synthetic data with known truth: recovery within 3σ, 95 %
// interval coverage over many seeds, goodness-of-fit statistics against their definitions, and
// the hard cases (few points, correlated C and k, bad starting guess, outlier with robust loss,
// an unidentifiable β2, unweighted data, unevaluable starting region).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.hpp"
#include "fit/fit_law.hpp"
#include "synthetic_data.hpp"
#include "test_util.hpp"

namespace hopper::fit {
namespace {

using test_data::Baffles;
using test_data::MakeData;
using test_data::Outlets;
using test_data::Range;

const std::array<double, 3> kBeverlooTruth = {5.3, 1.6, 1.5};   // C, k, n (the scale of docs/fitting.md)
const std::array<double, 3> kJandaTruth = {6.0, 0.6, 4.0};      // C', alpha1, alpha2 (mm)
const std::array<double, 3> kWidthTruth = {477.0, 0.29, 1.3};   // Q0, beta1, beta2 (the source study's lab values, docs/fitting.md)

FitOptions Options(Law law) {
  FitOptions o;
  o.law = law;
  o.g_star_m_s2 = test_data::kGStar;
  return o;
}

void ExpectWithin3Sigma(const FitReport& r, const std::array<double, 3>& truth) {
  ASSERT_TRUE(r.converged) << r.termination << ": " << r.message;
  for (int j = 0; j < 3; ++j) {
    const FitParameter& p = r.parameters[j];
    if (p.fixed) continue;
    EXPECT_TRUE(p.identifiable) << p.name << ": " << p.note;
    EXPECT_LT(std::abs(p.value - truth[j]), 3.0 * p.sigma) << p.name << " = " << p.value << " ± " << p.sigma
                                                           << ", truth " << truth[j];
  }
}

TEST(FitLawTest, BeverlooRecoversTruthWithin3Sigma) {
  std::mt19937_64 rng(test::Seed());
  const FitData data = MakeData(Law::kBeverloo, kBeverlooTruth, Outlets(), 0.01, 0.0, rng);
  const FitReport r = FitLaw(data, Options(Law::kBeverloo));
  ExpectWithin3Sigma(r, kBeverlooTruth);
  EXPECT_EQ(r.n_free, 2);
  EXPECT_EQ(r.dof, 8);
  EXPECT_TRUE(r.parameters[2].fixed);
  EXPECT_DOUBLE_EQ(r.parameters[2].value, 1.5);
  // C and k of Beverloo are strongly and positively correlated.
  EXPECT_GT(r.correlation(0, 1), 0.8);
  EXPECT_NEAR(r.correlation(0, 0), 1.0, 1e-12);
}

TEST(FitLawTest, BeverlooFreeExponentRecoversTruth) {
  std::mt19937_64 rng(test::Seed() + 1);
  FitOptions o = Options(Law::kBeverloo);
  o.free_exponent = true;
  const FitData data = MakeData(Law::kBeverloo, kBeverlooTruth, Range(6.0, 40.0, 15), 0.005, 0.0, rng);
  const FitReport r = FitLaw(data, o);
  ExpectWithin3Sigma(r, kBeverlooTruth);
  EXPECT_EQ(r.n_free, 3);
  EXPECT_FALSE(r.parameters[2].fixed);
}

TEST(FitLawTest, JandaRecoversTruthWithin3Sigma) {
  std::mt19937_64 rng(test::Seed() + 2);
  const FitData data = MakeData(Law::kJanda, kJandaTruth, Range(4.0, 40.0, 14), 0.01, 0.0, rng);
  ExpectWithin3Sigma(FitLaw(data, Options(Law::kJanda)), kJandaTruth);
}

TEST(FitLawTest, WidthRecoversTruthWithin3Sigma) {
  std::mt19937_64 rng(test::Seed() + 3);
  const FitData data = MakeData(Law::kWidth, kWidthTruth, Baffles(), 0.01, 0.0, rng);
  const FitReport r = FitLaw(data, Options(Law::kWidth));
  ExpectWithin3Sigma(r, kWidthTruth);
  EXPECT_EQ(r.y0_mode, "fitted");
}

TEST(FitLawTest, WidthWithQ0FixedToWideMean) {
  std::mt19937_64 rng(test::Seed() + 4);
  const FitData data = MakeData(Law::kWidth, kWidthTruth, Baffles(), 0.01, 0.0, rng);
  FitOptions o = Options(Law::kWidth);
  o.y0_mode = Y0Mode::kWideMean;
  o.wide_min_mm = 20.0;
  const FitReport r = FitLaw(data, o);
  ExpectWithin3Sigma(r, kWidthTruth);
  const FitParameter& q0 = r.Parameter("Q0");
  EXPECT_TRUE(q0.fixed);
  EXPECT_EQ(r.n_wide, 3);
  // Independent: the weighted mean of the three wide points (W_B = 20, 30, 40 mm).
  double sw = 0, swy = 0;
  for (int i = 10; i < 13; ++i) {
    sw += 1 / (data.sigma[i] * data.sigma[i]);
    swy += data.y[i] / (data.sigma[i] * data.sigma[i]);
  }
  EXPECT_NEAR(q0.value, swy / sw, 1e-9 * q0.value);
  EXPECT_NEAR(q0.sigma, 1 / std::sqrt(sw), 1e-12 * q0.value);
  EXPECT_LT(std::abs(q0.value - kWidthTruth[0]), 3 * q0.sigma);
  EXPECT_EQ(r.n_free, 2);
}

TEST(FitLawTest, VelocityAndHeightUseTheSaturatingForm) {
  std::mt19937_64 rng(test::Seed() + 5);
  const std::array<double, 3> truth = {120.0, 0.4, 2.0};
  for (Law law : {Law::kVelocity, Law::kHeight}) {
    const FitData data = MakeData(law, truth, Baffles(), 0.01, 0.0, rng);
    const FitReport r = FitLaw(data, Options(law));
    ExpectWithin3Sigma(r, truth);
    EXPECT_EQ(r.parameters[0].unit, GetLawInfo(law).default_y_unit);
  }
}

// 95 % intervals cover the truth in 95 % of many independent data sets (binomial: with 300 sets
// the coverage has a standard deviation of 1.3 %, so [0.91, 0.99] is a ±3σ band).
void ExpectCoverage(Law law, const std::array<double, 3>& truth, const std::vector<double>& x, double rel_sigma,
                    std::uint64_t seed) {
  constexpr int kSets = 300;
  std::mt19937_64 rng(seed);
  std::array<int, 3> covered{0, 0, 0};
  for (int s = 0; s < kSets; ++s) {
    const FitReport r = FitLaw(MakeData(law, truth, x, rel_sigma, 0.0, rng), Options(law));
    ASSERT_TRUE(r.converged) << "set " << s << ": " << r.message;
    for (int j = 0; j < 3; ++j)
      covered[j] += r.parameters[j].ci95_low <= truth[j] && truth[j] <= r.parameters[j].ci95_high;
  }
  for (int j = 0; j < 3; ++j) {
    if (law == Law::kBeverloo && j == 2) continue;  // exponent held constant
    const double coverage = static_cast<double>(covered[j]) / kSets;
    EXPECT_GT(coverage, 0.91) << GetLawInfo(law).parameter_names[j];
    EXPECT_LT(coverage, 0.99) << GetLawInfo(law).parameter_names[j];
  }
}

TEST(FitLawCoverageTest, BeverlooIntervalsCover95Percent) {
  ExpectCoverage(Law::kBeverloo, kBeverlooTruth, Outlets(), 0.01, test::Seed() + 10);
}
TEST(FitLawCoverageTest, WidthIntervalsCover95Percent) {
  ExpectCoverage(Law::kWidth, kWidthTruth, Baffles(), 0.01, test::Seed() + 11);
}
TEST(FitLawCoverageTest, JandaIntervalsCover95Percent) {
  ExpectCoverage(Law::kJanda, kJandaTruth, Range(4.0, 40.0, 14), 0.01, test::Seed() + 12);
}

TEST(FitLawTest, GoodnessOfFitMatchesDefinitions) {
  std::mt19937_64 rng(test::Seed() + 6);
  const FitData data = MakeData(Law::kWidth, kWidthTruth, Baffles(), 0.01, 0.0, rng);
  const FitReport r = FitLaw(data, Options(Law::kWidth));
  ASSERT_TRUE(r.converged);
  double chi2 = 0, sw = 0, swy = 0;
  for (int i = 0; i < data.size(); ++i) {
    double model = 0;
    ASSERT_TRUE(EvaluateLaw(Law::kWidth, {r.parameters[0].value, r.parameters[1].value, r.parameters[2].value},
                            data.x[i], 2.0, test_data::kGStar, &model));
    const double z = (data.y[i] - model) / data.sigma[i];
    EXPECT_NEAR(r.residuals[i].normalized, z, 1e-9);
    chi2 += z * z;
    sw += 1 / (data.sigma[i] * data.sigma[i]);
    swy += data.y[i] / (data.sigma[i] * data.sigma[i]);
  }
  double ss_tot = 0;
  for (int i = 0; i < data.size(); ++i) ss_tot += std::pow((data.y[i] - swy / sw) / data.sigma[i], 2);
  EXPECT_NEAR(r.chi2, chi2, 1e-9 * chi2);
  EXPECT_NEAR(r.cost, 0.5 * chi2, 1e-9 * chi2);  // no robust loss: Ceres cost is χ²/2
  EXPECT_EQ(r.dof, 13 - 3);
  EXPECT_NEAR(r.chi2_per_dof, chi2 / 10, 1e-9);
  EXPECT_NEAR(r.r2, 1 - chi2 / ss_tot, 1e-12);
  EXPECT_NEAR(r.aic, chi2 + 6, 1e-9);
  EXPECT_NEAR(r.aicc, chi2 + 6 + 2.0 * 3 * 4 / (13 - 3 - 1), 1e-9);
  EXPECT_FALSE(r.errors_underestimated);
  EXPECT_NEAR(r.parameters[0].sigma_scaled, r.parameters[0].sigma * std::sqrt(chi2 / 10), 1e-9);
}

TEST(FitLawTest, UnderestimatedErrorsAreFlagged) {
  std::mt19937_64 rng(test::Seed() + 7);
  FitData data = MakeData(Law::kWidth, kWidthTruth, Baffles(), 0.03, 0.0, rng);
  for (double& s : data.sigma) s /= 3.0;  // the stated errors are three times too small
  const FitReport r = FitLaw(data, Options(Law::kWidth));
  ASSERT_TRUE(r.converged);
  EXPECT_TRUE(r.errors_underestimated);
  EXPECT_GT(r.chi2_per_dof, 3.0);
  EXPECT_NEAR(r.parameters[0].sigma_scaled, r.parameters[0].sigma * std::sqrt(r.chi2_per_dof), 1e-9);
  EXPECT_GT(r.parameters[0].sigma_scaled, 1.7 * r.parameters[0].sigma);  // sqrt(3): χ²/dof > 3 above
}

TEST(FitLawTest, AicPrefersTheLawThatGeneratedTheData) {
  std::mt19937_64 rng(test::Seed() + 8);
  // Janda data with a strong small-outlet reduction (alpha1 = 0.6, alpha2 = 4 mm).
  const FitData janda_data = MakeData(Law::kJanda, kJandaTruth, Range(4.0, 40.0, 14), 0.01, 0.0, rng);
  const FitReport jj = FitLaw(janda_data, Options(Law::kJanda));
  const FitReport jb = FitLaw(janda_data, Options(Law::kBeverloo));
  ASSERT_TRUE(jj.converged);
  ASSERT_TRUE(jb.converged);
  EXPECT_LT(jj.aic, jb.aic);
}

TEST(FitLawTest, UnweightedFitScalesCovarianceByResidualScatter) {
  std::mt19937_64 rng(test::Seed() + 9);
  FitData data = MakeData(Law::kBeverloo, kBeverlooTruth, Outlets(), 0.0, 4.0, rng);  // σ = 4 grains/s for all
  FitData unweighted = data;
  unweighted.sigma.clear();
  const FitReport w = FitLaw(data, Options(Law::kBeverloo));
  const FitReport u = FitLaw(unweighted, Options(Law::kBeverloo));
  ASSERT_TRUE(w.converged);
  ASSERT_TRUE(u.converged);
  EXPECT_FALSE(u.weighted);
  // Same minimum; with equal σ the unweighted σ equals the weighted σ times sqrt(χ²/dof).
  for (int j = 0; j < 2; ++j) {
    EXPECT_NEAR(u.parameters[j].value, w.parameters[j].value, 1e-7 * std::abs(w.parameters[j].value));
    EXPECT_NEAR(u.parameters[j].sigma, w.parameters[j].sigma * std::sqrt(w.chi2_per_dof),
                1e-6 * w.parameters[j].sigma);
  }
}

// Hard cases.

TEST(FitLawHardTest, FewPoints) {
  std::mt19937_64 rng(test::Seed() + 20);
  // Three outlets for two free parameters (dof = 1), the minimum the fit accepts.
  const FitData data = MakeData(Law::kBeverloo, kBeverlooTruth, {10.0, 18.0, 26.0}, 0.01, 0.0, rng);
  const FitReport r = FitLaw(data, Options(Law::kBeverloo));
  ExpectWithin3Sigma(r, kBeverlooTruth);
  EXPECT_EQ(r.dof, 1);
  // Two points are too few: an input error, not a fit.
  FitData two = data;
  two.x.pop_back();
  two.y.pop_back();
  two.sigma.pop_back();
  EXPECT_THROW(FitLaw(two, Options(Law::kBeverloo)), InputError);
}

TEST(FitLawHardTest, StronglyCorrelatedCAndK) {
  std::mt19937_64 rng(test::Seed() + 21);
  // Large outlets only (D/d = 10..13): C and k almost degenerate, correlation near 1.
  const FitData data = MakeData(Law::kBeverloo, kBeverlooTruth, Range(20.0, 26.0, 6), 0.005, 0.0, rng);
  const FitReport r = FitLaw(data, Options(Law::kBeverloo));
  ASSERT_TRUE(r.converged);
  EXPECT_GT(r.correlation(0, 1), 0.99);
  for (int j = 0; j < 2; ++j)
    EXPECT_LT(std::abs(r.parameters[j].value - kBeverlooTruth[j]), 3.0 * r.parameters[j].sigma);
  // The interval of k is much wider than in the full sweep.
  std::mt19937_64 rng2(test::Seed() + 21);
  const FitReport full = FitLaw(MakeData(Law::kBeverloo, kBeverlooTruth, Outlets(), 0.005, 0.0, rng2),
                                Options(Law::kBeverloo));
  EXPECT_GT(r.parameters[1].sigma, 2.0 * full.parameters[1].sigma);
}

TEST(FitLawHardTest, BadStartingGuessStillConverges) {
  std::mt19937_64 rng(test::Seed() + 22);
  const FitData data = MakeData(Law::kWidth, kWidthTruth, Baffles(), 0.01, 0.0, rng);
  const FitReport automatic = FitLaw(data, Options(Law::kWidth));
  ASSERT_EQ(automatic.start_source, "automatic");
  // A poor guess (Q0 40 % low, beta1 three times, beta2 twice the truth): Ceres gets there itself.
  FitOptions o = Options(Law::kWidth);
  o.start = {{300.0, 1.0, 2.6}};
  const FitReport r = FitLaw(data, o);
  ExpectWithin3Sigma(r, kWidthTruth);
  EXPECT_EQ(r.start_source, "user");
  for (int j = 0; j < 3; ++j)
    EXPECT_NEAR(r.parameters[j].value, automatic.parameters[j].value, 1e-6 * std::abs(automatic.parameters[j].value));
  // A hopeless guess (Q0 ten times too small, beta2 fifteen times too large) may end in another
  // local minimum; the fit then keeps the automatic start's lower minimum and says so.
  o.start = {{50.0, 5.0, 20.0}};
  const FitReport hopeless = FitLaw(data, o);
  ExpectWithin3Sigma(hopeless, kWidthTruth);
  EXPECT_LE(hopeless.cost, automatic.cost * (1 + 1e-9));
  // Beverloo from k beyond the evaluable range: moved inside the bound, no NaN.
  std::mt19937_64 rng2(test::Seed() + 23);
  const FitData bev = MakeData(Law::kBeverloo, kBeverlooTruth, Outlets(), 0.01, 0.0, rng2);
  FitOptions ob = Options(Law::kBeverloo);
  ob.start = {{0.5, 10.0, std::nullopt}};
  const FitReport rb = FitLaw(bev, ob);
  ExpectWithin3Sigma(rb, kBeverlooTruth);
  EXPECT_EQ(rb.start_source, "user");
}

TEST(FitLawHardTest, OutlierIsDefusedByRobustLoss) {
  std::mt19937_64 rng(test::Seed() + 24);
  const FitData clean = MakeData(Law::kBeverloo, kBeverlooTruth, Range(8.0, 26.0, 12), 0.01, 0.0, rng);
  FitData data = clean;
  data.y[5] += 25.0 * data.sigma[5];  // one gross outlier
  const FitReport reference = FitLaw(clean, Options(Law::kBeverloo));
  const FitReport plain = FitLaw(data, Options(Law::kBeverloo));
  FitOptions o = Options(Law::kBeverloo);
  o.loss = LossKind::kCauchy;
  o.loss_scale = 2.0;
  const FitReport robust = FitLaw(data, o);
  ASSERT_TRUE(plain.converged);
  ASSERT_TRUE(reference.converged);
  ExpectWithin3Sigma(robust, kBeverlooTruth);
  // The plain fit is pulled away from the fit of the clean data, the robust one hardly moves
  // (both measured in units of the clean fit's sigma); the plain χ² reveals the problem.
  EXPECT_TRUE(plain.errors_underestimated);
  for (int j = 0; j < 2; ++j) {
    const double sigma = reference.parameters[j].sigma;
    const double plain_shift = std::abs(plain.parameters[j].value - reference.parameters[j].value) / sigma;
    const double robust_shift = std::abs(robust.parameters[j].value - reference.parameters[j].value) / sigma;
    EXPECT_LT(robust_shift, 1.0) << reference.parameters[j].name;
    EXPECT_GT(plain_shift, 2.0 * robust_shift) << reference.parameters[j].name;
  }
  EXPECT_GT(std::abs(robust.residuals[5].normalized), 15.0);  // the outlier stands out in the residuals
  EXPECT_EQ(robust.loss, "cauchy(2)");
}

TEST(FitLawHardTest, Beta2UnidentifiableWithOnlyWideHoppers) {
  std::mt19937_64 rng(test::Seed() + 25);
  // Only W_B >= 16 mm: exp(-W_B/(beta2 d)) <= 2e-3, the decay is never sampled.
  const FitData data = MakeData(Law::kWidth, kWidthTruth, Range(16.0, 60.0, 10), 0.01, 0.0, rng);
  const FitReport r = FitLaw(data, Options(Law::kWidth));
  EXPECT_FALSE(r.Parameter("beta2").identifiable) << r.Parameter("beta2").note;
  // Whatever the fit reports as identified must be consistent with the truth.
  for (int j = 0; j < 3; ++j) {
    const FitParameter& p = r.parameters[j];
    if (p.identifiable) EXPECT_LT(std::abs(p.value - kWidthTruth[j]), 3 * p.sigma) << p.name << " " << p.note;
  }
  // With the narrow hoppers added, the same law is identified.
  std::mt19937_64 rng2(test::Seed() + 25);
  const FitReport full = FitLaw(MakeData(Law::kWidth, kWidthTruth, Baffles(), 0.01, 0.0, rng2), Options(Law::kWidth));
  EXPECT_TRUE(full.Parameter("beta2").identifiable);
}

TEST(FitLawHardTest, NoConvergenceIsAStatusNotAnException) {
  std::mt19937_64 rng(test::Seed() + 26);
  const FitData data = MakeData(Law::kWidth, kWidthTruth, Baffles(), 0.01, 0.0, rng);
  FitOptions o = Options(Law::kWidth);
  o.start = {{50.0, 5.0, 20.0}};
  o.max_iterations = 1;
  const FitReport r = FitLaw(data, o);
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.termination, "NO_CONVERGENCE");
}

TEST(FitLawHardTest, BadInputIsRejectedWithLocation) {
  std::mt19937_64 rng(test::Seed() + 27);
  FitData data = MakeData(Law::kWidth, kWidthTruth, Baffles(), 0.01, 0.0, rng);
  data.line = std::vector<int>(data.size());
  for (int i = 0; i < data.size(); ++i) data.line[i] = i + 3;
  data.sigma[4] = 0.0;
  try {
    CheckFitData(data, Options(Law::kWidth), "campaign.csv");
    FAIL() << "no error for sigma = 0";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("campaign.csv:7"), std::string::npos) << e.what();
  }
  FitOptions o = Options(Law::kBeverloo);
  o.y0_mode = Y0Mode::kWideMean;
  std::string why;
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("wide-mean"), std::string::npos);
  o = Options(Law::kBeverloo);
  o.start[2] = 2.0;  // a start for the exponent while it is held at 3/2
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("held constant"), std::string::npos) << why;
  o = Options(Law::kWidth);
  o.y0_mode = Y0Mode::kWideMean;
  o.wide_min_mm = 100.0;  // no wide hoppers at all
  data.sigma[4] = 5.0;
  EXPECT_THROW(FitLaw(data, o), InputError);
}


// Non-physical and absurd inputs (issue: negative Q gave C = -5.16 with R^2 = 1; 1e300 data and
// even 1e20 data "converged after 0 iterations", exit 0).
TEST(FitLawHardTest, NegativeFlowRateIsAnErrorNamingColumnLineAndValue) {
  std::mt19937_64 rng(test::Seed() + 31);
  FitData data = MakeData(Law::kBeverloo, kBeverlooTruth, Outlets(), 0.01, 0.0, rng);
  data.line = std::vector<int>(data.size());
  for (int i = 0; i < data.size(); ++i) data.line[i] = i + 2;
  data.y_name = "Q_grains_per_s";
  for (double& y : data.y) y = -y;  // every point negative: the fit found C < 0 with R^2 = 1
  try {
    CheckFitData(data, Options(Law::kBeverloo), "campaign.csv");
    FAIL() << "no error for a negative flow rate";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("campaign.csv:2: column \"Q_grains_per_s\" = -"), std::string::npos) << m;
    EXPECT_NE(m.find("negative flow rate is not physical"), std::string::npos) << m;
  }
  for (double& y : data.y) y = -y;
  data.y[3] = -1.0;  // one point
  EXPECT_THROW(CheckFitData(data, Options(Law::kBeverloo), "campaign.csv"), InputError);
}

TEST(FitLawHardTest, AbsurdMagnitudesAreRefusedAndAFitThatDidNotMoveIsNotConverged) {
  std::mt19937_64 rng(test::Seed() + 37);
  const FitData base = MakeData(Law::kBeverloo, kBeverlooTruth, Outlets(), 0.01, 0.0, rng);
  auto scaled = [&](double f) {
    FitData d = base;
    for (int i = 0; i < d.size(); ++i) {
      d.y[i] *= f;
      d.sigma[i] *= f;
    }
    return d;
  };
  EXPECT_THROW(CheckFitData(scaled(1e300), Options(Law::kBeverloo), "big.csv"), InputError);
  // 1e18 grains/s: representable, but Ceres' absolute tolerances stop it at the start.
  const FitReport big = FitLaw(scaled(1e18), Options(Law::kBeverloo));
  EXPECT_FALSE(big.converged);
  EXPECT_EQ(big.termination, "NO_PROGRESS") << big.message;
  EXPECT_EQ(big.iterations, 0);
  // The same data in a sane unit converges (the check does not refuse honest fits), to the truth.
  const FitReport sane = FitLaw(base, Options(Law::kBeverloo));
  ExpectWithin3Sigma(sane, kBeverlooTruth);
  EXPECT_GT(sane.iterations, 0);
}

}  // namespace
}  // namespace hopper::fit
