// Scene parsing: SI conversion, the W = D + 2 W_B forms, the time-step rule against the
// closed-form Hertz contact time, the preset files, grains from CSV, and error messages that
// name file, line, key, value and rule.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "core/error.hpp"
#include "core/units.hpp"
#include "sim/material.hpp"
#include "sim/scene/filling.hpp"
#include "sim/scene/scene.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

std::string ErrorOf(const std::string& text) {
  try {
    ParseScene(test::WithHopperKind(text), "s.toml");
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(SceneParse, DefaultsAreTableIInSi) {
  const Scene s = ParseScene(test::WithHopperKind(""), "empty.toml");
  EXPECT_EQ(s.kind, SceneKind::kHopper);
  EXPECT_DOUBLE_EQ(s.grains.diameter_m, 0.002);
  EXPECT_DOUBLE_EQ(s.grains.density_kg_m3, 7800.0);
  EXPECT_DOUBLE_EQ(s.grains.youngs_modulus_Pa, 1e9);
  EXPECT_DOUBLE_EQ(s.geometry.outlet_m, 0.018);
  EXPECT_NEAR(s.geometry.baffle_length_m, 0.030, 1e-15);  // 15 d
  EXPECT_NEAR(s.geometry.width_m, 0.078, 1e-15);
  // g* = 9.8 sin 15° = 2.536 m/s² (docs/scene.md, core/units.hpp).
  EXPECT_NEAR(s.gravity_m_s2, 2.5364, 1e-4);
  EXPECT_DOUBLE_EQ(s.contact.plate_friction, 0.0);
}

TEST(SceneParse, WidthFormsAreConsistent) {
  const Scene a = ParseScene(test::WithHopperKind("[geometry]\noutlet_mm = 10\nwidth_mm = 50\n"), "a.toml");
  EXPECT_NEAR(a.geometry.baffle_length_m, 0.020, 1e-15);
  const Scene b = ParseScene(test::WithHopperKind("[geometry]\nbaffle_length_mm = 12\nwidth_mm = 40\n"), "b.toml");
  EXPECT_NEAR(b.geometry.outlet_m, 0.016, 1e-15);
  const Scene c = ParseScene(test::WithHopperKind("[geometry]\noutlet_mm = 6\nbaffle_length_d = 4\n"), "c.toml");
  EXPECT_NEAR(c.geometry.width_m, 0.006 + 2 * 0.008, 1e-15);
  EXPECT_NE(ErrorOf("[geometry]\noutlet_mm = 6\nbaffle_length_mm = 4\nwidth_mm = 20\n").find("give two of"), std::string::npos);
}

TEST(SceneParse, AutoTimeStepIsHertzContactTimeOverFifty) {
  const Scene s = ParseScene(test::WithHopperKind("[time]\nstep_s = \"auto\"\n"), "auto.toml");
  // Closed form (Johnson 1985 §11.4) for two 2 mm steel beads at 1 m/s, independent of the engine:
  // δ_max = (15 m* v² / (16 E* sqrt(R*)))^{2/5}, t_c = 2.9432 δ_max / v.
  const double m = SphereMass_kg(0.002, 7800.0), m_star = m / 2, r_star = 0.0005;
  const double e_star = 1e9 / (2 * (1 - 0.09));
  const double delta = std::pow(15 * m_star / (16 * e_star * std::sqrt(r_star)), 0.4);
  const double t_c = 2.9432 * delta / 1.0;
  EXPECT_NEAR(s.time.step_s, t_c / 50, 1e-3 * t_c / 50);
  EXPECT_NEAR(s.time.stable_bound_s, t_c / 40, 1e-3 * t_c / 40);
  // The source study's 1e-6 s is within 3 % of this rule.
  EXPECT_NEAR(s.time.step_s, 1e-6, 0.03e-6);
}

TEST(SceneParse, PresetsLoadAndFit) {
  for (const char* name : {"paper", "quick", "clog", "dt_study", "fields"}) {
    SCOPED_TRACE(name);
    const Scene s = LoadScene(test::SourceDir() + "/data_samples/scenes/" + name + ".toml");
    EXPECT_EQ(s.kind, SceneKind::kHopper);
    EXPECT_LE(s.time.step_s, s.time.stable_bound_s);
    const std::vector<LatticeSite> sites = LatticeFill(s);
    EXPECT_EQ(static_cast<std::int64_t>(sites.size()), HopperGrainCount(s));
  }
  const Scene paper = LoadScene(test::SourceDir() + "/data_samples/scenes/paper.toml");
  EXPECT_DOUBLE_EQ(paper.time.step_s, 1e-6);
  EXPECT_NEAR(paper.geometry.width_m, 0.078, 1e-15);
  EXPECT_NEAR(paper.geometry.height_m, 0.450, 1e-15);
}

TEST(SceneParse, ErrorsNameFileLineKeyValueAndRule) {
  EXPECT_EQ(ErrorOf("[contact]\nrestitution = 1.3\n"), "s.toml:2: contact.restitution = 1.3 violates 1e-6 <= restitution <= 1");
  // Found by fuzzing (fuzz/regressions/scene): e = 2.5e-18 made the Hertz damping solver abort the
  // process (GSL "endpoints do not straddle y=0"); it is refused at the key, 1e-6 itself runs.
  const std::string tiny = ErrorOf("[contact]\nrestitution = 2.5e-18\n");
  EXPECT_EQ(tiny.rfind("s.toml:2: contact.restitution = 2.5", 0), 0u) << tiny;
  EXPECT_NE(tiny.find("e-18 violates 1e-6 <= restitution <= 1"), std::string::npos) << tiny;
  EXPECT_EQ(ErrorOf("[contact]\nrestitution = 1e-6\n"), "(no error)");
  const std::string unknown = ErrorOf("[geometry]\noutlet_mm = 18\noutlet_mmm = 18\n");
  EXPECT_NE(unknown.find("s.toml:3"), std::string::npos) << unknown;
  EXPECT_NE(unknown.find("geometry.outlet_mmm"), std::string::npos) << unknown;
  const std::string type = ErrorOf("[grains]\ndiameter_mm = \"two\"\n");
  EXPECT_NE(type.find("s.toml:2: grains.diameter_mm = \"two\" has the wrong type"), std::string::npos) << type;
  const std::string word = ErrorOf("[time]\nstep_s = \"fast\"\n");
  EXPECT_NE(word.find("time.step_s"), std::string::npos) << word;
  const std::string kind = ErrorOf("[scene]\nkind = \"silo\"\n");
  EXPECT_NE(kind.find("hopper, grains"), std::string::npos) << kind;
  const std::string high = ErrorOf("[geometry]\nfill_height_mm = 460\n");
  EXPECT_NE(high.find("height_mm > fill_height_mm + 2 d"), std::string::npos) << high;
  EXPECT_NE(ErrorOf("[geometry\n").find("invalid TOML"), std::string::npos);
}

TEST(SceneParse, PlateSpringPeriodReachesTheEngineAndTheOldKeyIsAnError) {
  const Scene s = ParseScene(test::WithHopperKind("[contact]\nplate_friction = 0.3\nplate_spring_period_steps = 80\n"), "p.toml");
  EXPECT_DOUBLE_EQ(s.contact.plate_spring_period_steps, 80.0);
  const SolverOptions o = MakeSolverOptions(s, 1, false);
  EXPECT_TRUE(o.plate.enabled);
  EXPECT_DOUBLE_EQ(o.plate.mu_p, 0.3);
  EXPECT_DOUBLE_EQ(o.plate.spring_period_steps, 80.0);
  // Default: the engine's own default period.
  EXPECT_DOUBLE_EQ(ParseScene(test::WithHopperKind("[contact]\nplate_friction = 0.3\n"), "d.toml").contact.plate_spring_period_steps,
                   PlateFriction{}.spring_period_steps);
  EXPECT_EQ(ErrorOf("[contact]\nplate_spring_period_steps = 5\n"),
            "s.toml:2: contact.plate_spring_period_steps = 5 violates 10 <= plate_spring_period_steps <= 1e6 (below 10 "
            "steps per period the anchor spring is unstable)");
  const std::string old_key = ErrorOf("[contact]\nplate_friction = 0.3\nplate_friction_velocity_m_s = 0.001\n");
  EXPECT_NE(old_key.find("s.toml:3: contact.plate_friction_velocity_m_s = 0.001"), std::string::npos) << old_key;
  EXPECT_NE(old_key.find("set contact.plate_spring_period_steps"), std::string::npos) << old_key;
}

TEST(SceneParse, GrainsSceneFromInlineTablesAndCsv) {
  test::ScratchDir dir("scene_parse_csv");
  {
    std::ofstream f(dir / "g.csv");
    f << "# three grains\nx_mm,y_mm,vx_m_s,diameter_mm\n0,0,1.5,2\n3,0,0,2\n6, 1 ,0,1.5\n";
  }
  {
    std::ofstream f(dir / "s.toml");
    f << "[scene]\nkind = \"grains\"\ngrains_file = \"g.csv\"\n[[grain]]\nx_mm = 10\ny_mm = 5\nvy_m_s = -1\n"
         "[[wall]]\nfrom_mm = [0, -5]\nto_mm = [20, -5]\n";
  }
  const Scene s = LoadScene(dir / "s.toml");
  ASSERT_EQ(s.explicit_grains.size(), 4u);
  EXPECT_DOUBLE_EQ(s.explicit_grains[0].x_m, 0.010);  // inline first
  EXPECT_DOUBLE_EQ(s.explicit_grains[0].vy_m_s, -1.0);
  EXPECT_DOUBLE_EQ(s.explicit_grains[1].vx_m_s, 1.5);
  EXPECT_DOUBLE_EQ(s.explicit_grains[3].diameter_m, 0.0015);
  EXPECT_DOUBLE_EQ(s.explicit_grains[3].y_m, 0.001);
  ASSERT_EQ(s.walls.size(), 1u);
  EXPECT_DOUBLE_EQ(s.walls[0].y0_m, -0.005);

  {
    std::ofstream f(dir / "bad.csv");
    f << "x_mm,y_mm\n0,0\n1,abc\n";
  }
  try {
    ParseScene(test::WithHopperKind("[scene]\nkind = \"grains\"\ngrains_file = \"" + (dir / "bad.csv") + "\"\n"), "t.toml");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.csv:3: column \"y_mm\": \"abc\" is not a finite number"), std::string::npos)
        << e.what();
  }
  EXPECT_NE(ErrorOf("[scene]\nkind = \"grains\"\n").find("at least one [[grain]]"), std::string::npos);
}

}  // namespace
}  // namespace hopper::sim
