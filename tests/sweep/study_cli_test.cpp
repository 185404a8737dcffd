// hopper study speed-error end to end on a tiny hopper (a low, narrow, soft variant of the quick
// scene; 0.15 s of flow): 4 settings (the reference, the default dt = 2 and 3 x the reference
// step, above the stable bound and so run with the sweep's allow_unsafe_dt, and a skin) x 2 seeds.
//   - the first run runs 8 cases (one start each in runs.log), none fails;
//   - the outputs: speed_error.csv columns, speed_error.json fields, table.md's Markdown table;
//   - a bias is planted in the cache (the dt cases' Q set 10 % above the reference's, the skin
//     cases' 0.2 % above, all with a small σ_Q): the second run starts no case (all from the cache)
//     and finds ΔQ/Q = +10 % (beyond 1 %) and +0.2 % (keeps |ΔQ/Q| < 1 %);
//   - the study of another scene in the same --out is refused (exit 2) without --force;
//   - hopper sim at dt = 2 x the reference step prints that setting's ΔQ/Q from the study.
// Nothing here depends on timing.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/csv_read.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string Read(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int Starts(const std::string& cache) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(cache)) {
    std::ifstream in(e.path() / "runs.log");
    std::string line;
    while (std::getline(in, line)) ++n;
  }
  return n;
}

TEST(StudyCli, SpeedErrorRunsCachesAndFindsAPlantedBias) {
  test::ScratchDir dir("study_cli");
  std::string scene = Read(test::SourceDir() + "/data_samples/scenes/quick.toml");
  auto set = [&](const std::string& key, const std::string& value) {
    const std::size_t at = scene.find("\n" + key + " = ");
    ASSERT_NE(at, std::string::npos) << key;
    scene.replace(at + 1, scene.find('\n', at + 1) - at - 1, key + " = " + value);
  };
  set("fill_height_mm", "45.0");
  set("height_mm", "70.0");
  set("baffle_length_d", "2.0");
  set("youngs_modulus_Pa", "2.0e7");
  set("settle_max_s", "0.1");
  set("warmup_min_s", "0.05");
  set("trajectory_interval_s", "0.0");
  set("name", "\"tiny\"");
  const std::string scene_path = dir / "tiny.toml";
  std::ofstream(scene_path) << scene;
  const std::string out = dir / "study";
  const std::string args = "--quiet study speed-error " + scene_path + " --out " + out +
                           " --repeats 2 --duration-s 0.15 --skin 0.4 --youngs none --jobs 2";

  test::CommandResult r = test::RunHopper(args);
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_EQ(Starts(out + "/cases"), 8);
  EXPECT_NE(Read(out + "/study.toml").find("allow_unsafe_dt = true"), std::string::npos);

  // Schema of the outputs.
  const CsvInput csv = ReadCsvInput(out + "/speed_error.csv");
  for (const char* c : {"setting", "factor", "dt_s", "dt_over_bound", "skin_d", "youngs_modulus_Pa", "n_used", "Q_grains_per_s",
                        "Q_se_grains_per_s", "dQ_rel_pct", "dQ_rel_se_pct", "cost_s_per_sim_s", "cost_se_s_per_sim_s", "cost_rel",
                        "cost_rel_se", "verdict"})
    EXPECT_NE(std::find(csv.columns.begin(), csv.columns.end(), c), csv.columns.end()) << c;
  EXPECT_EQ(csv.rows.size(), 4u);
  json j = json::parse(Read(out + "/speed_error.json"));
  EXPECT_EQ(j["kind"], "hopper speed-error study");
  ASSERT_EQ(j["settings"].size(), 4u);
  ASSERT_EQ(j["cases"].size(), 8u);
  EXPECT_EQ(j["settings"][0]["factor"], "reference");
  EXPECT_EQ(j["settings"][1]["factor"], "dt");
  EXPECT_GT(j["settings"][1]["dt_over_bound"].get<double>(), 1.0);  // ran with --allow-unsafe-dt
  EXPECT_EQ(j["settings"][2]["factor"], "dt");
  EXPECT_EQ(j["settings"][3]["factor"], "skin");
  EXPECT_EQ(j["settings"][0]["cost_basis"], "cpu");
  for (const json& c : j["cases"]) {
    EXPECT_TRUE(c["status"] != "error" && c["status"] != "failed" && c["status"] != "crashed") << c.dump();
    EXPECT_GT(c["cpu_s"].get<double>(), 0) << c.dump();
    EXPECT_NEAR(c["simulated_s"].get<double>(), 0.15, 0.01) << c.dump();
  }
  for (const char* k : {"scene", "machine", "provenance", "tolerance_rel"}) EXPECT_TRUE(j.contains(k)) << k;
  const std::string md = Read(out + "/table.md");
  EXPECT_NE(md.find("\n| setting | dt (s) |"), std::string::npos) << md;

  // Plant a bias in the cached results: reference 100, dt 110, skin 100.2 grains/s (σ_Q 0.05).
  for (const json& c : j["cases"]) {
    const std::string path = out + "/cases/" + c["case_hash"].get<std::string>() + "/results.json";
    json res = json::parse(Read(path));
    const std::string s = c["setting"];
    res["status"] = "steady";
    res["Q_grains_per_s"] = s == "reference" ? 100.0 : s.rfind("dt", 0) == 0 ? 110.0 : 100.2;
    res["Q_se_grains_per_s"] = 0.05;
    std::ofstream(path) << res.dump();
  }
  r = test::RunHopper(args);
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_EQ(Starts(out + "/cases"), 8) << "the second run started a case";
  EXPECT_NE(r.out.find("8 from the cache"), std::string::npos) << r.out;
  j = json::parse(Read(out + "/speed_error.json"));
  EXPECT_NEAR(j["settings"][1]["dQ_rel"].get<double>(), 0.10, 1e-9);
  const double se_q = std::sqrt(2 * 0.05 * 0.05) / 2;  // √(Σσ_i²)/n: the two repeats agree exactly
  EXPECT_NEAR(j["settings"][1]["dQ_rel_se"].get<double>(), 1.1 * std::hypot(se_q / 110, se_q / 100), 1e-9);
  EXPECT_EQ(j["settings"][1]["verdict"], "dQ/Q beyond 1 %");
  EXPECT_EQ(j["settings"][2]["verdict"], "dQ/Q beyond 1 %");
  EXPECT_NEAR(j["settings"][3]["dQ_rel"].get<double>(), 0.002, 1e-9);
  EXPECT_EQ(j["settings"][3]["verdict"], "keeps |dQ/Q| < 1 %");

  // The study of another scene into the same folder: refused, nothing run.
  std::ofstream(dir / "other.toml") << scene;
  r = test::RunHopper("--quiet study speed-error " + (dir / "other.toml") + " --out " + out + " --repeats 2 --duration-s 0.15");
  EXPECT_EQ(r.status, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("holds the study of another scene"), std::string::npos) << r.err;
  EXPECT_EQ(Starts(out + "/cases"), 8);

  // hopper sim at the study's dt setting prints that setting's predicted error.
  const double dt = j["settings"][1]["dt_s"].get<double>();
  std::string fast = scene;
  const std::string word = "step_s = \"auto\"";
  fast.replace(fast.find(word), word.size(), "step_s = " + fmt::format("{}", dt));
  std::ofstream(dir / "tiny_dt.toml") << fast;
  r = test::RunCommand("HOPPER_SPEED_STUDIES=" + out + "/speed_error.json " + test::HopperExe() + " --quiet sim " + (dir / "tiny_dt.toml") +
                       " --out " + (dir / "sim") + " --duration-s 0.05 --allow-unsafe-dt");
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("predicted error: dQ/Q = +10.00"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace hopper
