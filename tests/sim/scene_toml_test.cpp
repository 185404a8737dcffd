// The canonical scene text (sim::SceneToToml): parsed again it gives the same Scene bit for bit,
// for every shipped scene in data_samples/scenes/, for scenes that set every key to a value other
// than its default (every_key_scenes.hpp), for W_B written as baffle_length_d or width_mm, g*
// written as gravity_m_s2, and grains from a CSV file; writing it again gives the same text; and
// every key the parser asks for is in it, so a key added to the parser but not to the writer fails
// here (the sweep's case key hashes this text: tests/sweep/sweep_plan_test.cpp).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <vector>

#include <fmt/format.h>
#include <toml++/toml.h>

#include "core/config.hpp"
#include "every_key_scenes.hpp"
#include "sim/scene/scene.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

// The scene without what the text does not carry: its source, text and "file:line" locations.
Scene WithoutSource(Scene s) {
  s.path.clear();
  s.text.clear();
  s.time.step_where.clear();
  s.fill.grains_where.clear();
  return s;
}

// parse(serialise(s)) == s, table by table (so that a failure names the table), and the text of
// the parsed scene is the text again.
void ExpectRoundTrip(const Scene& s, const std::string& label) {
  const std::string text = SceneToToml(s);
  const Scene back = ParseScene(text, "canonical " + label);
  const Scene a = WithoutSource(s), b = WithoutSource(back);
  EXPECT_TRUE(a.geometry == b.geometry) << label << ": [geometry]\n" << text;
  EXPECT_TRUE(a.grains == b.grains) << label << ": [grains]\n" << text;
  EXPECT_TRUE(a.contact == b.contact) << label << ": [contact]\n" << text;
  EXPECT_TRUE(a.inclination_deg == b.inclination_deg && a.gravity_m_s2 == b.gravity_m_s2) << label << ": [gravity]\n" << text;
  EXPECT_TRUE(a.time == b.time) << label << ": [time]\n" << text;
  EXPECT_TRUE(a.fill == b.fill) << label << ": [fill]\n" << text;
  EXPECT_TRUE(a.reinject == b.reinject) << label << ": [reinject]\n" << text;
  EXPECT_TRUE(a.clog == b.clog) << label << ": [clogging]\n" << text;
  EXPECT_TRUE(a.fields == b.fields) << label << ": [fields]\n" << text;
  EXPECT_TRUE(a.order == b.order) << label << ": [order]\n" << text;
  EXPECT_TRUE(a.explicit_grains == b.explicit_grains && a.walls == b.walls) << label << ": [[grain]], [[wall]]\n" << text;
  EXPECT_TRUE(a == b) << label << ": the whole scene (name, kind, seed, threads, checkpoints, neighbour)\n" << text;
  EXPECT_EQ(SceneToToml(back), text) << label;
}

TEST(SceneToml, ShippedScenesRoundTrip) {
  int n = 0;
  for (const auto& entry : std::filesystem::directory_iterator(test::SourceDir() + "/data_samples/scenes")) {
    if (entry.path().extension() != ".toml") continue;
    ExpectRoundTrip(LoadScene(entry.path().string()), entry.path().filename().string());
    ++n;
  }
  EXPECT_GE(n, 5) << "data_samples/scenes/ holds the shipped scenes";
}

TEST(SceneToml, EveryKeyRoundTrips) {
  const Scene hopper = ParseScene(test::kEveryKeyHopperScene, "every_key.toml");
  ExpectRoundTrip(hopper, "every-key hopper");
  ASSERT_TRUE(hopper.fields.enabled);
  // 125.1 mm is 0.1251 m, whose nearest mm value m / 1e-3 is 125.09999999999998: the text is
  // the shortest that reads back, the one the user wrote.
  EXPECT_NE(SceneToToml(hopper).find("\nheight_mm = 125.1\n"), std::string::npos) << SceneToToml(hopper);
  ExpectRoundTrip(ParseScene(test::kEveryKeyGrainsScene, "every_key_grains.toml"), "every-key grains");
  // A default scene (as little as a scene may say).
  ExpectRoundTrip(ParseScene("[scene]\nkind = \"hopper\"\n", "minimal.toml"), "minimal hopper");
}

TEST(SceneToml, OtherSpellingsOfTheSameSceneRoundTrip) {
  // W_B as a multiple of d, W_B from W and D, g* given directly, an explicit time step. With
  // d = 1.9 mm, W_B = 5.3 d and 2.3 d are no double that a length in mm gives, nor is
  // W_B = (21 mm - 10 mm) / 2: each comes back in the spelling it was given in (the shortest exact one).
  for (const char* geometry : {"baffle_length_d = 5.3", "baffle_length_d = 2.3", "width_mm = 21.0", "width_mm = 30.7"}) {
    const std::string text = fmt::format("[scene]\nkind = \"hopper\"\n[grains]\ndiameter_mm = 1.9\n[geometry]\noutlet_mm = 10.0\n"
                                         "{}\nheight_mm = 100.0\nfill_height_mm = 60.0\n[gravity]\ngravity_m_s2 = 2.0\n"
                                         "[time]\nstep_s = 2e-6\n",
                                         geometry);
    const Scene s = ParseScene(text, "spelling.toml");
    ExpectRoundTrip(s, geometry);
    EXPECT_NE(SceneToToml(s).find(std::string("\n") + geometry + "\n"), std::string::npos) << SceneToToml(s);
  }
}

TEST(SceneToml, GrainsFromAFileBecomeGrainTables) {
  test::ScratchDir dir("scene_toml_test");
  const std::string csv = (dir.path() / "grains.csv").string();
  std::ofstream(csv) << "x_mm,y_mm,vy_m_s,diameter_mm\n0.0,0.0,-0.1,2.0\n2.05,0.1,0.0,1.9\n4.3,-0.2,0.2,2.1\n";
  const Scene s = ParseScene("[scene]\nkind = \"grains\"\ngrains_file = \"" + csv + "\"\n", "file.toml");
  ASSERT_EQ(s.explicit_grains.size(), 3u);
  ExpectRoundTrip(s, "grains file");
  EXPECT_EQ(SceneToToml(s).find("grains_file"), std::string::npos);
}

// Keys the parser asks for that the canonical text writes in one of several spellings.
const std::vector<std::set<std::string>>& Spellings() {
  static const std::vector<std::set<std::string>> groups = {
      {"geometry.baffle_length_mm", "geometry.baffle_length_d", "geometry.width_mm"},
      {"gravity.inclination_deg", "gravity.gravity_m_s2"},
  };
  return groups;
}
// Keys the parser asks for that the canonical text never writes: the grains of a grains_file are
// written as [[grain]] tables, and a key that is no longer a scene key is asked for only to be refused.
const std::set<std::string>& NeverWritten() {
  static const std::set<std::string> keys = {"scene.grains_file", "scene.grains_frame", "contact.plate_friction_velocity_m_s"};
  return keys;
}

TEST(SceneToml, EveryKeyTheParserAsksForIsWritten) {
  for (const char* scene : {test::kEveryKeyHopperScene, test::kEveryKeyGrainsScene}) {
    const std::string text = SceneToToml(ParseScene(scene, "every_key.toml"));
    const ConfigFile file = ConfigFile::FromString(text, "canonical.toml");
    ParseScene(file);
    const toml::table root = toml::parse(text);
    std::vector<std::string> asked = file.AskedKeys();
    ASSERT_GT(asked.size(), 30u);
    std::set<std::string> checked;
    for (const std::string& key : asked) {
      if (NeverWritten().count(key)) continue;
      bool in_group = false;
      for (const auto& group : Spellings())
        if (group.count(key)) {
          in_group = true;
          int written = 0;
          for (const std::string& k : group) written += root.at_path(k) ? 1 : 0;
          EXPECT_EQ(written, 1) << key << ": one of its spellings must be written\n" << text;
        }
      if (in_group) continue;
      EXPECT_TRUE(root.at_path(key)) << "the parser asks for " << key << " but SceneToToml does not write it\n" << text;
      checked.insert(key);
    }
    EXPECT_TRUE(checked.count("time.step_s") && checked.count("run.seed")) << text;
  }
}

}  // namespace
}  // namespace hopper::sim
