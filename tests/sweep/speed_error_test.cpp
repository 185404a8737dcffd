// The speed-against-error analysis on synthetic case results with known bias and noise: ΔQ/Q
// and its error recover the planted bias (and the error covers it as often as 2 σ should), the
// verdict rule (keeps / beyond / not resolved), the cost ratio; the study's sweep file on the
// quick scene (reference first, dt above the stable bound allowed, E at "auto"), the sweep-level
// allow_unsafe_dt key, and the prediction hopper sim prints from a study.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.hpp"
#include "sweep/plan.hpp"
#include "sweep/speed_error.hpp"
#include "sweep/tables.hpp"
#include "test_util.hpp"

namespace hopper::sweep {
namespace {

std::string QuickScene() { return test::SourceDir() + "/data_samples/scenes/quick.toml"; }

// A synthetic study: configuration i has true Q = q0 (1 + bias[i]), each repeat's Q drawn with
// standard deviation noise[i] q0 (and that σ reported as the run's own σ_Q), cost[i] CPU-s per s.
struct Synthetic {
  SweepPlan plan;
  std::vector<StudySetting> settings;
  std::vector<CaseRow> rows;
  std::vector<CaseTiming> timings;
};

Synthetic Make(const std::vector<double>& bias, const std::vector<double>& noise, const std::vector<double>& cost, int repeats,
               std::mt19937_64* rng, double q0 = 500) {
  Synthetic s;
  std::normal_distribution<double> normal(0, 1);
  s.plan.configurations.resize(bias.size());
  for (int k = 1; k <= repeats; ++k) s.plan.seeds.push_back(static_cast<std::uint64_t>(k));
  for (std::size_t ci = 0; ci < bias.size(); ++ci) {
    StudySetting st;
    st.configuration = static_cast<int>(ci);
    st.factor = ci == 0 ? "reference" : "dt";
    st.name = ci == 0 ? "reference" : "dt " + std::to_string(ci);
    st.dt_s = 1e-6 * static_cast<double>(ci + 1);
    st.stable_bound_s = 1.25e-6;
    st.skin_d = 0.2;
    st.youngs_Pa = 1e8;
    s.settings.push_back(st);
    for (int k = 1; k <= repeats; ++k) {
      SweepCase c;
      c.index = static_cast<int>(s.plan.cases.size());
      c.configuration = static_cast<int>(ci);
      c.seed = static_cast<std::uint64_t>(k);
      s.plan.cases.push_back(c);
      CaseRow r;
      r.index = c.index;
      r.seed = c.seed;
      r.status = "steady";
      r.complete = true;
      r.q_grains_s = q0 * (1 + bias[ci]) + noise[ci] * q0 * normal(*rng);
      r.q_se_grains_s = noise[ci] * q0;
      s.rows.push_back(r);
      CaseTiming t;
      t.simulated_s = 2.0;
      t.cpu_s = cost[ci] * t.simulated_s * (1 + 0.01 * normal(*rng));
      t.wall_s = t.cpu_s * 1.1;
      s.timings.push_back(t);
    }
  }
  return s;
}

TEST(SpeedError, VerdictRule) {
  EXPECT_EQ(SpeedErrorVerdict(0.005, 0.002, 0.01), "keeps |dQ/Q| < 1 %");   // 2σ range 0.1 .. 0.9 %
  EXPECT_EQ(SpeedErrorVerdict(-0.005, 0.002, 0.01), "keeps |dQ/Q| < 1 %");
  EXPECT_EQ(SpeedErrorVerdict(0.005, 0.003, 0.01), "not resolved");         // reaches 1.1 %
  EXPECT_EQ(SpeedErrorVerdict(0.0, 0.006, 0.01), "not resolved");
  EXPECT_EQ(SpeedErrorVerdict(0.02, 0.004, 0.01), "dQ/Q beyond 1 %");       // 2σ range 1.2 .. 2.8 %
  EXPECT_EQ(SpeedErrorVerdict(-0.02, 0.004, 0.01), "dQ/Q beyond 1 %");
  EXPECT_EQ(SpeedErrorVerdict(NAN, 0.004, 0.01), "no valid repeat");
}

TEST(SpeedError, PlantedBiasNoiseAndCostAreRecovered) {
  std::mt19937_64 rng(test::Seed());
  // reference; no bias, small noise; +5 % bias, small noise; no bias, large noise.
  const Synthetic s = Make({0, 0, 0.05, 0}, {0.001, 0.001, 0.001, 0.05}, {10, 5, 3.3, 10}, 4, &rng);
  const StudyResult r = AnalyseSpeedError(s.plan, s.settings, s.rows, s.timings, 0.01);
  ASSERT_EQ(r.settings.size(), 4u);
  EXPECT_EQ(r.settings[0].verdict, "reference");
  EXPECT_EQ(r.settings[1].verdict, "keeps |dQ/Q| < 1 %");
  EXPECT_EQ(r.settings[2].verdict, "dQ/Q beyond 1 %");
  EXPECT_EQ(r.settings[3].verdict, "not resolved");
  EXPECT_NEAR(r.settings[2].dq_rel, 0.05, 4 * r.settings[2].dq_rel_se);
  EXPECT_LT(r.settings[2].dq_rel_se, 0.003);
  // se of ΔQ/Q: the noise of 4 repeats of the setting and of the reference, √(0.05²/4 + 0.001²/4).
  EXPECT_NEAR(r.settings[3].dq_rel_se, 0.025, 0.0125);
  EXPECT_EQ(r.settings[1].cost_basis, "cpu");
  EXPECT_NEAR(r.settings[1].cost_rel, 0.5, 0.02);
  EXPECT_NEAR(r.settings[2].cost_rel, 0.33, 0.02);
  EXPECT_NEAR(r.settings[0].cost_s_per_s, 10, 0.2);
  EXPECT_GT(r.settings[1].cost_rel_se, 0);
  EXPECT_EQ(r.settings[1].q.n_used, 4);
}

// Over many synthetic studies, ΔQ/Q is unbiased and the 2σ interval holds the planted bias at
// least ~95 % of the time (se takes the larger of scatter and the runs' own σ: conservative).
TEST(SpeedError, ErrorCoversThePlantedBias) {
  std::mt19937_64 rng(test::Seed() + 1);
  const int trials = 400;
  int covered = 0;
  double sum = 0;
  for (int t = 0; t < trials; ++t) {
    const Synthetic s = Make({0, 0.02}, {0.01, 0.01}, {1, 1}, 4, &rng);
    const StudyResult r = AnalyseSpeedError(s.plan, s.settings, s.rows, s.timings, 0.01);
    const double d = r.settings[1].dq_rel, se = r.settings[1].dq_rel_se;
    covered += std::fabs(d - 0.02) < 2 * se;
    sum += d;
  }
  EXPECT_GE(covered, static_cast<int>(0.93 * trials)) << covered << " of " << trials;
  // mean over trials: standard deviation of one ΔQ/Q ≈ 1.02 √(2 · 0.01²/4) = 0.0072.
  EXPECT_NEAR(sum / trials, 0.02, 4 * 0.0072 / std::sqrt(trials));
}

TEST(SpeedError, FailedRepeatsAreLeftOutAndWallIsTheFallback) {
  std::mt19937_64 rng(test::Seed() + 2);
  Synthetic s = Make({0, 0}, {0.001, 0.001}, {4, 2}, 3, &rng);
  s.rows[4].status = "clogged";            // setting 1, seed 2
  s.timings[1].cpu_s = NAN;                // a case without exit.json CPU time: the study uses wall
  s.timings[5].cpu_s = 1e3;                // setting 1, seed 3: resumed (started twice): left out of the cost
  s.timings[5].whole = false;
  const StudyResult r = AnalyseSpeedError(s.plan, s.settings, s.rows, s.timings, 0.01);
  EXPECT_EQ(r.settings[1].q.n_used, 2);
  EXPECT_NE(std::find(r.settings[1].q.flags.begin(), r.settings[1].q.flags.end(), "clogged_seed_2"), r.settings[1].q.flags.end());
  EXPECT_EQ(r.settings[1].cost_basis, "wall");
  EXPECT_NEAR(r.settings[1].cost_rel, 0.5, 0.02);
  EXPECT_EQ(r.settings[1].cost_n, 2);
}

TEST(SpeedError, StudyPlanOfTheQuickScene) {
  StudyOptions o;
  o.scene_path = QuickScene();
  o.repeats = 2;
  o.duration_s = 0.3;
  const StudyPlan sp = PlanSpeedErrorStudy(o);
  EXPECT_NE(sp.sweep_text.find("allow_unsafe_dt = true"), std::string::npos) << sp.sweep_text;
  const SweepPlan plan = ParseSweep(sp.sweep_text, "study.toml");
  EXPECT_TRUE(plan.allow_unsafe_dt);
  const std::vector<StudySetting> st = StudySettings(plan);
  ASSERT_EQ(st.size(), 7u);  // reference, 2 dt, 2 skins, 2 E
  EXPECT_EQ(plan.cases.size(), 14u);
  EXPECT_TRUE(plan.cases[0].allow_unsafe_dt);
  EXPECT_EQ(st[0].factor, "reference");
  EXPECT_NEAR(st[0].dt_s, sp.reference_dt_s, 1e-15);
  EXPECT_NEAR(st[0].dt_over_bound(), 0.8, 1e-9);  // t_c/50 against the bound t_c/40
  EXPECT_EQ(st[1].factor, "dt");
  EXPECT_NEAR(st[1].dt_s, 2 * sp.reference_dt_s, 1e-15);
  EXPECT_EQ(st[3].factor, "skin");
  EXPECT_DOUBLE_EQ(st[3].skin_d, 0.1);
  EXPECT_NEAR(st[3].dt_s, sp.reference_dt_s, 1e-15);
  EXPECT_EQ(st[5].factor, "E");
  EXPECT_DOUBLE_EQ(st[5].youngs_Pa, 0.5e8);
  EXPECT_GT(st[5].dt_s, 1.2 * sp.reference_dt_s);  // "auto" at the softer E
  // A value equal to the reference's is left out (it would be the same run).
  o.skin_d = std::vector<double>{0.2, 0.4};
  const StudyPlan sp2 = PlanSpeedErrorStudy(o);
  ASSERT_EQ(sp2.skipped.size(), 1u);
  EXPECT_EQ(ParseSweep(sp2.sweep_text, "study.toml").configurations.size(), 6u);
  o.skin_d = std::vector<double>{-1};
  EXPECT_THROW(PlanSpeedErrorStudy(o), InputError);
}

TEST(SpeedError, SweepAllowUnsafeDt) {
  const std::string head = "[sweep]\nscene = \"" + QuickScene() + "\"\n";
  const std::string vary = "[vary]\n\"time.step_s\" = [2e-5]\n";  // above the quick scene's bound (~1.6e-5 s)
  try {
    ParseSweep(head + vary, "sw.toml");
    ADD_FAILURE() << "a dt above the bound was accepted without allow_unsafe_dt";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("stable bound"), std::string::npos) << e.what();
  }
  const SweepPlan p = ParseSweep(head + "allow_unsafe_dt = true\n" + vary, "sw.toml");
  ASSERT_EQ(p.cases.size(), 1u);
  EXPECT_TRUE(p.cases[0].allow_unsafe_dt);
  EXPECT_GT(p.cases[0].scene.time.step_s, p.cases[0].scene.time.stable_bound_s);
}

TEST(SpeedError, PredictionMatchesTheSettingOrSaysNoneApplies) {
  StudyOptions o;
  o.scene_path = QuickScene();
  o.repeats = 2;
  const SweepPlan plan = ParseSweep(PlanSpeedErrorStudy(o).sweep_text, "study.toml");
  const std::vector<StudySetting> st = StudySettings(plan);
  std::mt19937_64 rng(test::Seed() + 3);
  Synthetic s = Make({0, -0.006, 0.03, 0, 0, 0, 0}, std::vector<double>(7, 0.001), std::vector<double>(7, 1), 2, &rng);
  for (std::size_t i = 0; i < st.size(); ++i) s.settings[i] = st[i];
  s.plan.scene_path = plan.scene_path;
  s.plan.path = "study.toml";
  // The descriptor of the study's scene comes from the plan's reference case.
  for (SweepCase& c : s.plan.cases) c.scene = plan.cases[static_cast<std::size_t>(c.configuration) * 2].scene;
  const StudyResult r = AnalyseSpeedError(s.plan, s.settings, s.rows, s.timings, 0.01);
  nlohmann::json study = SpeedErrorJson(s.plan, r, s.rows, s.timings, Provenance{});
  study["file"] = "quick.json";

  sim::Scene scene = sim::LoadScene(QuickScene());
  ErrorPrediction p = PredictSpeedError(scene, study);
  EXPECT_TRUE(p.applies) << p.text;
  EXPECT_NE(p.text.find("reference settings"), std::string::npos) << p.text;
  scene.time.step_s = st[1].dt_s;  // 2 x the reference step
  p = PredictSpeedError(scene, study);
  EXPECT_TRUE(p.applies) << p.text;
  EXPECT_NE(p.text.find("-0.6"), std::string::npos) << p.text;
  scene.time.step_s = 1.5 * st[0].dt_s;  // not studied
  p = PredictSpeedError(scene, study);
  EXPECT_FALSE(p.applies) << p.text;
  EXPECT_NE(p.text.find("none applies"), std::string::npos) << p.text;
  scene = sim::LoadScene(QuickScene());
  scene.geometry.outlet_m *= 2;  // another hopper
  p = PredictSpeedError(scene, study);
  EXPECT_FALSE(p.applies) << p.text;
  EXPECT_NE(p.text.find("D_over_d"), std::string::npos) << p.text;
}

}  // namespace
}  // namespace hopper::sweep
