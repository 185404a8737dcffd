// hopper sim on the command line: bad scenes (unknown key, wrong type, out-of-range value,
// missing file, broken TOML, dt above the stable bound) exit 2 with the location in the message
// and write nothing; an existing output is not overwritten without --force; a small grains
// scene runs and writes results with provenance; the σ_Q fields (method, plateau flag,
// correlation time, degrees of freedom, 68/95 % half-widths) are written to results.json and
// results.h5 — read back from a short quick.toml run (plateau) and from a synthetic stream with
// a slow Ornstein-Uhlenbeck modulation (no plateau: the blocking-curve fit), checked against
// Student's t from GSL and the note that `hopper sim` prints.
#include <fmt/format.h>
#include <gsl/gsl_cdf.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <nlohmann/json.hpp>

#include "core/h5.hpp"
#include "core/units.hpp"
#include "sim/scene/run.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

void Write(const std::string& path, const std::string& text) {
  std::ofstream f(path);
  f << text;
}

struct BadScene {
  const char* name;
  const char* text;
  const char* expected;  // in stderr
};

TEST(SceneCli, BadScenesExitTwoWithLocationAndWriteNothing) {
  test::ScratchDir dir("scene_cli_bad");
  const BadScene cases[] = {
      {"unknown", "[geometry]\noutlet_mm = 18\noutlet_mmm = 18\n", "bad.toml:3: unknown key 'geometry.outlet_mmm'"},
      {"type", "[grains]\ndiameter_mm = \"two\"\n", "bad.toml:2: grains.diameter_mm = \"two\" has the wrong type"},
      {"range", "[contact]\nrestitution = 1.3\n", "bad.toml:2: contact.restitution = 1.3 violates 1e-6 <= restitution <= 1"},
      {"toml", "[geometry\noutlet_mm = 1\n", "bad.toml:1:"},
      {"dt", "[time]\nstep_s = 1e-4\n", "bad.toml:2: time.step_s = 0.0001 s exceeds the stable bound"},
  };
  for (const BadScene& c : cases) {
    SCOPED_TRACE(c.name);
    const std::string scene = dir / "bad.toml";
    Write(scene, test::WithHopperKind(c.text));
    const std::string out = dir / (std::string("out_") + c.name);
    const test::CommandResult r = test::RunHopper("sim " + scene + " --out " + out);
    EXPECT_EQ(r.status, 2) << r.err;
    EXPECT_NE(r.err.find(c.expected), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(out)) << "an output was written for a bad scene";
  }
  const test::CommandResult missing = test::RunHopper("sim " + (dir / "nope.toml") + " --out " + (dir / "o"));
  EXPECT_EQ(missing.status, 2);
  EXPECT_NE(missing.err.find("nope.toml: cannot open"), std::string::npos) << missing.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "o"));
}

TEST(SceneCli, GrainsSceneRunsAndRefusesToOverwrite) {
  test::ScratchDir dir("scene_cli_run");
  const std::string scene = dir / "two.toml";
  Write(scene,
        "[scene]\nkind = \"grains\"\n[gravity]\ngravity_m_s2 = 0\n[contact]\nrestitution = 0.8\n[time]\nduration_s = 1e-3\n"
        "trajectory_interval_s = 1e-4\n[[grain]]\nx_mm = 0\ny_mm = 0\nvx_m_s = 0.5\n[[grain]]\nx_mm = 2.4\ny_mm = 0\nvx_m_s = -0.5\n");
  const std::string out = dir / "run";
  const test::CommandResult r = test::RunHopper("--quiet sim " + scene + " --out " + out + " --threads 1");
  ASSERT_EQ(r.status, 0) << r.err;
  std::ifstream f(out + "/results.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["status"], "completed");
  EXPECT_EQ(j["grains"], 2);
  EXPECT_TRUE(j.contains("provenance"));
  EXPECT_NE(j["provenance"]["config"].get<std::string>().find("restitution = 0.8"), std::string::npos);
  for (const char* file : {"results.h5", "series.csv", "trajectory.h5", "trajectory.xdmf"})
    EXPECT_TRUE(std::filesystem::exists(out + "/" + file)) << file;
  const test::CommandResult again = test::RunHopper("--quiet sim " + scene + " --out " + out);
  EXPECT_EQ(again.status, 2);
  EXPECT_NE(again.err.find("--force"), std::string::npos) << again.err;
  const test::CommandResult forced = test::RunHopper("--quiet sim " + scene + " --out " + out + " --force --threads 1");
  EXPECT_EQ(forced.status, 0) << forced.err;
}

// The σ_Q fields of results.json and results.h5 agree with each other and are consistent:
// ci95 ⊇ ci68, both [low, high] pairs around Q, each half-width = t_ν σ_Q (GSL's Student t, an
// independent evaluation),
// ν > 0, the method one of the two names, and the plateau flag true exactly for "blocking".
void CheckSigmaQFields(const nlohmann::json& j, const std::string& h5_path, double grain_mass_kg) {
  ASSERT_EQ(j.at("status"), "steady");
  const double q = j.at("Q_grains_per_s"), se = j.at("Q_se_grains_per_s");
  const auto half = [&](const std::string& key) {  // half-width of a [low, high] pair centred on Q
    const nlohmann::json& p = j.at(key);
    const double centre = j.at(key.find("_g_per_s") != std::string::npos ? "Q_g_per_s" : "Q_grains_per_s");
    EXPECT_TRUE(p.is_array() && p.size() == 2) << key << " = " << p.dump();
    if (!p.is_array() || p.size() != 2) return std::nan("");
    EXPECT_NEAR(0.5 * (p[0].get<double>() + p[1].get<double>()), centre, 1e-9 * centre) << key;
    return 0.5 * (p[1].get<double>() - p[0].get<double>());
  };
  const double ci68 = half("Q_ci68_grains_per_s"), ci95 = half("Q_ci95_grains_per_s"), dof = j.at("Q_se_dof");
  const double tau = j.at("correlation_time_s");
  const std::string method = j.at("Q_se_method");
  const bool plateau = j.at("sigma_Q_plateau");
  EXPECT_GT(q, 0);
  EXPECT_GT(se, 0);
  EXPECT_GT(dof, 0);
  EXPECT_GE(tau, 0);
  EXPECT_GT(ci68, 0);
  EXPECT_GE(ci95, ci68);
  EXPECT_TRUE(method == "blocking" || method == "blocking_curve_fit") << method;
  EXPECT_EQ(plateau, method == "blocking") << method;
  if (!plateau) {
    EXPECT_GT(tau, 0) << "the fit found a slow part, so tau > 0";
  }
  EXPECT_NEAR(ci68, gsl_cdf_tdist_Pinv(0.84135, dof) * se, 1e-3 * ci68);
  EXPECT_NEAR(ci95, gsl_cdf_tdist_Pinv(0.975, dof) * se, 1e-9 * ci95);
  const double to_g = grain_mass_kg / kGram_kg;
  EXPECT_NEAR(half("Q_ci68_g_per_s"), ci68 * to_g, 1e-9 * ci68 * to_g);
  EXPECT_NEAR(half("Q_ci95_g_per_s"), ci95 * to_g, 1e-9 * ci95 * to_g);
  const nlohmann::json& window = j.at("window_s");
  EXPECT_DOUBLE_EQ(window.at(0).get<double>(), j.at("warmup_s").get<double>());
  EXPECT_GT(window.at(1).get<double>(), window.at(0).get<double>());

  H5File f = H5File::OpenRead(h5_path);
  const auto values = [&](const std::string& name, const std::string& unit, std::size_t n) {
    EXPECT_EQ(H5GetStringAttribute(f.id(), "/results/" + name, "unit"), unit) << name;
    const std::vector<double> v = H5ReadDoubles(f.id(), "/results/" + name);
    EXPECT_EQ(v.size(), n) << name;
    return v.size() == n ? v : std::vector<double>(n, std::nan(""));
  };
  const auto one = [&](const std::string& name, const std::string& unit) { return values(name, unit, 1)[0]; };
  const auto pair = [&](const std::string& name, const std::string& unit) {
    const std::vector<double> v = values(name, unit, 2);
    EXPECT_DOUBLE_EQ(v[0], j.at(name).at(0).get<double>()) << name;
    EXPECT_DOUBLE_EQ(v[1], j.at(name).at(1).get<double>()) << name;
  };
  EXPECT_DOUBLE_EQ(one("Q_se_grains_per_s", "1/s"), se);
  pair("Q_ci68_grains_per_s", "1/s");
  pair("Q_ci95_grains_per_s", "1/s");
  pair("Q_ci68_g_per_s", "g/s");
  pair("Q_ci95_g_per_s", "g/s");
  pair("window_s", "s");
  EXPECT_DOUBLE_EQ(one("Q_se_dof", "1"), dof);
  EXPECT_DOUBLE_EQ(one("correlation_time_s", "s"), tau);
  EXPECT_EQ(H5ReadInts(f.id(), "/results/sigma_Q_plateau"), std::vector<std::int64_t>{plateau ? 1 : 0});
  EXPECT_EQ(H5GetStringAttribute(f.id(), "/results", "Q_se_method"), method);
}

// A short quick.toml run (0.8 s of flow, steady): the fields are in both files and consistent;
// no plateau note unless the method says so.
TEST(SceneCli, QuickSceneWritesSigmaQFields) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "a 0.8 s DEM run; the Release build runs it, the writers are covered below under the sanitizers";
#endif
  test::ScratchDir dir("scene_cli_sigma_q");
  const std::string out = dir / "quick";
  const test::CommandResult r = test::RunHopper("--quiet sim " + test::SourceDir() + "/data_samples/scenes/quick.toml --out " +
                                                out + " --threads 1 --duration-s 0.8");
  ASSERT_EQ(r.status, 0) << r.err;
  std::ifstream in(out + "/results.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j.at("status"), "steady") << j.at("message");
  CheckSigmaQFields(j, out + "/results.h5", j.at("mean_grain_mass_kg"));
  EXPECT_EQ(r.err.find("reached no plateau") != std::string::npos, !j.at("sigma_Q_plateau").get<bool>()) << r.err;
}

// A rate of 1000 grains/s modulated by 5 % with correlation time 0.5 s over 20 s: the blocking
// sees blocks of <= 0.6 s and reaches no plateau (in > 80 % of realisations,
// scene_flow_stats_test), so σ_Q comes from the fit. The results files carry that, and the
// note names τ and ν.
TEST(SceneCli, NoPlateauIsWrittenAndExplained) {
  std::mt19937_64 rng(test::Seed() + 11);
  constexpr double kQ = 1000.0, kAmplitude = 0.05, kTau = 0.5, kBin = 0.01, kT = 20.0;
  sim::FlowRateEstimate q;
  for (int attempt = 0; attempt < 20; ++attempt) {
    std::normal_distribution<double> normal(0.0, 1.0);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const double phi = std::exp(-kBin / kTau);
    double z = normal(rng);
    std::vector<sim::Crossing> events;
    for (int i = 0; i < static_cast<int>(kT / kBin); ++i) {
      std::poisson_distribution<int> count(std::max(0.0, kQ * (1 + kAmplitude * z)) * kBin);
      std::vector<double> times(static_cast<std::size_t>(count(rng)));
      for (double& t : times) t = (i + u(rng)) * kBin;
      std::sort(times.begin(), times.end());
      for (double t : times) events.push_back({t, +1});
      z = phi * z + std::sqrt(1 - phi * phi) * normal(rng);
    }
    q = sim::EstimateFlowRate(events, 0.0, kT, kBin, 0.0);
    if (q.status == sim::FlowStatus::kSteady && !q.se_plateau) break;
  }
  ASSERT_EQ(q.status, sim::FlowStatus::kSteady) << q.message;
  ASSERT_FALSE(q.se_plateau) << "20 realisations all reached a plateau";

  sim::Scene scene;
  scene.name = "synthetic";
  scene.kind = sim::SceneKind::kGrains;
  scene.time.sample_interval_s = kBin;
  sim::RunResult r;
  r.status = ResultStatus::kSteady;
  r.flow = q;
  r.mean_grain_mass_kg = 3.2e-5;
  Provenance provenance = MakeProvenance();
  test::ScratchDir dir("scene_cli_no_plateau");
  sim::WriteResultsJson(dir / "results.json", scene, r, provenance, false);
  sim::WriteResultsH5(dir / "results.h5", scene, r, provenance, false);
  std::ifstream in(dir / "results.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j.at("Q_se_method"), "blocking_curve_fit");
  EXPECT_FALSE(j.at("sigma_Q_plateau").get<bool>());
  CheckSigmaQFields(j, dir / "results.h5", r.mean_grain_mass_kg);
  // Few degrees of freedom: the 95 % half-width is wider than the normal 1.96 σ_Q.
  EXPECT_GT(j.at("Q_ci95_grains_per_s").at(1).get<double>() - j.at("Q_grains_per_s").get<double>(),
            1.96 * j.at("Q_se_grains_per_s").get<double>());

  const std::string note = sim::SigmaQNote(q);
  EXPECT_EQ(note.find('\n'), std::string::npos) << "one line";
  EXPECT_NE(note.find("no plateau"), std::string::npos) << note;
  EXPECT_NE(note.find("blocking-curve fit"), std::string::npos) << note;
  EXPECT_NE(note.find(fmt::format("τ = {:.3g} s", q.correlation_time_s)), std::string::npos) << note;
  EXPECT_NE(note.find(fmt::format("ν = {:.3g}", q.se_dof)), std::string::npos) << note;
  EXPECT_NE(note.find("longer run"), std::string::npos) << note;
  // No note with a plateau or without a Q.
  sim::FlowRateEstimate plateau = q;
  plateau.se_plateau = true;
  EXPECT_EQ(sim::SigmaQNote(plateau), "");
  sim::FlowRateEstimate not_steady = q;
  not_steady.status = sim::FlowStatus::kNotSteady;
  EXPECT_EQ(sim::SigmaQNote(not_steady), "");
}

// Without a steady Q the new fields are null in JSON and NaN / -1 / "" in HDF5.
TEST(SceneCli, NotSteadyHasNoSigmaQFields) {
  sim::Scene scene;
  scene.name = "synthetic";
  scene.kind = sim::SceneKind::kGrains;
  sim::RunResult r;
  r.status = ResultStatus::kNotSteady;
  const Provenance provenance = MakeProvenance();
  test::ScratchDir dir("scene_cli_not_steady");
  sim::WriteResultsH5(dir / "results.h5", scene, r, provenance, false);
  const nlohmann::json j = sim::ResultsToJson(scene, r, provenance);
  for (const char* key : {"sigma_Q_plateau", "Q_se_method", "correlation_time_s", "Q_se_dof", "Q_ci68_grains_per_s",
                          "Q_ci95_grains_per_s", "Q_ci68_g_per_s", "Q_ci95_g_per_s", "window_s"})
    EXPECT_TRUE(j.at(key).is_null()) << key;
  H5File f = H5File::OpenRead(dir / "results.h5");
  EXPECT_TRUE(std::isnan(H5ReadDoubles(f.id(), "/results/Q_ci95_grains_per_s").at(0)));
  EXPECT_TRUE(std::isnan(H5ReadDoubles(f.id(), "/results/Q_se_dof").at(0)));
  EXPECT_EQ(H5ReadInts(f.id(), "/results/sigma_Q_plateau"), std::vector<std::int64_t>{-1});
  EXPECT_EQ(H5GetStringAttribute(f.id(), "/results", "Q_se_method"), "");
}

}  // namespace
}  // namespace hopper
