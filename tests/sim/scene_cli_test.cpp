// hopper sim on the command line: bad scenes (unknown key, wrong type, out-of-range value,
// missing file, broken TOML, dt above the stable bound) exit 2 with the location in the message
// and write nothing; an existing output is not overwritten without --force; a small grains
// scene runs and writes results with provenance.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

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
      {"range", "[contact]\nrestitution = 1.3\n", "bad.toml:2: contact.restitution = 1.3 violates 0 < restitution <= 1"},
      {"toml", "[geometry\noutlet_mm = 1\n", "bad.toml:1:"},
      {"dt", "[time]\nstep_s = 1e-4\n", "bad.toml:2: time.step_s = 0.0001 s exceeds the stable bound"},
  };
  for (const BadScene& c : cases) {
    SCOPED_TRACE(c.name);
    const std::string scene = dir / "bad.toml";
    Write(scene, c.text);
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

}  // namespace
}  // namespace hopper
