// The stability suite (ctest -L stability, docs/reliability.md): hard cases of the engine and the
// hopper scene, each ending with the right status and a bounded error, never a hang, a NaN or
// silent garbage. Each case is cut to the shortest run that shows its behaviour:
//   steel stiffness (E = 200 GPa) with the automatic step: the rebound restitution and momentum;
//   a 5 m/s impact on a settled pile: overlap bounded, no energy created, nothing escapes;
//   a 5 m/s grain at a baffle tip and into a corner: rebound ≤ the incoming energy, overlap bounded;
//   a dense crystal under 100 m/s²: it holds its lattice, overlap bounded by the Hertz estimate;
//   a polydisperse pile 1:3 draining: the run ends with a flow status, overlap bounded;
//   a clog, then broken by a re-injected grain landing on it: counted, not reported "clogged";
//   re-injection at the largest Q a box allows (W_B = 0: free fall): N conserved, no grain lost;
//   e = 1 in a closed box: the energy drift over 10⁷ steps bounded;
//   dt beyond the stable bound with --allow-unsafe-dt: detected within a few steps, exit 3.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>
#include <string>

#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "core/units.hpp"
#include "sim/material.hpp"
#include "sim/scene/filling.hpp"
#include "sim/scene/run.hpp"
#include "sim/scene/scene.hpp"
#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

void Write(const std::string& path, const std::string& text) {
  std::ofstream f(path);
  f << text;
}

// Steps one at a time, keeping the largest overlap (fraction of the smaller radius) and
// checking every coordinate for NaN.
struct Tracked {
  StepStatus status;
  double max_overlap_fraction = 0;
  bool finite = true;
};
Tracked StepTracked(Solver& solver, std::int64_t steps) {
  Tracked t;
  for (std::int64_t k = 0; k < steps; ++k) {
    t.status = solver.Step();
    if (!t.status.ok()) return t;
    t.max_overlap_fraction = std::max(t.max_overlap_fraction, solver.max_overlap_fraction());
    const Particles& p = solver.particles();
    for (std::size_t i = 0; i < p.size(); ++i) t.finite = t.finite && std::isfinite(p.x_m[i] + p.y_m[i] + p.vx_m_s[i] + p.vy_m_s[i]);
    if (!t.finite) return t;
  }
  return t;
}

// A solver over the explicit grains and walls of a grains scene.
Solver GrainsSolver(const Scene& scene) {
  World world;
  for (const ExplicitGrain& g : scene.explicit_grains)
    world.particles.Add(g.x_m, g.y_m, 0.5 * g.diameter_m, scene.grains.density_kg_m3, g.vx_m_s, g.vy_m_s, g.omega_rad_s);
  for (const WallSegment& w : scene.walls) world.walls.push_back({w.x0_m, w.y0_m, w.x1_m, w.y1_m});
  return Solver(std::move(world), MakeSolverOptions(scene, 1, false));
}

double PotentialEnergy_J(const Particles& p, double g_m_s2) {
  double e = 0;
  for (std::size_t i = 0; i < p.size(); ++i) e += p.mass_kg[i] * g_m_s2 * p.y_m[i];
  return e;
}

TEST(Stability, SteelStiffnessWithTheAutomaticStep) {
  // Two 2 mm steel beads (E = 200 GPa), frictionless, meeting at 1 m/s: the automatic step
  // (t_c / 50, about 0.1 µs) resolves the contact; the rebound has e = 0.9 and momentum is kept.
  const Scene scene = ParseScene(
      "[scene]\nkind = \"grains\"\n[grains]\nyoungs_modulus_Pa = 2e11\n[contact]\nrestitution = 0.9\nfriction = 0\n"
      "[gravity]\ngravity_m_s2 = 0\n[[grain]]\nx_mm = 0\ny_mm = 0\nvx_m_s = 0.5\n[[grain]]\nx_mm = 2.05\ny_mm = 0\nvx_m_s = -0.5\n",
      "steel.toml");
  const double t_c = scene.time.step_s * scene.time.auto_steps_per_contact;
  EXPECT_LT(scene.time.step_s, 2e-7);
  Solver solver = GrainsSolver(scene);
  // Approach (0.05 mm at 1 m/s) plus three contact times.
  const Tracked t = StepTracked(solver, std::llround((5e-5 + 3 * t_c) / scene.time.step_s));
  ASSERT_TRUE(t.status.ok()) << t.status.message;
  ASSERT_TRUE(t.finite);
  const Particles& p = solver.particles();
  const std::size_t a = solver.IndexOfId(0), b = solver.IndexOfId(1);
  EXPECT_NEAR((p.vx_m_s[b] - p.vx_m_s[a]) / 1.0, 0.9, 0.01) << "relative rebound speed / impact speed = e";
  EXPECT_NEAR(p.vx_m_s[a] + p.vx_m_s[b], 0.0, 1e-12);
  EXPECT_LT(t.max_overlap_fraction, 0.02);
}

// A small settled hopper pile (outlet closed, lid on): about 80 grains.
struct SettledPile {
  Scene scene;
  World world;
};
SettledPile Settled(double impact_speed_m_s, double youngs_modulus_Pa) {
  SettledPile s;
  s.scene = ParseScene(fmt::format("[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10\nbaffle_length_d = 2.5\nheight_mm = 100\n"
                                   "fill_height_mm = 40\n[grains]\nyoungs_modulus_Pa = {}\n[fill]\nsettle_max_s = 0.1\n"
                                   "[time]\nimpact_speed_m_s = {}\n",
                                   youngs_modulus_Pa, impact_speed_m_s),
                       "pile.toml");
  FillReport report;
  s.world = FillHopper(s.scene, MakeSolverOptions(s.scene, 1, false), &report);
  s.world.walls = HopperWalls(s.scene, /*outlet_closed=*/true, /*lid=*/true);
  return s;
}

// A grain dropped at 5 m/s onto the settled pile, 10 ms of impact and rebounds.
struct Impact {
  Tracked tracked;
  double energy_before_J = 0, energy_after_J = 0;
  bool inside = true;
};
Impact ImpactOnPile(double youngs_modulus_Pa) {
  SettledPile pile = Settled(5.0, youngs_modulus_Pa);  // the automatic step for 5 m/s impacts
  const Scene& scene = pile.scene;
  double top = 0;
  for (std::size_t i = 0; i < pile.world.particles.size(); ++i) top = std::max(top, pile.world.particles.y_m[i]);
  const double d = scene.grains.diameter_m;
  pile.world.particles.Add(0.5 * scene.geometry.width_m, top + 1.5 * d, 0.5 * d, scene.grains.density_kg_m3, 0.0, -5.0);
  const double g = scene.gravity_m_s2;
  Impact out;
  out.energy_before_J = pile.world.particles.KineticEnergy_J() + PotentialEnergy_J(pile.world.particles, g);
  Solver solver(std::move(pile.world), MakeSolverOptions(scene, 1, false));
  out.tracked = StepTracked(solver, std::llround(0.01 / scene.time.step_s));
  const Particles& p = solver.particles();
  out.energy_after_J = p.KineticEnergy_J() + PotentialEnergy_J(p, g);
  for (std::size_t i = 0; i < p.size(); ++i)
    out.inside = out.inside && p.x_m[i] > 0 && p.x_m[i] < scene.geometry.width_m && p.y_m[i] > scene.geometry.baffle_height_m;
  return out;
}

TEST(Stability, FiveMetresPerSecondImpactOnASettledPile) {
  // E = 1 GPa: the Hertz overlap of a 5 m/s grain–grain impact is (15 m* v² / (16 E* sqrt(R*)))^(2/5)
  // = 0.06 of the radius; the run stays below the engine's limit of 0.1, creates no energy and
  // loses no grain.
  const Impact stiff = ImpactOnPile(1e9);
  ASSERT_TRUE(stiff.tracked.status.ok()) << stiff.tracked.status.message;
  EXPECT_TRUE(stiff.tracked.finite);
  EXPECT_LE(stiff.energy_after_J, stiff.energy_before_J * (1 + 1e-3)) << "the impact created energy";
  EXPECT_GT(stiff.tracked.max_overlap_fraction, 0.03);
  EXPECT_LT(stiff.tracked.max_overlap_fraction, 0.1);
  EXPECT_TRUE(stiff.inside);
  // E = 0.1 GPa: the same estimate is 0.16 of the radius, beyond what the contact law is valid
  // for; the run must stop with the overlap status naming step and grain, not go on.
  const Impact soft = ImpactOnPile(1e8);
  EXPECT_EQ(soft.tracked.status.code, StepCode::kExcessiveOverlap) << soft.tracked.status.message;
  EXPECT_TRUE(soft.tracked.finite);
  EXPECT_NE(soft.tracked.status.message.find("too soft for this impact"), std::string::npos) << soft.tracked.status.message;
}

// One grain of 2 mm at 5 m/s against the scene's walls; returns the final speed / 5 m/s.
struct Hit {
  double speed_ratio = 0;
  double max_overlap_fraction = 0;
  double x_m = 0, y_m = 0;
};
Hit FastGrain(const std::string& walls, double x_mm, double y_mm, double vx, double vy) {
  const Scene scene = ParseScene(fmt::format("[scene]\nkind = \"grains\"\n[contact]\nrestitution = 0.9\nfriction = 0\n"
                                             "[gravity]\ngravity_m_s2 = 0\n[time]\nimpact_speed_m_s = 5\n"
                                             "[[grain]]\nx_mm = {}\ny_mm = {}\nvx_m_s = {}\nvy_m_s = {}\n{}",
                                             x_mm, y_mm, vx, vy, walls),
                                 "hit.toml");
  Solver solver = GrainsSolver(scene);
  const Tracked t = StepTracked(solver, std::llround(1e-3 / scene.time.step_s));  // 1 ms: one hit and away
  EXPECT_TRUE(t.status.ok()) << t.status.message;
  EXPECT_TRUE(t.finite);
  const Particles& p = solver.particles();
  return {std::hypot(p.vx_m_s[0], p.vy_m_s[0]) / std::hypot(vx, vy), t.max_overlap_fraction, p.x_m[0], p.y_m[0]};
}

TEST(Stability, FastGrainAtABaffleTipAndIntoACorner) {
  const std::string baffle = "[[wall]]\nfrom_mm = [-10, 0]\nto_mm = [10, 0]\n";
  // Straight down onto the tip (x = 10 mm): rebounds up with e = 0.9.
  const Hit tip = FastGrain(baffle, 10.0, 2.0, 0.0, -5.0);
  EXPECT_NEAR(tip.speed_ratio, 0.9, 0.01);
  EXPECT_GT(tip.y_m, 1e-3) << "the grain went through the tip";
  EXPECT_LT(tip.max_overlap_fraction, 0.1);
  // Glancing on the tip (centre 0.6 mm beyond it): deflected, never faster than it came.
  const Hit glance = FastGrain(baffle, 10.6, 2.0, 0.0, -5.0);
  EXPECT_LE(glance.speed_ratio, 1.0 + 1e-9);
  EXPECT_GE(glance.speed_ratio, 0.85);
  EXPECT_GT(glance.x_m, 10e-3) << "deflected outwards, away from the baffle";
  EXPECT_LT(glance.max_overlap_fraction, 0.1);
  // Into a right-angle corner along its diagonal: both walls at once, back out along the diagonal.
  const std::string corner = "[[wall]]\nfrom_mm = [0, 0]\nto_mm = [10, 0]\n[[wall]]\nfrom_mm = [0, 0]\nto_mm = [0, 10]\n";
  const Hit in = FastGrain(corner, 2.0, 2.0, -5.0 / std::sqrt(2.0), -5.0 / std::sqrt(2.0));
  EXPECT_NEAR(in.speed_ratio, 0.9, 0.02);
  EXPECT_GT(in.x_m, 1e-3);
  EXPECT_GT(in.y_m, 1e-3);
  EXPECT_NEAR(in.x_m, in.y_m, 1e-9) << "the corner is symmetric";
  EXPECT_LT(in.max_overlap_fraction, 0.1);
}

TEST(Stability, DenseCrystalUnderLoad) {
  // 10 rows of 10 touching grains (hexagonal, centre distance exactly d) in a box whose walls
  // touch them, under g* = 100 m/s², e = 0.5: the crystal holds; the largest overlap stays near
  // the static Hertz estimate of the bottom contacts (each carrying about 10 rows' weight).
  const double d_mm = 2.0;
  std::string grains;
  for (int row = 0; row < 10; ++row)
    for (int k = 0; k < 10; ++k)
      grains += fmt::format("[[grain]]\nx_mm = {}\ny_mm = {}\n", (row % 2 ? 2.0 : 1.0) + k * d_mm, 1.0 + row * d_mm * std::sqrt(3.0) / 2);
  const double width_mm = 10 * d_mm + 1.0;
  const Scene scene = ParseScene(fmt::format("[scene]\nkind = \"grains\"\n[contact]\nrestitution = 0.5\n[gravity]\ngravity_m_s2 = 100\n"
                                             "[[wall]]\nfrom_mm = [0, 0]\nto_mm = [{0}, 0]\n[[wall]]\nfrom_mm = [0, 0]\nto_mm = [0, 40]\n"
                                             "[[wall]]\nfrom_mm = [{0}, 0]\nto_mm = [{0}, 40]\n{1}",
                                             width_mm, grains),
                                 "crystal.toml");
  Solver solver = GrainsSolver(scene);
  const Tracked t = StepTracked(solver, std::llround(0.02 / scene.time.step_s));  // 20 ms: loaded and rung down
  ASSERT_TRUE(t.status.ok()) << t.status.message;
  ASSERT_TRUE(t.finite);
  const Particles& p = solver.particles();
  double worst_shift = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const std::size_t k = solver.IndexOfId(static_cast<std::uint32_t>(i));
    const ExplicitGrain& g0 = scene.explicit_grains[i];
    worst_shift = std::max(worst_shift, std::hypot(p.x_m[k] - g0.x_m, p.y_m[k] - g0.y_m));
  }
  EXPECT_LT(worst_shift, 0.1 * 2e-3) << "the crystal lost its lattice";
  // Static Hertz, grain on grain (E* = E / (2 (1 − ν²)), R* = r / 2): F = 10 m g* / (2 cos 30°)
  // per supporting contact, δ = (3 F / (4 E* sqrt(R*)))^(2/3); the overlap must be of that size.
  const double m = p.mass_kg[0], r = 1e-3;
  const double f = 10 * m * 100 / (2 * std::cos(kPi / 6));
  const double e_star = 1e9 / (2 * (1 - 0.09));
  const double delta = std::pow(3 * f / (4 * e_star * std::sqrt(r / 2)), 2.0 / 3.0);
  EXPECT_LT(t.max_overlap_fraction * r, 4 * delta);
  EXPECT_LT(solver.max_overlap_m(), 2 * delta) << "at rest, the loaded overlap is the static one";
  EXPECT_LT(solver.KineticEnergy_J(), 1e-3 * PotentialEnergy_J(p, 100)) << "not rung down";
}

TEST(Stability, PolydispersePileOneToThreeDrains) {
  // size_spread = 0.5: diameters 1 ... 3 mm; the automatic step follows the smallest grains.
  test::ScratchDir dir("stability_poly");
  Write(dir / "poly.toml",
        "[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10\nbaffle_length_d = 2.5\nheight_mm = 100\nfill_height_mm = 45\n"
        "[grains]\nyoungs_modulus_Pa = 1e8\nsize_spread = 0.5\n[fill]\nsettle_max_s = 0.1\n[time]\nduration_s = 0.2\n"
        "warmup_min_s = 0.05\nsample_interval_s = 0.005\n[run]\nseed = 3\n");
  const test::CommandResult r = test::RunHopper(fmt::format("-q sim {} --out {} --threads 1", dir / "poly.toml", dir / "out"));
  ASSERT_EQ(r.status, 0) << r.err;
  std::ifstream f(dir / "out/results.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  const std::string status = j["status"];
  EXPECT_TRUE(status == "steady" || status == "not_steady" || status == "too_short" || status == "clogged") << status;
  EXPECT_LT(j["max_overlap_d"].get<double>(), 0.02) << "overlap in mean diameters";
  EXPECT_GT(j["net_crossings"].get<double>(), 0) << "it drained";
}

TEST(Stability, ClogThenBrokenByAReinjectedGrain) {
  // Without gravity a grain A resting just above the outlet is a clog (grains above the outlet,
  // none passing for no_flow_s = 20 ms); grain B, moving down at 1 m/s as a re-injected grain
  // does, hits it at t ≈ 52 ms and pushes it through: the clog is broken, the counting must go
  // on (both grains pass, A is re-injected at the top) and the run must not end "clogged".
  const Scene scene = ParseScene(
      "[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10\nbaffle_length_mm = 5\nheight_mm = 100\nfill_height_mm = 60\n"
      "[gravity]\ngravity_m_s2 = 0\n[grains]\nyoungs_modulus_Pa = 1e8\n[contact]\nrestitution = 0.1\n[reinject]\nmode = \"periodic\"\n"
      "[clogging]\nno_flow_s = 0.02\nstop_on_clog = false\n",
      "arch.toml");
  World world;
  world.particles.Add(0.010, 0.026, 1e-3, scene.grains.density_kg_m3);              // A, at rest above the outlet
  world.particles.Add(0.010, 0.080, 1e-3, scene.grains.density_kg_m3, 0.0, -1.0);   // B, arriving
  world.walls = HopperWalls(scene, /*outlet_closed=*/false, /*lid=*/true);
  const SolverOptions o = MakeSolverOptions(scene, 1, false);
  Solver solver(std::move(world), o);
  FlowCounter counter(scene, o.time_step_s);
  Reinjector reinjector(scene, o.time_step_s);
  solver.AddObserver(&counter);
  solver.AddObserver(&reinjector);
  ASSERT_TRUE(solver.Run(std::llround(0.12 / o.time_step_s)).ok());
  EXPECT_EQ(counter.clogs_broken(), 1) << "the clog at t = 20 ms, broken at 52 ms";
  EXPECT_FALSE(counter.clogged());
  int net = 0;
  for (const Crossing& c : counter.crossings()) net += c.sign;
  EXPECT_EQ(net, 2) << "A and B passed after the clog";
  EXPECT_EQ(reinjector.reinjected(), 2) << "both went round once (below y = 0 at t ≈ 100 and 113 ms)";
}

TEST(Stability, ReinjectionAtTheLargestFlowABoxAllows) {
  // W_B = 0: the pile falls freely out of the whole width W = D; periodic re-entry at the top.
  test::ScratchDir dir("stability_free_fall");
  Write(dir / "free.toml",
        "[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10\nbaffle_length_mm = 0\nheight_mm = 100\nfill_height_mm = 60\n"
        "[grains]\nyoungs_modulus_Pa = 1e8\n[fill]\nmethod = \"lattice\"\nsettle_max_s = 0.1\n[reinject]\nmode = \"periodic\"\n"
        "[time]\nduration_s = 0.4\nwarmup_min_s = 0.1\nsample_interval_s = 0.005\n");
  const test::CommandResult r = test::RunHopper(fmt::format("-q sim {} --out {} --threads 1", dir / "free.toml", dir / "out"));
  ASSERT_EQ(r.status, 0) << r.err;
  std::ifstream f(dir / "out/results.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_NE(j["status"], "failed") << j["message"];
  const std::int64_t n = j["grains"];
  EXPECT_GE(j["reinjected"].get<std::int64_t>(), n) << "every grain went round at least once";
  EXPECT_GE(j["net_crossings"].get<std::int64_t>(), n);
}

TEST(Stability, ElasticGrainsInAClosedBoxKeepTheirEnergy) {
  // e = 1, frictionless, no gravity: 12 grains at 0.5 m/s in a closed 12 mm box. 10⁷ steps
  // (about 15 s of simulated time, ~10⁴ collisions); the drift of the kinetic energy bounded.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> angle(0, 2 * kPi);
  std::string grains;
  for (int k = 0; k < 12; ++k) {
    const double a = angle(rng);
    grains += fmt::format("[[grain]]\nx_mm = {}\ny_mm = {}\nvx_m_s = {}\nvy_m_s = {}\n", 2.0 + 3.0 * (k % 4), 2.0 + 3.0 * (k / 4),
                          0.5 * std::cos(a), 0.5 * std::sin(a));
  }
  const Scene scene = ParseScene(
      fmt::format("[scene]\nkind = \"grains\"\n[contact]\nrestitution = 1\nfriction = 0\n[gravity]\ngravity_m_s2 = 0\n"
                  "[[wall]]\nfrom_mm = [0, 0]\nto_mm = [12, 0]\n[[wall]]\nfrom_mm = [12, 0]\nto_mm = [12, 12]\n"
                  "[[wall]]\nfrom_mm = [12, 12]\nto_mm = [0, 12]\n[[wall]]\nfrom_mm = [0, 12]\nto_mm = [0, 0]\n{}",
                  grains),
      "box.toml");
  Solver solver = GrainsSolver(scene);
  const double e0 = solver.KineticEnergy_J();
  // During a contact part of the energy is elastic (in the overlap): the kinetic energy is
  // compared in free flight only, the first step after each 10⁶ at which no grain touches
  // another or a wall.
  const auto in_contact = [&] {
    for (int k : solver.ContactsPerGrain())
      if (k) return true;
    return false;
  };
  double drift = 0;
  for (int chunk = 1; chunk <= 10; ++chunk) {
    StepStatus status = solver.Steps(1000000);
    for (int extra = 0; status.ok() && in_contact() && extra < 100000; ++extra) status = solver.Steps(1);
    ASSERT_TRUE(status.ok()) << status.message;
    ASSERT_FALSE(in_contact()) << "no moment of free flight within 10⁵ steps";
    drift = solver.KineticEnergy_J() / e0 - 1;
    std::printf("closed box, e = 1: kinetic-energy drift %.3g after %d·10⁶ steps (free flight)\n", drift, chunk);
  }
  EXPECT_TRUE(std::isfinite(drift));
  EXPECT_LT(std::abs(drift), 1e-3) << "energy drift over 1e7 steps";
}

// A loaded crystal: 5 rows of 5 touching grains on a floor under g* = 100 m/s².
std::string LoadedCrystal(const std::string& time_lines) {
  std::string grains;
  for (int row = 0; row < 5; ++row)
    for (int k = 0; k < 5; ++k)
      grains += fmt::format("[[grain]]\nx_mm = {}\ny_mm = {}\n", (row % 2 ? 2.0 : 1.0) + 2.0 * k, 1.0 + row * std::sqrt(3.0));
  return fmt::format("[scene]\nkind = \"grains\"\n[contact]\nrestitution = 0.5\n[gravity]\ngravity_m_s2 = 100\n[time]\n{}"
                     "[[wall]]\nfrom_mm = [0, 0]\nto_mm = [11, 0]\n{}",
                     time_lines, grains);
}

TEST(Stability, TimeStepBeyondTheBoundIsDetectedWithinAFewSteps) {
  // The crystal settled with the automatic step, then continued with dt = k × the stable bound
  // (--allow-unsafe-dt): from k = 20 on (dt = t_c / 2) the loaded contacts are integrated
  // unstably; the run must stop within a few steps naming step and grain, never with a NaN.
  const Scene safe = ParseScene(LoadedCrystal("duration_s = 0.01\n"), "crystal.toml");
  Solver settle = GrainsSolver(safe);
  ASSERT_TRUE(settle.Steps(std::llround(0.01 / safe.time.step_s)).ok());
  for (const double k : {1.0, 20.0, 40.0}) {
    SCOPED_TRACE(k);
    SolverOptions o = MakeSolverOptions(safe, 1, true);
    o.time_step_s = k * safe.time.stable_bound_s;
    Solver solver(World{settle.particles(), settle.walls()}, o);
    const Tracked t = StepTracked(solver, 2000);
    EXPECT_TRUE(t.finite);
    if (k == 1.0) {
      EXPECT_TRUE(t.status.ok()) << "at the bound itself the run is stable: " << t.status.message;
      continue;
    }
    ASSERT_FALSE(t.status.ok()) << "not detected in 2000 steps";
    EXPECT_TRUE(t.status.code == StepCode::kExcessiveOverlap || t.status.code == StepCode::kNonFinite) << t.status.message;
    EXPECT_LT(t.status.step, 20) << t.status.message;
    std::printf("k = %g: %s\n", k, t.status.message.c_str());
  }
  // hopper sim: exit 3, results.json with status failed and the flag.
  test::ScratchDir dir("stability_unsafe_dt");
  Write(dir / "unsafe.toml", LoadedCrystal(fmt::format("step_s = {}\nduration_s = 0.05\n", 40 * safe.time.stable_bound_s)));
  const test::CommandResult r =
      test::RunHopper(fmt::format("sim {} --out {} --threads 1 --allow-unsafe-dt", dir / "unsafe.toml", dir / "out"));
  EXPECT_EQ(r.status, 3) << r.err;
  std::ifstream f(dir / "out/results.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["status"], "failed");
  EXPECT_EQ(j["allow_unsafe_dt"], true);
  EXPECT_NE(r.err.find("step "), std::string::npos) << r.err;
}

}  // namespace
}  // namespace hopper::sim
