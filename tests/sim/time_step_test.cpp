// The time-step rule for heavy damping (sim/material.hpp): the damped oscillator's stability
// limit 2 (sqrt(1 + ζ²) − ζ) of ω dt against a direct iteration of the engine's scheme (velocity
// Verlet with the damping force on the half-step velocity); a grain with e = 1e-6 dropped on a
// wall at the engine's bound comes to rest (at the undamped bound t_c/40 the same impact blows
// up); and `hopper sim` on a small hopper scene with restitution = 1e-6 and the automatic step
// finishes with a flow status instead of exit 3.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "sim/material.hpp"
#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

// Largest |x| over n steps of the solver's scheme on x'' = −ω² x − 2 ζ ω x' (ω = 1, step h),
// from x = 1 at rest: v += h/2 a; x += h v; a = −x − 2 ζ v (half-step velocity); v += h/2 a.
double MaxAmplitude(double zeta, double h, int n) {
  double x = 1.0, v = 0.0, a = -x, max_x = 0.0;
  for (int k = 0; k < n; ++k) {
    v += 0.5 * h * a;
    x += h * v;
    a = -x - 2.0 * zeta * v;
    v += 0.5 * h * a;
    max_x = std::max(max_x, std::fabs(x));
    if (!(max_x < 1e12)) break;
  }
  return max_x;
}

TEST(TimeStep, DampedStabilityLimitMatchesTheScheme) {
  for (double zeta : {0.0, 0.3, 3.0, 30.0, 456.0}) {
    const double h_c = DampedStabilityLimit(zeta);
    EXPECT_LT(MaxAmplitude(zeta, 0.99 * h_c, 20000), 10.0) << "zeta " << zeta;
    EXPECT_GT(MaxAmplitude(zeta, 1.01 * h_c, 20000), 1e6) << "zeta " << zeta;
  }
  EXPECT_NEAR(DampedStabilityLimit(0.0), 2.0, 1e-15);
  EXPECT_NEAR(DampedStabilityLimit(456.0) * 456.0, 1.0, 1e-5);  // ≈ 1/ζ for heavy damping
}

TEST(TimeStep, LightDampingKeepsTheContactTimeRule) {
  // e ≥ 0.1: t_c/40 decides, unchanged by the damping limit.
  const double r = 1e-3, m = 3.27e-5, v = 1.0;
  for (double e : {1.0, 0.9, 0.5, 0.1}) {
    const HertzMindlinParams p = FromMaterial(1e9, 0.3, e, 0.5);
    EXPECT_EQ(StableTimeStep_s(p, &p, r, m, v, true), HertzContactTime_s(p, r / 2, m / 2, v) / kStepsPerContact) << e;
  }
  // e = 1e-6: ζ_n ≈ 456; the bound is far below t_c/40.
  const HertzMindlinParams p = FromMaterial(1e9, 0.3, 1e-6, 0.5);
  EXPECT_LT(StableTimeStep_s(p, &p, r, m, v, true), 0.01 * HertzContactTime_s(p, r / 2, m / 2, v) / kStepsPerContact);
  EXPECT_LT(StableTimeStep_s(p, &p, r, m, v, true), StableTimeStep_s(p, &p, r, m, v, false));  // tangential mode
}

struct DropResult {
  StepStatus status;
  double v_after_m_s = 0.0;
};

// Grain of radius 1 mm dropped obliquely on a wall at 1 m/s with e = 1e-6 under gravity, at
// dt = fraction of the engine's bound (or of the undamped bound t_c/40 when undamped_rule), for
// 10 ms: it lands and rests on the wall with the static overlap of its weight.
DropResult Drop(double fraction, bool undamped_rule) {
  World w;
  const double r = 1e-3;
  w.particles.Add(0.0, r + 1e-5, r, 7800.0, 0.5, -1.0);
  w.walls.push_back({-0.05, 0.0, 0.05, 0.0});
  SolverOptions o;
  o.restitution = o.wall_restitution = 1e-6;
  o.grain_material = o.wall_material = {1e9, 0.3};
  o.domain = {-0.1, 0.1, -0.1, 0.1};
  o.gravity_y_m_s2 = -9.8;
  o.allow_large_time_step = true;
  const Solver probe(World(w), o);
  const HertzMindlinParams gw = FromMaterials(o.grain_material, o.wall_material, 1e-6, o.wall_friction);
  const double bound = undamped_rule ? HertzContactTime_s(gw, r, w.particles.mass_kg[0], 1.0) / kStepsPerContact
                                     : probe.stable_time_step_s();
  o.time_step_s = fraction * bound;
  Solver s(std::move(w), o);
  DropResult out;
  out.status = s.Run(static_cast<std::int64_t>(1e-2 / o.time_step_s));
  out.v_after_m_s = std::fabs(s.particles().vy_m_s[0]);
  return out;
}

TEST(TimeStep, HeavilyDampedImpactIsStableAtTheBound) {
  const DropResult ok = Drop(0.8, false);
  EXPECT_TRUE(ok.status.ok()) << ok.status.message;
  EXPECT_LT(ok.v_after_m_s, 1e-3);  // no rebound: at rest on the wall (it may roll along it)
  const DropResult bad = Drop(1.0, true);
  EXPECT_FALSE(bad.status.ok()) << "the undamped rule t_c/40 was expected to fail at e = 1e-6";
}

TEST(TimeStep, HopperSceneWithRestitutionOneInAMillionRunsWithTheAutomaticStep) {
  test::ScratchDir dir("time_step_e1e-6");
  const std::string scene = dir / "damped.toml";
  {
    std::ofstream f(scene);
    f << "[scene]\nname = \"damped\"\nkind = \"hopper\"\n"
         "[geometry]\noutlet_mm = 10.0\nbaffle_length_d = 3.0\nheight_mm = 40.0\nbaffle_height_mm = 10.0\n"
         "fill_height_mm = 16.0\n"
         "[grains]\ndiameter_mm = 2.0\ndensity_kg_m3 = 7800.0\nyoungs_modulus_Pa = 1.0e7\n"
         "[contact]\nrestitution = 1e-6\n"
         "[time]\nstep_s = \"auto\"\nduration_s = 0.01\nwarmup_min_s = 0.0\nsample_interval_s = 0.001\n"
         "[fill]\nmethod = \"lattice\"\nsettle_max_s = 0.01\n[run]\nseed = 3\n";
  }
  const std::string out = dir / "run";
  const test::CommandResult r = test::RunHopper("--quiet sim " + scene + " --out " + out + " --threads 1");
  ASSERT_EQ(r.status, 0) << r.err;
  std::ifstream f(out + "/results.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  const std::string status = j["status"];
  EXPECT_TRUE(status == "steady" || status == "not_steady" || status == "too_short" || status == "clogged" ||
              status == "no_flow")
      << status;
  EXPECT_LT(j["max_overlap_d"].get<double>(), 0.05);
}

}  // namespace
}  // namespace hopper::sim
