// The `hopper fit` command end to end: a synthetic campaign table with known truth, the JSON
// report (units, provenance, recovery within 3σ), bad input with exit status 2 and a message
// naming file, line, column and value, no convergence with exit status 3, and the lab sample
// campaign (data_samples/loadcell through `hopper rate`) giving back Q0 = 477, β1 = 0.29, β2 = 1.3.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <random>

#include "fit/fit_law.hpp"
#include "synthetic_data.hpp"
#include "test_util.hpp"

namespace hopper::fit {
namespace {

using test::RunHopper;

const std::array<double, 3> kWidthTruth = {477.0, 0.29, 1.3};

// A campaign-shaped table (the columns of `hopper rate`) from the width law with known noise.
void WriteCampaign(const std::string& path, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const FitData data = test_data::MakeData(Law::kWidth, kWidthTruth, test_data::Baffles(), 0.005, 0.0, rng);
  std::ofstream out(path);
  out << "# synthetic campaign: Q0 = 477, beta1 = 0.29, beta2 = 1.3\n"
      << "D_mm,W_B_mm,W_mm,d_mm,n_repeats,n_used,Q_grains_per_s,Q_se_grains_per_s,Q_sd_grains_per_s,"
         "Q_ci95_low_grains_per_s,Q_ci95_high_grains_per_s,Q_g_per_s,Q_se_g_per_s,flags\n";
  for (int i = 0; i < data.size(); ++i) {
    out << "18," << data.x[i] << "," << 18 + 2 * data.x[i] << ",2,5,5," << data.y[i] << "," << data.sigma[i] << ","
        << data.sigma[i] * std::sqrt(5.0) << ",0,0,0,0,\n";
  }
}

nlohmann::json ReadJson(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

const nlohmann::json& Param(const nlohmann::json& j, const std::string& name) {
  for (const auto& p : j["parameters"])
    if (p["name"] == name) return p;
  throw std::runtime_error("no parameter " + name);
}

TEST(CmdFitTest, WidthFitWritesJsonWithUnitsProvenanceAndTruth) {
  test::ScratchDir dir("cmd_fit_width");
  WriteCampaign(dir / "campaign.csv", test::Seed());
  const auto r = RunHopper("fit width --data " + dir / "campaign.csv" + " --out " + dir / "w.json" + " --cross-check");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("Q0"), std::string::npos);
  EXPECT_NE(r.out.find("grains/s"), std::string::npos);
  const nlohmann::json j = ReadJson(dir / "w.json");
  EXPECT_TRUE(j["converged"]);
  EXPECT_EQ(j["units"]["x"], "W_B_mm");
  EXPECT_EQ(Param(j, "Q0")["unit"], "grains/s");
  EXPECT_EQ(j["data"]["sigma_column"], "Q_se_grains_per_s");
  EXPECT_TRUE(j["provenance"].contains("git_commit"));
  EXPECT_NE(j["provenance"]["command"].get<std::string>().find("fit width"), std::string::npos);
  EXPECT_EQ(j["residuals"].size(), 13u);
  EXPECT_EQ(j["correlation"]["matrix"].size(), 3u);
  EXPECT_LT(j["gsl_cross_check"]["max_relative_difference"].get<double>(), 1e-6);
  for (int k = 0; k < 3; ++k) {
    const auto& p = j["parameters"][k];
    EXPECT_TRUE(p["identifiable"]);
    EXPECT_LT(std::abs(p["value"].get<double>() - kWidthTruth[k]), 3 * p["sigma"].get<double>()) << p["name"];
  }
  // Existing output without --force: refused (exit 2), file untouched.
  const auto again = RunHopper("fit width --data " + dir / "campaign.csv" + " --out " + dir / "w.json");
  EXPECT_EQ(again.status, 2);
  EXPECT_NE(again.err.find("w.json"), std::string::npos) << again.err;
}

TEST(CmdFitTest, ColumnsChosenByFlagsAndBeverloo) {
  test::ScratchDir dir("cmd_fit_columns");
  std::mt19937_64 rng(test::Seed() + 1);
  const FitData data = test_data::MakeData(Law::kBeverloo, {5.3, 1.6, 1.5}, test_data::Outlets(), 0.01, 0.0, rng);
  {
    std::ofstream out(dir / "sweep.csv");
    out << "outlet,rate,rate_err\n";
    for (int i = 0; i < data.size(); ++i) out << data.x[i] << "," << data.y[i] << "," << data.sigma[i] << "\n";
  }
  const auto r = RunHopper("fit beverloo --data " + dir / "sweep.csv" +
                           " --x outlet --y rate --sigma rate_err --d-mm 2 --out " + dir / "b.json");
  ASSERT_EQ(r.status, 0) << r.err;
  const nlohmann::json j = ReadJson(dir / "b.json");
  EXPECT_LT(std::abs(Param(j, "k")["value"].get<double>() - 1.6), 3 * Param(j, "k")["sigma"].get<double>());
  EXPECT_TRUE(Param(j, "n")["fixed"]);
  // Janda on the same data, for the AIC comparison on one table.
  const auto rj = RunHopper("fit janda --data " + dir / "sweep.csv" + " --x outlet --y rate --sigma rate_err --out " +
                            dir / "j.json");
  ASSERT_EQ(rj.status, 0) << rj.err;
  EXPECT_TRUE(ReadJson(dir / "j.json").contains("aic"));
}

TEST(CmdFitTest, BadInputExitsWithStatus2AndLocation) {
  test::ScratchDir dir("cmd_fit_bad");
  WriteCampaign(dir / "campaign.csv", test::Seed() + 2);
  const std::string data = " --data " + dir / "campaign.csv";

  auto r = RunHopper("fit width --data " + dir / "missing.csv");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("missing.csv: cannot open"), std::string::npos) << r.err;

  r = RunHopper("fit width" + data + " --y Q_wrong");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("no column \"Q_wrong\""), std::string::npos) << r.err;

  r = RunHopper("fit parabola" + data);
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("beverloo|janda|width|velocity|height"), std::string::npos) << r.err;

  {  // a non-numeric cell on line 4 (comment, header, first row, second row)
    std::ifstream in(dir / "campaign.csv");
    std::ofstream out(dir / "bad.csv");
    std::string line;
    for (int n = 1; std::getline(in, line); ++n) {
      if (n == 4) line = "18,1,20,2,5,5,54O.5,2.7,6,0,0,0,0,";
      out << line << "\n";
    }
  }
  r = RunHopper("fit width --data " + dir / "bad.csv");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("bad.csv:4: column \"Q_grains_per_s\": \"54O.5\""), std::string::npos) << r.err;

  {  // too few points for three parameters
    std::ofstream out(dir / "few.csv");
    out << "W_B_mm,d_mm,Q_grains_per_s,Q_se_grains_per_s\n1,2,570,3\n5,2,490,3\n20,2,477,3\n";
  }
  r = RunHopper("fit width --data " + dir / "few.csv");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("needs at least 4"), std::string::npos) << r.err;

  r = RunHopper("fit width" + data + " --start gamma=1");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("Q0|beta1|beta2"), std::string::npos) << r.err;
}

TEST(CmdFitTest, NoConvergenceExitsWithStatus3) {
  test::ScratchDir dir("cmd_fit_noconv");
  WriteCampaign(dir / "campaign.csv", test::Seed() + 3);
  const auto r = RunHopper("fit width --data " + dir / "campaign.csv" +
                           " --max-iterations 1 --start Q0=50 --start beta1=5 --start beta2=20 --out " + dir / "n.json");
  EXPECT_EQ(r.status, 3) << r.out << r.err;
  EXPECT_NE(r.err.find("NO_CONVERGENCE"), std::string::npos) << r.err;
  const nlohmann::json j = ReadJson(dir / "n.json");
  EXPECT_FALSE(j["converged"]);
}

// The lab sample campaign: 9 baffle lengths x 5 repeats generated from Q0 = 477 grains/s,
// beta1 = 0.29, beta2 = 1.3 with a 0.8 % repeat scatter (data_samples/loadcell/manifest.toml).
TEST(CmdFitTest, LabSampleCampaignGivesBackTheGeneratingLaw) {
  test::ScratchDir dir("cmd_fit_loadcell");
  const auto rate = RunHopper("rate --manifest " + test::SourceDir() + "/data_samples/loadcell/manifest.toml --out " +
                              dir / "loadcell" + " --force --quiet");
  ASSERT_EQ(rate.status, 0) << rate.err;
  for (const std::string mode : {"fit", "wide-mean"}) {
    const std::string out = dir / ("width_" + mode + ".json");
    const auto r = RunHopper("fit width --data " + dir / "loadcell/campaign.csv" + " --sigma-model pooled --q0 " +
                             mode + " --out " + out);
    ASSERT_EQ(r.status, 0) << r.err;
    const nlohmann::json j = ReadJson(out);
    for (int k = 0; k < 3; ++k) {
      const auto& p = j["parameters"][k];
      // The 95 % interval covers the generating value.
      EXPECT_LE(p["ci95_low"].get<double>(), kWidthTruth[k]) << mode << " " << p["name"];
      EXPECT_GE(p["ci95_high"].get<double>(), kWidthTruth[k]) << mode << " " << p["name"];
    }
    EXPECT_EQ(j["y0_mode"], mode == "fit" ? "fitted" : "wide_mean");
  }
}


// Non-physical, missing and absurd values in the table given to `hopper fit`.
TEST(CmdFitTest, NegativeMissingAndAbsurdValues) {
  test::ScratchDir dir("cmd_fit_values");
  auto table = [&](const std::string& name, const std::vector<std::string>& rows) {
    std::ofstream out(dir / name);
    out << "D_mm,Q_grains_per_s,Q_se_grains_per_s\n";
    for (const std::string& r : rows) out << r << "\n";
    return dir / name;
  };
  // Beverloo values 5.3 sqrt(2.5364) (D - 3.2)^1.5 with 1 % errors.
  const std::vector<std::string> good = {"10,149.3,1.5", "14,299.1,3", "18,479.6,4.8", "22,686.9,6.9", "26,916.8,9.2",
                                         "30,1166.4,11.7"};
  std::vector<std::string> negative = good;
  negative[2] = "18,-479.6,4.8";
  auto r = RunHopper("fit beverloo --data " + table("neg.csv", negative));
  EXPECT_EQ(r.status, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("neg.csv:4: column \"Q_grains_per_s\" = -479.6: a negative flow rate is not physical"),
            std::string::npos) << r.err;

  // NaN in x and in y: both rows skipped alike, named with their line and column.
  std::vector<std::string> with_nan = good;
  with_nan[1] = "nan,299.1,3";
  with_nan[3] = "22,NaN,6.9";
  r = RunHopper("fit beverloo --data " + table("nan.csv", with_nan) + " --out " + dir / "nan.json");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("nan.csv:3: no value in column(s) D_mm; row skipped"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("nan.csv:5: no value in column(s) Q_grains_per_s; row skipped"), std::string::npos) << r.err;
  EXPECT_NE(r.out.find("skipped rows without a value: 2 row(s): line 3 (D_mm), line 5 (Q_grains_per_s)"),
            std::string::npos) << r.out;
  const nlohmann::json j = ReadJson(dir / "nan.json");
  EXPECT_EQ(j["data"]["skipped_lines"], nlohmann::json::array({3, 5}));
  EXPECT_EQ(j["n_points"], 4);

  // 1e300: refused (exit 2); 1e20 grains/s: the solver does not move, which is not convergence (exit 3).
  std::vector<std::string> huge, big;
  for (const std::string& g : good) {
    const std::size_t a = g.find(','), b = g.rfind(',');
    huge.push_back(g.substr(0, a) + "," + g.substr(a + 1, b - a - 1) + "e298," + g.substr(b + 1) + "e298");
    big.push_back(g.substr(0, a) + "," + g.substr(a + 1, b - a - 1) + "e18," + g.substr(b + 1) + "e18");
  }
  r = RunHopper("fit beverloo --data " + table("huge.csv", huge));
  EXPECT_EQ(r.status, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("huge.csv:2: column \"Q_grains_per_s\""), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("outside the magnitudes a fit can handle"), std::string::npos) << r.err;
  r = RunHopper("fit beverloo --data " + table("big.csv", big));
  EXPECT_EQ(r.status, 3) << r.out << r.err;
  EXPECT_NE(r.out.find("status: NOT CONVERGED (NO_PROGRESS) after 0 iterations"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("implausible magnitudes"), std::string::npos) << r.err;
  r = RunHopper("fit beverloo --data " + table("good.csv", good));
  EXPECT_EQ(r.status, 0) << r.out << r.err;
}

}  // namespace
}  // namespace hopper::fit
