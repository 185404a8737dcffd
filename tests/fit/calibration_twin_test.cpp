// End-to-end tests of `hopper calibrate` (apps/cmd_calibrate.cpp) with real DEM runs through
// `hopper sweep`: the twin experiment of data_samples/calibration/twin_quick.toml, shortened for
// CI (25 runs of 0.5 s of flow on the twin hopper): the lab campaign there was made by
// generate.sh from DEM runs at the [truth] values through the load-cell synthesiser and
// `hopper rate`; the calibration must cover the truth with its 95 % intervals and recover the
// identifiable parameters within 2σ. Also: --resume continues without repeating runs, a second
// run in the same --out is refused, and bad calibration files exit 2 naming file:line and key.
#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "test_util.hpp"

namespace hopper {
namespace {

std::string Read(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The shipped twin file with a CI budget (everything else as shipped).
std::string CiTwinFile(const test::ScratchDir& dir, int runs) {
  const std::string src = test::SourceDir() + "/data_samples/calibration";
  std::string text = Read(src + "/twin_quick.toml");
  auto replace = [&](const std::string& from, const std::string& to) {
    const auto at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    if (at != std::string::npos) text.replace(at, from.size(), to);
  };
  replace("campaign = \"twin_lab/campaign.csv\"", "campaign = \"" + src + "/twin_lab/campaign.csv\"");
  replace("base = \"twin_scene.toml\"", "base = \"" + src + "/twin_scene.toml\"");
  replace("dem_runs = 50", "dem_runs = " + std::to_string(runs));
  const std::string path = dir / "twin_ci.toml";
  std::ofstream(path) << text;
  return path;
}

TEST(CalibrateTwin, RecoversTheTruthOfTheTwinExperiment) {
  test::ScratchDir dir("calibrate_twin");
  const std::string file = CiTwinFile(dir, 25);
  const test::CommandResult r =
      test::RunCommand(test::HopperExe() + " --quiet calibrate " + file + " --out " + (dir / "out"));
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  const nlohmann::json j = nlohmann::json::parse(Read(dir / "out/calibration.json"));
  EXPECT_LE(j["dem_runs"].get<int>(), 25);
  EXPECT_EQ(j["dem_runs"].get<int>(), static_cast<int>(j["runs"].size()));
  ASSERT_EQ(j["parameters"].size(), 2u);
  ASSERT_EQ(j["truth"].size(), 2u);
  for (const auto& t : j["truth"]) {
    // Every 95 % interval covers the truth; an identifiable parameter is within 2σ of it.
    EXPECT_TRUE(t["covered_by_ci95"].get<bool>()) << t.dump() << "\n" << r.out;
    for (const auto& p : j["parameters"])
      if (p["name"] == t["name"] && p["identifiable"].get<bool>()) EXPECT_TRUE(t["within_2_sigma"].get<bool>()) << t.dump();
  }
  EXPECT_TRUE(j["confirmation"]["done"].get<bool>());
  EXPECT_GT(j["confirmation"]["dof"].get<int>(), 0);
  EXPECT_NE(r.out.find("confirmation at"), std::string::npos) << r.out;

  // Resume of a finished calibration: every run comes from the state, none is executed again.
  const test::CommandResult again =
      test::RunCommand(test::HopperExe() + " --quiet calibrate " + file + " --out " + (dir / "out") + " --resume");
  ASSERT_EQ(again.status, 0) << again.err;
  const nlohmann::json k = nlohmann::json::parse(Read(dir / "out/calibration.json"));
  EXPECT_EQ(k["runs_executed"].get<int>(), 0);
  EXPECT_EQ(k["parameters"][0]["value"], j["parameters"][0]["value"]);
  EXPECT_EQ(k["parameters"][1]["sigma"], j["parameters"][1]["sigma"]);

  // Without --resume or --force the directory is not overwritten.
  const test::CommandResult refused =
      test::RunCommand(test::HopperExe() + " --quiet calibrate " + file + " --out " + (dir / "out"));
  EXPECT_EQ(refused.status, 2);
  EXPECT_NE(refused.err.find("--resume"), std::string::npos) << refused.err;
}

TEST(CalibrateTwin, BadCalibrationFilesExit2WithTheLocation) {
  test::ScratchDir dir("calibrate_bad");
  const std::string good = Read(CiTwinFile(dir, 25));
  struct Case {
    std::string from, to, expect;
  } cases[] = {
      {"max = 0.15", "max = -0.15", "max > min"},
      {"dem_runs = 25", "dem_runs = 5", "budget"},
      {"[truth]", "[truth]\nmu_x = 1", "mu_x"},
      {"sigma = \"pooled\"", "sigma = \"guess\"", "measured"},
  };
  for (const Case& c : cases) {
    std::string text = good;
    text.replace(text.find(c.from), c.from.size(), c.to);
    const std::string path = dir / "bad.toml";
    std::ofstream(path) << text;
    const test::CommandResult r = test::RunCommand(test::HopperExe() + " calibrate " + path + " --out " + (dir / "o"));
    EXPECT_EQ(r.status, 2) << c.to << ": " << r.err;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.to << ": " << r.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "o/calibration.json"));
  }
}

TEST(CalibrateTwin, WidthFitTargetErrorsNameTheLineAndKey) {
  test::ScratchDir dir("calibrate_width_fit_bad");
  const std::string src = test::SourceDir() + "/data_samples/calibration";
  const std::string good = Read(CiTwinFile(dir, 25));
  // The width law fitted to the twin campaign, and a copy that claims another law.
  const test::CommandResult fit = test::RunCommand(test::HopperExe() + " --quiet fit width --data " + src +
                                                   "/twin_lab/campaign.csv --out " + (dir / "fit.json"));
  ASSERT_EQ(fit.status, 0) << fit.err;
  nlohmann::json other = nlohmann::json::parse(Read(dir / "fit.json"));
  other["law"] = "beverloo";
  std::ofstream(dir / "beverloo.json") << other.dump();
  const std::string campaign = "campaign = \"" + src + "/twin_lab/campaign.csv\"";
  struct Case {
    std::string from, to, expect;
  } cases[] = {
      {campaign, "width_fit = \"" + (dir / "missing.json") + "\"", "looked for"},
      {campaign, "width_fit = \"" + (dir / "beverloo.json") + "\"", "law = \"beverloo\": expected \"width\""},
      {campaign, campaign + "\nwidth_fit = \"" + (dir / "fit.json") + "\"\nd_mm = -1", "d_mm > 0"},
      {campaign, "width_fit = \"" + (dir / "fit.json") + "\"", "no sigma without a campaign"},
      {campaign, "", "width_fit"},
  };
  for (const Case& c : cases) {
    std::string text = good;
    text.replace(text.find(c.from), c.from.size(), c.to);
    const std::string path = dir / "bad.toml";
    std::ofstream(path) << text;
    const test::CommandResult r = test::RunCommand(test::HopperExe() + " calibrate " + path + " --out " + (dir / "o"));
    EXPECT_EQ(r.status, 2) << c.to << ": " << r.err;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.to << ": " << r.err;
    const auto at = r.err.find("bad.toml:");
    ASSERT_NE(at, std::string::npos) << r.err;
    EXPECT_TRUE(std::isdigit(static_cast<unsigned char>(r.err[at + 9]))) << "file:line in " << r.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "o/calibration.json"));
  }
}

}  // namespace
}  // namespace hopper
