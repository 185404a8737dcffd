// Tests of the calibration loop (fit/calibration.hpp) with analytic simulators in place of the
// DEM: Q(θ, W_B) a known function plus Gaussian noise of known σ, seeded per design (so a design
// run twice gives the same value, as with a run cache). Checks convergence to the known optimum,
// the coverage of the 95 % intervals over repetitions, the ridge flag when only a combination
// matters, a failing region of parameter space, resume after an interruption, the identity check
// (lab data from the simulator itself, almost noise-free) and the surrogate's own error.
#include <gtest/gtest.h>

#include <cmath>
#include <gsl/gsl_cdf.h>
#include <algorithm>
#include <functional>
#include <random>
#include <set>
#include <stdexcept>

#include "core/log.hpp"
#include "core/error.hpp"
#include "fit/calibration.hpp"
#include "fit/calibration_posterior.hpp"
#include "fit/calibration_surrogate.hpp"
#include "fit/calibration_target.hpp"
#include "fit/fit_law.hpp"
#include "test_util.hpp"

namespace hopper::fit {
namespace {

constexpr double kGrainMm = 2.0;
const std::vector<double> kWidths{1.0, 3.0, 6.0, 10.0, 20.0};

// Q = Q0 (1 + β1 exp(−W_B/(β2 d))): plate friction sets Q0, wall friction sets β1.
double Separable(const std::vector<double>& t, double wb) {
  const double q0 = 400.0 * (1.0 - 1.8 * t[0]);
  const double beta1 = 0.55 - 0.9 * t[1];
  return q0 * (1.0 + beta1 * std::exp(-wb / (1.3 * kGrainMm)));
}
// Depends only on μ_p + μ_w/2: a ridge.
double Ridge(const std::vector<double>& t, double wb) {
  const double q0 = 400.0 * (1.0 - 1.6 * (t[0] + 0.5 * t[1]));
  return q0 * (1.0 + 0.3 * std::exp(-wb / (1.3 * kGrainMm)));
}

class AnalyticSimulator : public Simulator {
 public:
  AnalyticSimulator(std::function<double(const std::vector<double>&, double)> f, double rel_sigma,
                    std::uint64_t salt)
      : f_(std::move(f)), rel_sigma_(rel_sigma), salt_(salt) {}
  // θ where the runs fail: returns a status other than steady there.
  std::function<std::string(const std::vector<double>&)> failing;
  int runs = 0, batches = 0;

  std::vector<SimPoint> Run(const std::vector<Design>& batch) override {
    ++batches;
    std::vector<SimPoint> out;
    for (const Design& d : batch) {
      ++runs;
      SimPoint p;
      const std::string fail = failing ? failing(d.theta) : "";
      if (!fail.empty()) {
        p.status = fail;
        p.message = "analytic simulator: failing region";
        // A clogged DEM run still reports the rate before the clog: only the status says it is unusable.
        p.q_grains_per_s = 0.5 * f_(d.theta, d.wb_mm);
        p.q_se_grains_per_s = rel_sigma_ * p.q_grains_per_s;
        out.push_back(p);
        continue;
      }
      // Noise seeded by the design: the same design gives the same value.
      std::size_t h = std::hash<double>{}(d.wb_mm) ^ (d.seed * 0x9e3779b97f4a7c15ull) ^ salt_;
      for (double t : d.theta) h = h * 1000003u ^ std::hash<double>{}(t);
      std::mt19937_64 rng(h);
      std::normal_distribution<double> normal(0.0, 1.0);
      const double q = f_(d.theta, d.wb_mm);
      p.q_grains_per_s = q * (1.0 + rel_sigma_ * normal(rng));
      p.q_se_grains_per_s = rel_sigma_ * q;
      p.status = "steady";
      out.push_back(p);
    }
    return out;
  }

 private:
  std::function<double(const std::vector<double>&, double)> f_;
  double rel_sigma_;
  std::uint64_t salt_;
};

LabTarget MakeLab(const std::function<double(const std::vector<double>&, double)>& f,
                  const std::vector<double>& truth, double rel_sigma, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  LabTarget lab;
  lab.q_cov = Eigen::MatrixXd::Zero(kWidths.size(), kWidths.size());
  for (size_t k = 0; k < kWidths.size(); ++k) {
    const double q = f(truth, kWidths[k]);
    lab.wb_mm.push_back(kWidths[k]);
    lab.q_grains_per_s.push_back(q * (1.0 + rel_sigma * normal(rng)));
    lab.q_cov(k, k) = std::pow(rel_sigma * q, 2);
  }
  lab.source = "analytic";
  return lab;
}

CalibrationOptions MakeOptions(LabTarget lab) {
  CalibrationOptions o;
  o.parameters = {{"contact.plate_friction", "mu_p", 0.0, 0.25}, {"contact.wall_friction", "mu_w", 0.1, 0.6}};
  o.lab = std::move(lab);
  o.budget_runs = 50;
  o.mcmc_samples = 2000;
  return o;
}

const std::vector<double> kTruth{0.10, 0.35};

class QuietLog : public ::testing::Test {
 protected:
  void SetUp() override { SetLogThreshold(LogLevel::kWarning); }
  void TearDown() override { SetLogThreshold(LogLevel::kInfo); }
};
using Calibration = QuietLog;

TEST_F(Calibration, ConvergesToTheKnownOptimumWithinBudget) {
  AnalyticSimulator sim(Separable, 0.02, test::Seed());
  const CalibrationOptions o = MakeOptions(MakeLab(Separable, kTruth, 0.01, test::Seed() + 1));
  CalibrationState state;
  const CalibrationResult r = Calibrate(o, sim, &state);
  ASSERT_EQ(r.parameters.size(), 2u);
  EXPECT_LE(static_cast<int>(r.runs.size()), 50);
  EXPECT_EQ(sim.runs, static_cast<int>(r.runs.size()));
  EXPECT_TRUE(r.identifiable) << r.identifiability_note;
  for (int j = 0; j < 2; ++j) {
    const FitParameter& p = r.parameters[j];
    EXPECT_LT(std::abs(p.value - kTruth[j]), 3 * p.sigma) << p.name << " = " << p.value << " ± " << p.sigma;
    EXPECT_LE(p.ci95_low, kTruth[j]) << p.name;
    EXPECT_GE(p.ci95_high, kTruth[j]) << p.name;
    // Determined: far better than the prior range, and Laplace agrees with the samples.
    // (0.15 of the range: the prior's sd is 0.29 of it.)
    EXPECT_LT(p.sigma, 0.15 * (o.parameters[j].max - o.parameters[j].min)) << p.name;
    EXPECT_NEAR(r.sigma_laplace[j] / p.sigma, 1.0, 0.35) << p.name;
  }
  // The misfit surface: 41 × 41 over the bounds, its minimum at θ* within a grid step (and a half:
  // θ* maximises the posterior, whose ln|C| term moves it from the χ² minimum by a fraction of σ).
  const MisfitSurface& ms = r.misfit_surface;
  ASSERT_EQ(ms.x.size(), 41u);
  ASSERT_EQ(ms.y.size(), 41u);
  ASSERT_EQ(ms.chi2.size(), 41u);
  size_t best_i = 0, best_j = 0;
  for (size_t jy = 0; jy < 41; ++jy) {
    ASSERT_EQ(ms.chi2[jy].size(), 41u);
    for (size_t ix = 0; ix < 41; ++ix)
      if (ms.chi2[jy][ix] < ms.chi2[best_j][best_i]) best_i = ix, best_j = jy;
  }
  EXPECT_EQ(ms.chi2[best_j][best_i], ms.chi2_min);
  EXPECT_LE(std::abs(ms.x[best_i] - r.parameters[0].value), 1.5 * (ms.x[1] - ms.x[0])) << ms.x[best_i];
  EXPECT_LE(std::abs(ms.y[best_j] - r.parameters[1].value), 1.5 * (ms.y[1] - ms.y[0])) << ms.y[best_j];
  EXPECT_NEAR(ms.x.front(), 0.0, 1e-12);
  EXPECT_NEAR(ms.y.back(), 0.6, 1e-12);
  // Each run's own χ² against the lab at its width (every design width is a lab width here).
  const nlohmann::json j = ToJson(r, o);
  ASSERT_EQ(j.at("runs").size(), r.runs.size());
  for (size_t i = 0; i < r.runs.size(); ++i) {
    const CalibrationRun& run = r.runs[i];
    const auto k = std::find(o.lab.wb_mm.begin(), o.lab.wb_mm.end(), run.design.wb_mm) - o.lab.wb_mm.begin();
    const double expected = std::pow(run.result.q_grains_per_s - o.lab.q_grains_per_s[k], 2) /
                            (std::pow(run.result.q_se_grains_per_s, 2) + o.lab.q_cov(k, k));
    EXPECT_NEAR(j["runs"][i]["chi2"].get<double>(), expected, 1e-9 * expected) << i;
  }
  EXPECT_EQ(j["misfit_surface"]["parameters"], (std::vector<std::string>{"mu_p", "mu_w"}));
  EXPECT_EQ(j["misfit_surface"]["chi2"][3][5].get<double>(), ms.chi2[3][5]);
  EXPECT_TRUE(r.confirmation.done);
  EXPECT_EQ(r.confirmation.dof, 5);
  EXPECT_GT(r.confirmation.p_value, 1e-3);
  EXPECT_FALSE(r.history.empty());
}

// Under AddressSanitizer the 40 calibrations of the coverage test take minutes; a single
// calibration there (the other tests) checks the memory safety of the same code, and the Release
// build runs the coverage test.
TEST_F(Calibration, NinetyFivePercentIntervalsCoverTheTruthOverRepetitions) {
  if (test::UnderAddressSanitizer()) GTEST_SKIP() << "40 repeated calibrations: a statistical test, run in the Release build";
  int covered[2] = {0, 0};
  double z2[2] = {0, 0}, z4[2] = {0, 0}, sur_z2 = 0.0;
  const int reps = 40;
  for (int rep = 0; rep < reps; ++rep) {
    AnalyticSimulator sim(Separable, 0.02, test::Seed() + 100 * rep);
    CalibrationOptions o = MakeOptions(MakeLab(Separable, kTruth, 0.01, test::Seed() + 100 * rep + 1));
    o.seed = rep + 1;
    o.mcmc_samples = 1500;
    CalibrationState state;
    const CalibrationResult r = Calibrate(o, sim, &state);
    // The surrogate's error at θ* against the known function, in its own standard deviations.
    const std::vector<double> star{r.parameters[0].value, r.parameters[1].value};
    for (size_t k = 0; k < kWidths.size(); ++k)
      sur_z2 += std::pow((Separable(star, kWidths[k]) - r.surrogate_mean_q[k]) / r.surrogate_sd_q[k], 2) /
                static_cast<double>(kWidths.size() * reps);
    for (int j = 0; j < 2; ++j) {
      const FitParameter& p = r.parameters[j];
      if (p.ci95_low <= kTruth[j] && kTruth[j] <= p.ci95_high) ++covered[j];
      z2[j] += std::pow((p.value - kTruth[j]) / p.sigma, 2);
      z4[j] += std::pow((p.value - kTruth[j]) / p.sigma, 4);
    }
  }
  for (int j = 0; j < 2; ++j) {
    // Binomial(40, 0.95): P(X < 34) ≈ 1 %; RMS of z near 1 (not over- or under-confident). Its
    // standard error from the repetitions: sd(z²) / (2 RMS z √reps), about 0.1 here.
    EXPECT_GE(covered[j], 34) << "parameter " << j;
    const double mean_z2 = z2[j] / reps, rms_z = std::sqrt(mean_z2);
    const double se_rms = std::sqrt(std::max(0.0, z4[j] / reps - mean_z2 * mean_z2) / reps) / (2.0 * rms_z);
    std::printf("parameter %d: 95 %% interval covers the truth in %d of %d repetitions, RMS z = %.3f +- %.3f\n", j,
                covered[j], reps, rms_z, se_rms);
    // Measured 1.39 and 1.16 (μ_p overconfident, an open problem: docs/calibration.md).
    EXPECT_GT(rms_z, 0.6) << "parameter " << j;
    EXPECT_LT(rms_z, 1.4) << "parameter " << j;
  }
  // The cause of that overconfidence: the surrogate's error at θ*, in its own sd, has a mean
  // square of about 1.41 (its variance understated by 40 %); printed, not asserted.
  std::printf("surrogate at θ*: mean square of (Q_true - Q_surrogate) / sd = %.3f\n", sur_z2);
}

TEST_F(Calibration, RidgeIsFlaggedAndTheCombinationReported) {
  AnalyticSimulator sim(Ridge, 0.02, test::Seed() + 7);
  const CalibrationOptions o = MakeOptions(MakeLab(Ridge, kTruth, 0.01, test::Seed() + 8));
  CalibrationState state;
  const CalibrationResult r = Calibrate(o, sim, &state);
  EXPECT_FALSE(r.identifiable);
  EXPECT_FALSE(r.parameters[0].identifiable);
  EXPECT_FALSE(r.parameters[1].identifiable);
  EXPECT_NE(r.identifiability_note.find("ridge"), std::string::npos) << r.identifiability_note;
  // The determined direction is ∝ (1, 1/2) up to sign; its value covers the true combination.
  ASSERT_EQ(r.determined_direction.size(), 2u);
  const double n = std::sqrt(1.25);
  const double cosine = std::abs(r.determined_direction[0] / n + 0.5 * r.determined_direction[1] / n);
  EXPECT_GT(cosine, 0.98);
  const double truth = r.determined_direction[0] * kTruth[0] + r.determined_direction[1] * kTruth[1];
  EXPECT_LT(std::abs(r.determined_value - truth), 3 * r.determined_sigma)
      << r.determined_value << " ± " << r.determined_sigma << " vs " << truth;
  EXPECT_LT(r.determined_sigma, 0.02);
}

TEST_F(Calibration, FailingRegionIsRecordedAndAvoided) {
  AnalyticSimulator sim(Separable, 0.02, test::Seed() + 11);
  sim.failing = [](const std::vector<double>& t) -> std::string {
    if (t[0] > 0.18) return "clogged";
    if (t[1] > 0.55) return "failed";
    return "";
  };
  const CalibrationOptions o = MakeOptions(MakeLab(Separable, kTruth, 0.01, test::Seed() + 12));
  CalibrationState state;
  const CalibrationResult r = Calibrate(o, sim, &state);
  int failed = 0;
  for (const CalibrationRun& run : r.runs) {
    if (!run.Used()) {
      ++failed;
      EXPECT_TRUE(run.result.status == "clogged" || run.result.status == "failed") << run.result.status;
      EXPECT_FALSE(run.result.message.empty());
    }
  }
  EXPECT_GT(failed, 0);  // the Sobol design does reach the failing region
  // Refinement stays out of the region the runs have shown to fail: at most one refined θ point
  // (the boundary is learnt from the runs, so one may fall just beyond it).
  std::set<std::vector<double>> failed_refined;
  for (const CalibrationRun& run : r.runs)
    if (run.role == "refine" && !run.Used()) failed_refined.insert(run.design.theta);
  EXPECT_LE(failed_refined.size(), 1u);
  for (int j = 0; j < 2; ++j) {
    EXPECT_LE(r.parameters[j].ci95_low, kTruth[j]);
    EXPECT_GE(r.parameters[j].ci95_high, kTruth[j]);
  }
}

TEST_F(Calibration, NewRunsStayOutOfAFailingRegionThePosteriorReaches) {
  // μ_w has no effect, so its posterior spans its whole range, including μ_w > 0.35 where every run
  // jams; the surrogate is least sure there (no steady run), which makes it the most
  // "informative" place to run: only the rule against failing regions keeps new runs out.
  auto plate_only = [](const std::vector<double>& t, double wb) {
    return 400.0 * (1.0 - 1.8 * t[0]) * (1.0 + 0.3 * std::exp(-wb / (1.3 * kGrainMm)));
  };
  AnalyticSimulator sim(plate_only, 0.02, test::Seed() + 51);
  sim.failing = [](const std::vector<double>& t) -> std::string { return t[1] > 0.35 ? "clogged" : ""; };
  CalibrationOptions o = MakeOptions(MakeLab(plate_only, kTruth, 0.01, test::Seed() + 52));
  o.points_per_iteration = 3;
  o.budget_runs = 80;
  CalibrationState state;
  const CalibrationResult r = Calibrate(o, sim, &state);
  std::set<std::vector<double>> refined, refined_failing;
  for (const CalibrationRun& run : r.runs) {
    if (run.role != "refine") continue;
    refined.insert(run.design.theta);
    if (run.design.theta[1] > 0.35) refined_failing.insert(run.design.theta);
  }
  std::printf("refined θ points: %zu, of which in the failing region: %zu\n", refined.size(), refined_failing.size());
  EXPECT_GE(refined.size(), 6u);
  EXPECT_LE(refined_failing.size(), 1u);  // without the rule 4 of 7 went there (tried)
}

// Interrupts the calibration (throws) after a number of batches.
class InterruptingSimulator : public Simulator {
 public:
  InterruptingSimulator(Simulator& inner, int batches) : inner_(inner), left_(batches) {}
  std::vector<SimPoint> Run(const std::vector<Design>& batch) override {
    if (left_-- <= 0) throw std::runtime_error("interrupted");
    return inner_.Run(batch);
  }

 private:
  Simulator& inner_;
  int left_;
};

TEST_F(Calibration, ResumeGivesTheSameResult) {
  const CalibrationOptions o = MakeOptions(MakeLab(Separable, kTruth, 0.01, test::Seed() + 21));
  AnalyticSimulator full_sim(Separable, 0.02, test::Seed() + 20);
  CalibrationState full_state;
  const CalibrationResult full = Calibrate(o, full_sim, &full_state);

  AnalyticSimulator sim(Separable, 0.02, test::Seed() + 20);
  InterruptingSimulator interrupted(sim, 2);
  CalibrationState saved;
  auto save = [&](const CalibrationState& s) { saved = StateFromJson(ToJson(s)); };  // through JSON, as on disk
  CalibrationState state;
  EXPECT_THROW(Calibrate(o, interrupted, &state, save), std::runtime_error);
  const int before = static_cast<int>(saved.runs.size());
  ASSERT_GT(before, 0);
  ASSERT_LT(before, static_cast<int>(full.runs.size()));

  AnalyticSimulator resumed_sim(Separable, 0.02, test::Seed() + 20);
  const CalibrationResult resumed = Calibrate(o, resumed_sim, &saved, save);
  EXPECT_EQ(resumed_sim.runs, static_cast<int>(full.runs.size()) - before);  // finished runs are not repeated
  ASSERT_EQ(resumed.runs.size(), full.runs.size());
  for (int j = 0; j < 2; ++j) {
    EXPECT_EQ(resumed.parameters[j].value, full.parameters[j].value);
    EXPECT_EQ(resumed.parameters[j].sigma, full.parameters[j].sigma);
  }
  EXPECT_EQ(resumed.confirmation.chi2, full.confirmation.chi2);
}

TEST_F(Calibration, IdentityCheckRecoversTheTruthAlmostExactly) {
  // The lab data are the simulator's own function at the truth, with 0.1 % errors everywhere.
  AnalyticSimulator sim(Separable, 0.001, test::Seed() + 31);
  const CalibrationOptions o = MakeOptions(MakeLab(Separable, kTruth, 0.001, test::Seed() + 32));
  CalibrationState state;
  const CalibrationResult r = Calibrate(o, sim, &state);
  for (int j = 0; j < 2; ++j) {
    const double range = o.parameters[j].max - o.parameters[j].min;
    EXPECT_LT(std::abs(r.parameters[j].value - kTruth[j]), 0.01 * range) << r.parameters[j].name;
    // Within 3σ (one draw; the 95 % interval misses in 1 of 20 and μ_p is slightly overconfident).
    EXPECT_LT(std::abs(r.parameters[j].value - kTruth[j]), 3 * r.parameters[j].sigma) << r.parameters[j].name;
  }
}

TEST_F(Calibration, InvalidOptionsAreRejectedWithTheReason) {
  CalibrationOptions o = MakeOptions(MakeLab(Separable, kTruth, 0.01, 1));
  std::string why;
  EXPECT_TRUE(o.Validate(&why)) << why;
  o.budget_runs = 10;
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("budget"), std::string::npos) << why;
  o = MakeOptions(MakeLab(Separable, kTruth, 0.01, 1));
  o.parameters[1].max = 0.0;
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("mu_w"), std::string::npos) << why;
  o = MakeOptions(MakeLab(Separable, kTruth, 0.01, 1));
  o.widths_mm = {3.0, 10.0};
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("outside"), std::string::npos) << why;
}

TEST(GpSurrogateTest, PredictiveErrorCoversTheTruth) {
  // y = sin(3 x0) + 0.5 x1² on 40 noisy points; 200 test points inside [0, 1]².
  std::mt19937_64 rng(test::Seed());
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  auto f = [](double a, double b) { return std::sin(3 * a) + 0.5 * b * b; };
  Eigen::MatrixXd x(40, 2);
  Eigen::VectorXd y(40), s = Eigen::VectorXd::Constant(40, 0.01);
  for (int i = 0; i < 40; ++i) {
    x(i, 0) = uniform(rng);
    x(i, 1) = uniform(rng);
    y(i) = f(x(i, 0), x(i, 1)) + 0.01 * normal(rng);
  }
  GpSurrogate gp;
  std::string why;
  ASSERT_TRUE(gp.Fit(x, y, s, &why)) << why;
  Eigen::MatrixXd xt(200, 2);
  for (int i = 0; i < 200; ++i) xt.row(i) << uniform(rng), uniform(rng);
  Eigen::VectorXd mean;
  Eigen::MatrixXd cov;
  gp.Predict(xt, &mean, &cov);
  int within = 0;
  double max_error = 0;
  for (int i = 0; i < 200; ++i) {
    const double e = std::abs(mean(i) - f(xt(i, 0), xt(i, 1)));
    max_error = std::max(max_error, e);
    if (e < 2 * std::sqrt(cov(i, i))) ++within;
  }
  EXPECT_GT(within, 170);  // ≳ 95 % expected
  EXPECT_LT(max_error, 0.1);
}


// A surrogate that is exactly a known function: noise-free training data on a grid of (u, w) that
// lies in the span of the trend (so the GP part carries nothing), tiny fixed hyperparameters.
GpSurrogate ExactSurrogate(const std::function<double(const Eigen::VectorXd&)>& f, int p, int quadratic) {
  std::vector<Eigen::VectorXd> pts;
  const int n = 5;
  const int m = p + 1;
  std::vector<int> idx(m, 0);
  for (;;) {
    Eigen::VectorXd x(m);
    for (int c = 0; c < m; ++c) x(c) = idx[c] / double(n - 1);
    pts.push_back(x);
    int c = 0;
    while (c < m && ++idx[c] == n) idx[c++] = 0;
    if (c == m) break;
  }
  Eigen::MatrixXd x(pts.size(), m);
  Eigen::VectorXd y(pts.size()), s = Eigen::VectorXd::Constant(pts.size(), 1e-6);
  for (size_t i = 0; i < pts.size(); ++i) {
    x.row(i) = pts[i].transpose();
    y(i) = f(pts[i]);
  }
  GpSurrogate gp;
  gp.set_quadratic_inputs(quadratic);
  GpHyperparameters h;
  h.length.assign(m, 1.0);
  h.signal_sd = 1e-4;
  h.extra_noise_sd = 1e-5;
  std::string why;
  EXPECT_TRUE(gp.Condition(x, y, s, h, &why)) << why;
  return gp;
}

TEST(CalibrationPosteriorTest, LaplaceEqualsTheExactPosteriorOfALinearGaussianModel) {
  // ln Q(u, w) = 5.5 + 0.3 u0 − 0.2 u1 + 0.2 u0 w + 0.3 u1 w: linear in u at every width, so with
  // Gaussian lab errors the posterior is exactly Gaussian with precision Bᵀ Σ_lab⁻¹ B.
  auto f = [](const Eigen::VectorXd& x) { return 5.5 + 0.3 * x(0) - 0.2 * x(1) + 0.2 * x(0) * x(2) + 0.3 * x(1) * x(2); };
  const GpSurrogate gp = ExactSurrogate(f, 2, 3);
  const std::vector<double> w{0.0, 1.0 / 3, 2.0 / 3, 1.0};
  const double sigma = 0.01;
  Eigen::VectorXd y(4);
  Eigen::MatrixXd b(4, 2);
  for (int k = 0; k < 4; ++k) {
    y(k) = f(Eigen::Vector3d(0.45, 0.55, w[k]));
    b.row(k) << 0.3 + 0.2 * w[k], -0.2 + 0.3 * w[k];
  }
  const Eigen::MatrixXd exact = (b.transpose() * b / (sigma * sigma)).inverse();
  const Posterior post(gp, w, true, y, Eigen::MatrixXd::Identity(4, 4) * sigma * sigma, 2);
  const PosteriorMaximum max = post.Maximise(SobolPoints(2, 64));
  EXPECT_NEAR(max.u(0), 0.45, 1e-4);
  EXPECT_NEAR(max.u(1), 0.55, 1e-4);
  const Laplace l = post.LaplaceAt(max.u, 7);
  double acceptance = 0;
  const Eigen::MatrixXd samples = post.Sample(max.u, l.covariance, 4000, 11, &acceptance);
  const Eigen::RowVectorXd mean = samples.colwise().mean();
  const Eigen::MatrixXd centred = samples.rowwise() - mean;
  const Eigen::MatrixXd mc = centred.transpose() * centred / (samples.rows() - 1);
  for (int j = 0; j < 2; ++j) {
    const double sd = std::sqrt(exact(j, j));
    EXPECT_NEAR(std::sqrt(l.covariance(j, j)) / sd, 1.0, 1e-3) << j;  // the Hessian, to its differencing error
    EXPECT_NEAR(l.sd_in_bounds(j) / sd, 1.0, 0.04) << j;             // inside the bounds: the same Gaussian
    EXPECT_NEAR(std::sqrt(mc(j, j)) / sd, 1.0, 0.1) << j;            // Metropolis, within its MC error
    EXPECT_NEAR(std::sqrt(mc(j, j)) / l.sd_in_bounds(j), 1.0, 0.1) << j;
  }
}

TEST(CalibrationPosteriorTest, LaplaceUsesTheFullHessianWhenTheMisfitIsNotSmall) {
  // ln Q(u, w) = 5.5 + 0.1 w + (u − 0.5)², lab 0.1 below the model's reach at every width: at the
  // maximum u = 0.5 the residuals are 10 σ and their gradient is zero, so Gauss–Newton JᵀJ is 0
  // while −ln p = Σ_k (t² + D)² / (2σ²) has curvature 3 · 2D/σ² (t = u − 0.5, D = 0.1).
  auto f = [](const Eigen::VectorXd& x) { return 5.5 + 0.1 * x(1) + (x(0) - 0.5) * (x(0) - 0.5); };
  const GpSurrogate gp = ExactSurrogate(f, 1, 1);
  const std::vector<double> w{0.0, 0.5, 1.0};
  const double sigma = 0.01, d = 0.1;
  Eigen::VectorXd y(3);
  for (int k = 0; k < 3; ++k) y(k) = 5.5 + 0.1 * w[k] - d;
  const Posterior post(gp, w, true, y, Eigen::MatrixXd::Identity(3, 3) * sigma * sigma, 1);
  const PosteriorMaximum max = post.Maximise(SobolPoints(1, 64));
  EXPECT_NEAR(max.u(0), 0.5, 1e-3);
  const Laplace l = post.LaplaceAt(max.u, 7);
  const double laplace_exact = 1.0 / std::sqrt(3 * 2 * d / (sigma * sigma));
  EXPECT_TRUE(l.full_rank);
  EXPECT_NEAR(l.sd_in_bounds(0) / laplace_exact, 1.0, 0.04);
  double acceptance = 0;
  const Eigen::MatrixXd samples = post.Sample(max.u, l.covariance, 4000, 11, &acceptance);
  const double mean = samples.col(0).mean();
  const double mc = std::sqrt((samples.col(0).array() - mean).square().sum() / (samples.rows() - 1));
  EXPECT_NEAR(mc / l.sd_in_bounds(0), 1.0, 0.1) << "Metropolis " << mc << " against Laplace " << l.sd_in_bounds(0);
}

TEST(CalibrationPosteriorTest, TruncatedGaussianSdAtABound) {
  // N(0, 1) truncated to [0, 1]: sd² = 1 − φ(1)/Z − ((φ(0) − φ(1))/Z)², Z = Φ(1) − Φ(0).
  const double phi0 = 1 / std::sqrt(2 * M_PI), phi1 = std::exp(-0.5) / std::sqrt(2 * M_PI);
  const double z = gsl_cdf_ugaussian_P(1.0) - 0.5, m = (phi0 - phi1) / z;
  const double exact = std::sqrt(1 - phi1 / z - m * m);
  const Eigen::VectorXd sd = TruncatedGaussianSd(Eigen::VectorXd::Zero(1), Eigen::MatrixXd::Identity(1, 1), 20000, 3);
  EXPECT_NEAR(sd(0) / exact, 1.0, 0.02) << sd(0) << " vs " << exact;
  // A flat direction (zero precision) in 2D: uniform over the box, sd 1/√12 in both coordinates.
  Eigen::MatrixXd flat = Eigen::MatrixXd::Zero(2, 2);
  const Eigen::VectorXd u = TruncatedGaussianSd(Eigen::Vector2d(0.3, 0.7), flat, 20000, 3);
  for (int j = 0; j < 2; ++j) EXPECT_NEAR(u(j) * std::sqrt(12.0), 1.0, 0.03) << j;
}

// The JSON of `hopper fit width` for lab data from the separable analytic law (d = 2 mm) at the truth.
nlohmann::json WidthFitJson(const std::vector<double>& truth, double rel_sigma, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  FitData data;
  for (double wb : {1.0, 2.0, 3.0, 4.5, 6.0, 8.0, 10.0, 14.0, 20.0}) {
    const double q = Separable(truth, wb);
    data.x.push_back(wb);
    data.y.push_back(q * (1 + rel_sigma * normal(rng)));
    data.sigma.push_back(rel_sigma * q);
  }
  data.grain_mm = {kGrainMm};
  FitOptions fo;
  fo.law = Law::kWidth;
  return ToJson(FitLaw(data, fo));
}

TEST_F(Calibration, WidthFitTargetRecoversTheKnownParameters) {
  // The separable law is the width law with Q0 = 400 (1 − 1.8 μ_p), β1 = 0.55 − 0.9 μ_w, β2 = 1.3.
  const nlohmann::json j = WidthFitJson(kTruth, 0.01, test::Seed() + 41);
  ASSERT_TRUE(j.at("converged").get<bool>());
  const WidthFitLaw law = ReadWidthFit(j, "synthetic_fit.json", kGrainMm);
  EXPECT_EQ(law.data_widths_mm.size(), 9u);
  CalibrationOptions o = MakeOptions(WidthFitTarget(law, kWidths));
  o.widths_mm = kWidths;
  ASSERT_EQ(o.lab.wb_mm, (std::vector<double>{1.0, 6.0, 20.0}));
  // Propagated covariance against a finite-difference Jacobian of the law.
  Eigen::Matrix3d jac;
  for (int k = 0; k < 3; ++k)
    for (int a = 0; a < 3; ++a) {
      WidthFitLaw up = law, down = law;
      double* pu[3] = {&up.q0_grains_per_s, &up.beta1, &up.beta2};
      double* pd[3] = {&down.q0_grains_per_s, &down.beta1, &down.beta2};
      const double h = 1e-6 * std::max(1.0, std::abs(*pu[a]));
      *pu[a] += h;
      *pd[a] -= h;
      jac(k, a) = (up.Q(o.lab.wb_mm[k]) - down.Q(o.lab.wb_mm[k])) / (2 * h);
    }
  const Eigen::Matrix3d cov = jac * law.covariance * jac.transpose();
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) EXPECT_NEAR(o.lab.q_cov(a, b), cov(a, b), 1e-6 * std::abs(cov(a, a))) << a << b;
  AnalyticSimulator sim(Separable, 0.02, test::Seed() + 42);
  CalibrationState state;
  const CalibrationResult r = Calibrate(o, sim, &state);
  EXPECT_LE(static_cast<int>(r.runs.size()), 50);
  for (int j2 = 0; j2 < 2; ++j2) {
    const FitParameter& p = r.parameters[j2];
    EXPECT_LT(std::abs(p.value - kTruth[j2]), 3 * p.sigma) << p.name << " = " << p.value << " ± " << p.sigma;
    EXPECT_LE(p.ci95_low, kTruth[j2]) << p.name;
    EXPECT_GE(p.ci95_high, kTruth[j2]) << p.name;
    EXPECT_LT(p.sigma, 0.15 * (o.parameters[j2].max - o.parameters[j2].min)) << p.name;
  }
  // The confirmation is against the law at its three widths, with the full covariance.
  EXPECT_EQ(r.confirmation.dof, 3);
  EXPECT_GT(r.confirmation.p_value, 1e-3);
}

TEST(CalibrationTargetTest, BadWidthFitsAreRefusedNamingTheKey) {
  const nlohmann::json good = WidthFitJson(kTruth, 0.01, 5);
  auto message = [](const nlohmann::json& j, double d = kGrainMm) {
    try {
      ReadWidthFit(j, "fit.json", d);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_EQ(message(good), "");
  nlohmann::json j = good;
  j["law"] = "beverloo";
  EXPECT_NE(message(j).find("fit.json: law = \"beverloo\""), std::string::npos) << message(j);
  j = good;
  j["converged"] = false;
  EXPECT_NE(message(j).find("converged = false"), std::string::npos) << message(j);
  j = good;
  j["parameters"][2]["sigma"] = nullptr;
  EXPECT_NE(message(j).find("parameters[beta2].sigma = null"), std::string::npos) << message(j);
  j = good;
  j["parameters"].erase(1);
  EXPECT_NE(message(j).find("parameters[beta1]"), std::string::npos) << message(j);
  j = good;
  j["correlation"]["matrix"][0][1] = j["correlation"]["matrix"][1][0] = 1.5;
  EXPECT_NE(message(j).find("positive definite"), std::string::npos) << message(j);
  EXPECT_NE(message(good, 0.0).find("d_mm = 0"), std::string::npos) << message(good, 0.0);
  const WidthFitLaw law = ReadWidthFit(good, "fit.json", kGrainMm);
  EXPECT_THROW(WidthFitTarget(law, {4.0, 10.0}), InputError);
}

}  // namespace
}  // namespace hopper::fit
