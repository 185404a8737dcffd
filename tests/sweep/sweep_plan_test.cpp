// Sweep files and case identity: expansion (cross, zip, [[case]] x [vary], seeds, repeats,
// ranges), the effective scene text, content hashes (the same resolved scene written two ways
// is one case; a changed key or seed is another; the scene name is not part of the key),
// validation messages with the sweep file's line before anything runs, and the per-configuration
// statistics (mean, scatter, the se rule, Student's t) on rows with known values.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/hash.hpp"
#include "exp/loadcell/campaign.hpp"
#include "sweep/plan.hpp"
#include "sweep/tables.hpp"
#include "../sim/every_key_scenes.hpp"
#include "test_util.hpp"

namespace hopper::sweep {
namespace {

std::string QuickScene() { return test::SourceDir() + "/data_samples/scenes/quick.toml"; }

SweepPlan Parse(const std::string& body, const std::string& head = "") {
  return ParseSweep("[sweep]\nscene = \"" + QuickScene() + "\"\n" + head + body, "sw.toml");
}

std::string MessageOf(const std::string& body) {
  try {
    Parse(body);
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(SweepPlan, CrossZipCasesSeedsAndRanges) {
  const SweepPlan cross = Parse("seeds = [4, 9]\n[vary]\n\"geometry.baffle_length_d\" = [1, 2, 3]\n\"contact.friction\" = [0.3, 0.6]\n");
  ASSERT_EQ(cross.configurations.size(), 6u);
  ASSERT_EQ(cross.cases.size(), 12u);
  EXPECT_EQ(cross.keys, (std::vector<std::string>{"geometry.baffle_length_d", "contact.friction"}));
  // First key slowest, seeds innermost.
  EXPECT_EQ(cross.cases[0].assignments[0].value_text, "1");
  EXPECT_EQ(cross.cases[0].assignments[1].value_text, "0.3");
  EXPECT_EQ(cross.cases[0].seed, 4u);
  EXPECT_EQ(cross.cases[1].seed, 9u);
  EXPECT_EQ(cross.cases[2].assignments[1].value_text, "0.6");
  EXPECT_EQ(cross.cases[4].assignments[0].value_text, "2");
  EXPECT_DOUBLE_EQ(cross.cases[4].scene.geometry.baffle_length_m, 0.004);
  EXPECT_DOUBLE_EQ(cross.cases[2].scene.contact.friction, 0.6);
  EXPECT_EQ(cross.cases[1].scene.seed, 9u);
  EXPECT_EQ(cross.cases[0].assignments[0].where, "sw.toml:5");

  const SweepPlan zip = Parse("combine = \"zip\"\nrepeats = 3\nduration_s = 0.4\n[vary]\n\"geometry.baffle_length_d\" = [1, 2]\n"
                              "\"contact.friction\" = { start = 0.2, stop = 0.4, num = 2 }\n");
  ASSERT_EQ(zip.configurations.size(), 2u);
  ASSERT_EQ(zip.cases.size(), 6u);
  EXPECT_EQ(zip.seeds, (std::vector<std::uint64_t>{1, 2, 3}));
  EXPECT_DOUBLE_EQ(zip.cases[3].scene.contact.friction, 0.4);
  EXPECT_DOUBLE_EQ(zip.cases[3].scene.time.duration_s, 0.4);

  const SweepPlan range = Parse("[vary]\n\"contact.plate_friction\" = { start = 0.0, stop = 0.3, num = 4 }\n");
  ASSERT_EQ(range.cases.size(), 4u);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(range.cases[i].scene.contact.plate_friction, 0.1 * i, 1e-12);
  EXPECT_EQ(range.cases[0].seed, 7u) << "no seeds: the base scene's run.seed";

  // [[case]] tables crossed with [vary], case-major; keys as columns in order of appearance.
  const SweepPlan both = Parse("seeds = [1]\n[vary]\n\"geometry.baffle_length_d\" = [1, 2]\n[[case]]\n\"contact.plate_friction\" = 0.12\n"
                               "\"contact.wall_friction\" = 0.4\n[[case]]\n\"contact.plate_friction\" = 0.2\n");
  ASSERT_EQ(both.cases.size(), 4u);
  EXPECT_EQ(both.keys, (std::vector<std::string>{"contact.plate_friction", "contact.wall_friction", "geometry.baffle_length_d"}));
  EXPECT_DOUBLE_EQ(both.cases[1].scene.contact.plate_friction, 0.12);
  EXPECT_DOUBLE_EQ(both.cases[1].scene.geometry.baffle_length_m, 0.004);
  EXPECT_DOUBLE_EQ(both.cases[2].scene.contact.wall_friction, 0.5) << "case 2 keeps the base wall friction";

  // Unquoted TOML dotted keys mean the same.
  const SweepPlan dotted = Parse("seeds = [1]\n[vary]\ngeometry.baffle_length_d = [1, 2]\n");
  ASSERT_EQ(dotted.cases.size(), 2u);
  EXPECT_EQ(dotted.cases[1].hash, Parse("seeds = [1]\n[vary]\n\"geometry.baffle_length_d\" = [1, 2]\n").cases[1].hash);
  EXPECT_EQ(dotted.keys, (std::vector<std::string>{"geometry.baffle_length_d"}));
}

// The shipped sweep files load (every case parsed and resolved, as before a run) and expand to
// the cases their [vary] tables and seeds say: widths x seeds, and (W_B x D) x seeds.
TEST(SweepPlan, ShippedSweepFilesLoadWithTheirCases) {
  const std::string dir = test::SourceDir() + "/data_samples/sweeps/";
  const SweepPlan quick = LoadSweep(dir + "quick_width.toml");
  EXPECT_EQ(quick.cases.size(), 9u * 2u);
  const SweepPlan width = LoadSweep(dir + "paper_width.toml");
  ASSERT_EQ(width.cases.size(), 9u * 2u);
  EXPECT_NEAR(width.cases[0].scene.geometry.baffle_length_m, 0.001, 1e-12);   // 0.5 d
  EXPECT_NEAR(width.cases[17].scene.geometry.baffle_length_m, 0.045, 1e-12);  // 22.5 d
  EXPECT_EQ(width.cases[0].scene.reinject.mode, sim::ReinjectMode::kPeriodic);
  const SweepPlan outlet = LoadSweep(dir + "paper_outlet.toml");
  ASSERT_EQ(outlet.cases.size(), 2u * 7u * 2u);
  EXPECT_NEAR(outlet.cases[0].scene.geometry.outlet_m, 0.008, 1e-12);
  EXPECT_NEAR(outlet.cases[0].scene.geometry.baffle_length_m, 0.003, 1e-12);   // 1.5 d
  EXPECT_NEAR(outlet.cases[27].scene.geometry.outlet_m, 0.026, 1e-12);
  EXPECT_NEAR(outlet.cases[27].scene.geometry.baffle_length_m, 0.030, 1e-12);  // 15 d
  for (const SweepPlan* plan : {&width, &outlet})
    for (const SweepCase& c : plan->cases) EXPECT_DOUBLE_EQ(c.scene.time.duration_s, 2.5) << c.index;
}

TEST(SweepPlan, HashIsTheResolvedSceneSeedAndEngine) {
  // W_B = 5 d = 10 mm (d = 2 mm): written as _d or _mm, one case.
  const SweepPlan d = Parse("seeds = [3]\n[[case]]\n\"geometry.baffle_length_d\" = 5\n");
  const SweepPlan mm = Parse("seeds = [3]\n[[case]]\n\"geometry.baffle_length_mm\" = 10.0\n");
  EXPECT_EQ(d.cases[0].hash, mm.cases[0].hash);
  EXPECT_EQ(d.cases[0].hash.size(), 64u);
  // The base scene is W_B = 5 d already: the empty sweep is the same case too.
  EXPECT_EQ(Parse("seeds = [3]\n").cases[0].hash, d.cases[0].hash);
  // Another seed, another value: other cases.
  EXPECT_NE(Parse("seeds = [4]\n").cases[0].hash, d.cases[0].hash);
  EXPECT_NE(Parse("seeds = [3]\n[[case]]\n\"geometry.baffle_length_d\" = 5.5\n").cases[0].hash, d.cases[0].hash);
  EXPECT_NE(Parse("seeds = [3]\n[[case]]\n\"contact.restitution\" = 0.8\n").cases[0].hash, d.cases[0].hash);
  // The name of the scene and the thread count are not physics.
  EXPECT_EQ(Parse("seeds = [3]\n[[case]]\n\"scene.kind\" = \"hopper\"\n\"run.threads\" = 2\n").cases[0].hash, d.cases[0].hash);
  // Same canonical text <=> same hash; the engine version is part of it.
  sim::Scene s = d.cases[0].scene;
  s.name = "renamed";
  s.text = "# other comments";
  EXPECT_EQ(CaseHash(s), d.cases[0].hash);
  const std::string canonical = sim::SceneToToml(CaseKeyScene(s));
  EXPECT_NE(canonical.find("\n[geometry]\noutlet_mm = 10.0\nbaffle_length_d = 5.0\n"), std::string::npos) << canonical;
  EXPECT_EQ(Sha256Hex(canonical + "engine = " + kEngineVersion + "\n"), d.cases[0].hash);
  EXPECT_NE(Sha256Hex(canonical), d.cases[0].hash) << "kEngineVersion must enter the key";
  // "auto" and the same step given as a number are one run.
  sim::Scene explicit_step = s;
  explicit_step.time.step_auto = false;
  EXPECT_EQ(CaseHash(explicit_step), d.cases[0].hash);
}

// A changed value on any line of the canonical scene text (a small change of a number, the other
// boolean, another word) must change the case key, except for the keys that change no result
// (CaseKeyScene): the key holds every scene key, also one added after this test was written.
// scene.kind is not changed (the other kind is another set of tables).
std::string ChangedValue(const std::string& key, const std::string& value, int attempt) {
  if (value == "true") return "false";
  if (value == "false") return "true";
  if (value == "\"auto\"") return "2e-6";
  if (value.front() == '"') {
    static const std::map<std::string, std::string> other = {{"fill.method", "\"deposit\""}, {"reinject.mode", "\"periodic\""},
                                                              {"fields.kernel", "\"lucy\""}, {"scene.name", "\"other\""}};
    return other.count(key) ? other.at(key) : "";
  }
  if (value.front() == '[') {  // a wall end [x, y]: shift x
    const double x = std::stod(value.substr(1));
    return fmt::format("[{}, {}", x + 0.5, value.substr(value.find(',') + 2));
  }
  if (value.find_first_of(".eE") == std::string::npos) return std::to_string(std::stoll(value) + (attempt == 0 ? 1 : -1));
  const double v = std::stod(value);
  const double factors[] = {1.01, 0.99};
  return fmt::format("{}", v == 0 ? (attempt == 0 ? 0.01 : 0.001) : v * factors[attempt % 2]);
}

TEST(SweepPlan, EveryKeyOfTheSceneIsInTheCaseKey) {
  const std::set<std::string> not_in_key = {"scene.name", "run.threads", "run.checkpoint_interval_s"};
  for (const char* scene : {test::kEveryKeyHopperScene, test::kEveryKeyGrainsScene}) {
    const std::string text = sim::SceneToToml(sim::ParseScene(scene, "every_key.toml"));
    const std::string hash = CaseHash(sim::ParseScene(text, "canonical"));
    std::istringstream lines(text);
    std::vector<std::string> all;
    for (std::string line; std::getline(lines, line);) all.push_back(line);
    std::string table;
    int changed = 0;
    for (std::size_t i = 0; i < all.size(); ++i) {
      const std::string& line = all[i];
      if (line.empty()) continue;
      if (line.front() == '[') {
        table = line.substr(line.find_first_not_of('['), line.find(']') - line.find_first_not_of('['));
        continue;
      }
      const std::string key = table + "." + line.substr(0, line.find(" = "));
      const std::string value = line.substr(line.find(" = ") + 3);
      if (key == "scene.kind") continue;
      bool parsed = false;
      for (int attempt = 0; attempt < 2 && !parsed; ++attempt) {
        const std::string v = ChangedValue(key, value, attempt);
        ASSERT_FALSE(v.empty()) << key << " = " << value << ": no other value known to this test";
        std::vector<std::string> other = all;
        other[i] = line.substr(0, line.find(" = ") + 3) + v;
        std::string changed_text;
        for (const std::string& l : other) changed_text += l + "\n";
        try {
          const std::string other_hash = CaseHash(sim::ParseScene(changed_text, "changed"));
          parsed = true;
          if (not_in_key.count(key)) {
            EXPECT_EQ(other_hash, hash) << key << " = " << v << " changes no result";
          } else {
            EXPECT_NE(other_hash, hash) << key << " = " << v << " (was " << value << ") must change the case key";
          }
        } catch (const InputError&) {
          // that value breaks a rule: try the other direction
        }
      }
      EXPECT_TRUE(parsed) << key << " = " << value << ": no valid changed value";
      ++changed;
    }
    EXPECT_GT(changed, 20) << text;
  }
}

TEST(SweepPlan, EffectiveSceneAssignsDottedKeys) {
  const std::string base = "[geometry]\nbaffle_length_d = 5.0\n[run]\nseed = 7\n";
  const std::string text = EffectiveSceneText(base, "b.toml",
                                              {{"geometry.baffle_length_mm", "12.0", "sw.toml:3"}, {"fields.interval_s", "0.02", "sw.toml:4"}},
                                              11, 0.7);
  const toml::table t = toml::parse(text);
  EXPECT_FALSE(t["geometry"]["baffle_length_d"]) << "the other spelling of W_B is removed: " << text;
  EXPECT_DOUBLE_EQ(*t["geometry"]["baffle_length_mm"].value<double>(), 12.0);
  EXPECT_DOUBLE_EQ(*t["fields"]["interval_s"].value<double>(), 0.02) << "a missing table is created";
  EXPECT_EQ(*t["run"]["seed"].value<std::int64_t>(), 11);
  EXPECT_DOUBLE_EQ(*t["time"]["duration_s"].value<double>(), 0.7);
  EXPECT_THROW(EffectiveSceneText(base, "b.toml", {{"geometry.baffle_length_d.x", "1", "sw.toml:3"}}, 1, std::nullopt), InputError);
}

TEST(SweepPlan, BadValuesNameTheSweepFileLineAndTheSceneRule) {
  EXPECT_EQ(MessageOf("[vary]\n\"geometry.outlet_mm\" = [10,\n  -1]\n"),
            "sw.toml:5: vary.\"geometry.outlet_mm\" = -1: geometry.outlet_mm = -1 violates outlet_mm > 0");
  EXPECT_NE(MessageOf("[vary]\n\"geometry.outlet_mmm\" = [10]\n").find("sw.toml:4: vary.\"geometry.outlet_mmm\" = 10: unknown key "
                                                                     "'geometry.outlet_mmm'"),
            std::string::npos);
  EXPECT_NE(MessageOf("[vary]\n\"grains.diameter_mm\" = [true]\n").find("sw.toml:4: vary.\"grains.diameter_mm\" = true: "
                                                                      "grains.diameter_mm = true has the wrong type"),
            std::string::npos);
  EXPECT_NE(MessageOf("[[case]]\n\"contact.restitution\" = 1.5\n").find("sw.toml:4: case[1].\"contact.restitution\" = 1.5: "),
            std::string::npos);
  EXPECT_NE(MessageOf("[vary]\n\"run.seed\" = [1, 2]\n").find("set by the sweep"), std::string::npos);
  EXPECT_NE(MessageOf("[vary]\n\"time.step_s\" = [1e-3]\n").find("stable bound"), std::string::npos);
  EXPECT_NE(MessageOf("combine = \"zip\"\n[vary]\n\"contact.friction\" = [0.1, 0.2]\n\"geometry.outlet_mm\" = [10]\n").find("zip"),
            std::string::npos);
  EXPECT_NE(MessageOf("[vary]\n\"contact.friction\" = []\n").find("non-empty list"), std::string::npos);
  EXPECT_NE(MessageOf("seedz = [1]\n").find("sw.toml:3: unknown key 'sweep.seedz'"), std::string::npos);
  EXPECT_NE(MessageOf("seeds = [1, 1]\n").find("distinct"), std::string::npos);
  // Valid alone, invalid together: the combination names its keys.
  EXPECT_NE(MessageOf("[vary]\n\"geometry.fill_height_mm\" = [90]\n\"geometry.height_mm\" = [70]\n").find("case 0 (geometry.fill_height_mm = 90, geometry.height_mm = 70, seed = 7): geometry.height_mm = 70 violates"),
            std::string::npos);
}

CaseRow Row(int index, double q, double se, std::uint64_t seed, const std::string& status = "steady") {
  CaseRow r;
  r.index = index, r.seed = seed, r.status = status, r.q_grains_s = q, r.q_se_grains_s = se;
  r.q_g_s = q * 0.01, r.q_se_g_s = se * 0.01, r.q_se_dof = 20;
  return r;
}

TEST(SweepTables, MeanScatterSeRuleAndStudentT) {
  const SweepPlan plan = Parse("seeds = [1, 2, 3]\n[vary]\n\"geometry.baffle_length_d\" = [1, 2, 3]\n");
  ASSERT_EQ(plan.cases.size(), 9u);
  std::vector<CaseRow> rows = {
      Row(0, 100, 1, 1), Row(1, 110, 1, 2), Row(2, 120, 1, 3),                   // scatter dominates
      Row(3, 100, 30, 1), Row(4, 101, 30, 2), Row(5, 0, 0, 3, "clogged"),         // runs' σ dominate, one clogged
      Row(6, 200, 5, 1), Row(7, NAN, NAN, 2, "missing"), Row(8, NAN, NAN, 3, "failed")};  // single repeat
  for (CaseRow& r : rows) r.outlet_mm = 10;
  const std::vector<ConfigurationRow> t = SummariseConfigurations(plan, rows);
  ASSERT_EQ(t.size(), 3u);
  EXPECT_EQ(t[0].n_repeats, 3);
  EXPECT_EQ(t[0].n_used, 3);
  EXPECT_DOUBLE_EQ(t[0].q_grains_s, 110);
  EXPECT_DOUBLE_EQ(t[0].q_sd_grains_s, 10);
  EXPECT_NEAR(t[0].q_se_grains_s, 10 / std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(t[0].q_ci95_high_grains_s - 110, 4.302652729911275 * 10 / std::sqrt(3.0), 1e-9);  // t(0.975, 2)
  EXPECT_NEAR(t[0].q_g_s, 1.10, 1e-12);
  EXPECT_TRUE(t[0].flags.empty());

  EXPECT_EQ(t[1].n_used, 2);
  EXPECT_DOUBLE_EQ(t[1].q_grains_s, 100.5);
  EXPECT_NEAR(t[1].q_se_grains_s, std::sqrt(2 * 30.0 * 30.0) / 2, 1e-12) << "the runs' sigma exceed the scatter";
  EXPECT_NEAR(t[1].q_ci95_high_grains_s - 100.5, 12.706204736174698 * t[1].q_se_grains_s, 1e-9);  // t(0.975, 1)
  EXPECT_EQ(t[1].flags, (std::vector<std::string>{"clogged_seed_3", "se_from_runs"}));

  EXPECT_EQ(t[2].n_used, 1);
  EXPECT_DOUBLE_EQ(t[2].q_grains_s, 200);
  EXPECT_DOUBLE_EQ(t[2].q_se_grains_s, 5);
  EXPECT_TRUE(std::isnan(t[2].q_sd_grains_s));
  EXPECT_NEAR(t[2].q_ci95_high_grains_s - 200, 2.085963447265837 * 5, 1e-9);  // t(0.975, 20): the run's own dof
  EXPECT_EQ(t[2].flags, (std::vector<std::string>{"missing_seed_2", "failed_seed_3", "single_repeat"}));

  const CsvTable csv = SweepCampaignCsv(plan, t, Provenance{});
  EXPECT_EQ(csv.columns.front(), "geometry.baffle_length_d");
  EXPECT_EQ(csv.columns.back(), "flags");
  const auto sd = std::find(csv.columns.begin(), csv.columns.end(), "Q_sd_grains_per_s") - csv.columns.begin();
  EXPECT_EQ(csv.rows[2][sd], "") << "no scatter from one repeat: an empty cell";
  EXPECT_EQ(csv.rows[2].back(), "missing_seed_2;failed_seed_3;single_repeat");
}

// The lab's campaign table (hopper rate) and the sweep's (hopper sweep) have one header after the
// sweep's varied keys, and the same values give the same cells (but for a missing number: "nan"
// in the lab's, an empty cell in the sweep's).
TEST(SweepTables, LabAndSweepCampaignTablesShareTheirColumns) {
  const SweepPlan plan = Parse("seeds = [1, 2]\n[vary]\n\"geometry.baffle_length_d\" = [5]\n");
  ConfigurationRow sweep_row;
  sweep_row.outlet_mm = 10, sweep_row.baffle_mm = 10, sweep_row.width_mm = 30, sweep_row.diameter_mm = 2;
  sweep_row.n_repeats = 2, sweep_row.n_used = 2;
  sweep_row.q_grains_s = 250.5, sweep_row.q_se_grains_s = 3.25, sweep_row.q_sd_grains_s = 4.5;
  sweep_row.q_ci95_low_grains_s = 209.2, sweep_row.q_ci95_high_grains_s = 291.8;
  sweep_row.q_g_s = 8.125, sweep_row.q_se_g_s = 0.1;
  sweep_row.flags = {"few_repeats", "se_from_runs"};
  loadcell::ConfigurationSummary lab_row;
  lab_row.outlet_m = 0.010, lab_row.baffle_m = 0.010, lab_row.width_m = 0.030, lab_row.grain_diameter_m = 0.002;
  lab_row.n_repeats = 2, lab_row.n_used = 2;
  lab_row.q_grains_s = 250.5, lab_row.q_se_grains_s = 3.25, lab_row.q_sd_grains_s = 4.5;
  lab_row.q_ci95_low_grains_s = 209.2, lab_row.q_ci95_high_grains_s = 291.8;
  lab_row.q_kg_s = 8.125e-3, lab_row.q_se_kg_s = 0.1e-3;
  lab_row.flags = {"few_repeats", "se_from_runs"};

  const CsvTable sweep = SweepCampaignCsv(plan, {sweep_row}, Provenance{});
  const CsvTable lab = loadcell::CampaignCsv({lab_row}, Provenance{});
  ASSERT_EQ(sweep.columns.size(), lab.columns.size() + 1) << "the sweep's table has its one varied key first";
  EXPECT_EQ(sweep.columns.front(), "geometry.baffle_length_d");
  EXPECT_EQ(std::vector<std::string>(sweep.columns.begin() + 1, sweep.columns.end()), lab.columns);
  EXPECT_EQ(lab.columns, (std::vector<std::string>{"D_mm", "W_B_mm", "W_mm", "d_mm", "n_repeats", "n_used", "Q_grains_per_s",
                                                   "Q_se_grains_per_s", "Q_sd_grains_per_s", "Q_ci95_low_grains_per_s",
                                                   "Q_ci95_high_grains_per_s", "Q_g_per_s", "Q_se_g_per_s", "flags"}))
      << "the columns of docs/formats.md";
  ASSERT_EQ(sweep.rows.size(), 1u);
  ASSERT_EQ(lab.rows.size(), 1u);
  EXPECT_EQ(std::vector<std::string>(sweep.rows[0].begin() + 1, sweep.rows[0].end()), lab.rows[0]);
  EXPECT_EQ(lab.rows[0][6], "250.5");
  EXPECT_EQ(lab.rows[0].back(), "few_repeats;se_from_runs");
}

}  // namespace
}  // namespace hopper::sweep
