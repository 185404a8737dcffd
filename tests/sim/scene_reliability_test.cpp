// Bad or unusual input to the scene layer and `hopper sim`, refused before the work starts
// (docs/reliability.md): a scene without kind, a pile that does not fit (how many fit, which
// height is needed, at the key that sets N), non-finite or out-of-range numeric options, a run
// too large for the memory, pile_surface re-injection with W_B = 0, --allow-unsafe-dt recorded,
// the filling without gravity.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <regex>
#include <string>

#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/units.hpp"
#include "sim/scene/filling.hpp"
#include "sim/scene/run.hpp"
#include "sim/scene/scene.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

void Write(const std::string& path, const std::string& text) {
  std::ofstream f(path);
  f << text;
}

std::string ErrorOf(const std::string& text, const std::string& name = "s.toml") {
  try {
    ParseScene(text, name);
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

// quick.toml's geometry (W = 30 mm, H = 100 mm) with `extra` lines in [fill].
std::string SmallHopper(const std::string& fill_lines, const std::string& more = "") {
  return "[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10\nbaffle_length_d = 5\nheight_mm = 100\nfill_height_mm = 60\n"
         "[grains]\nyoungs_modulus_Pa = 1e8\n[fill]\n" +
         fill_lines + more;
}

TEST(SceneReliability, SceneWithoutKindIsRefused) {
  EXPECT_NE(ErrorOf("").find("s.toml:1: the scene file is empty"), std::string::npos) << ErrorOf("");
  EXPECT_NE(ErrorOf(" \n\n").find("the scene file is empty"), std::string::npos);
  // A [scene] table without kind: the line of the table.
  const std::string named = ErrorOf("# a comment\n[scene]\nname = \"x\"\n[geometry]\noutlet_mm = 10\n");
  EXPECT_NE(named.find("s.toml:2: missing required key scene.kind (\"hopper\" or \"grains\")"), std::string::npos) << named;
  const std::string bare = ErrorOf("[geometry]\noutlet_mm = 10\n");
  EXPECT_NE(bare.find("s.toml: missing required key scene.kind"), std::string::npos) << bare;
  EXPECT_EQ(ErrorOf("[scene]\nkind = \"hopper\"\n"), "(no error)");
  // hopper sim: exit 2 before anything is written (it used to start the paper-sized default run).
  test::ScratchDir dir("scene_reliability_kind");
  Write(dir / "empty.toml", "");
  const test::CommandResult r = test::RunHopper("sim " + (dir / "empty.toml") + " --out " + (dir / "out"));
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("empty.toml:1: the scene file is empty"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "out"));
}

// The number the message says fit is checked against the filling itself: that many grains
// fill, one more does not; the height named is enough for all N.
std::int64_t FitNamedIn(const std::string& message) {
  std::smatch m;
  EXPECT_TRUE(std::regex_search(message, m, std::regex("holds about ([0-9]+) of them"))) << message;
  return m.empty() ? -1 : std::stoll(m[1]);
}
double HeightNamedIn(const std::string& message) {
  std::smatch m;
  EXPECT_TRUE(std::regex_search(message, m, std::regex("need geometry.height_mm >= ([0-9.]+)"))) << message;
  return m.empty() ? -1 : std::stod(m[1]);
}

TEST(SceneReliability, LatticeThatDoesNotFitSaysHowManyFitAndTheHeightNeeded) {
  const Scene scene = ParseScene(SmallHopper("method = \"lattice\"\ngrains = 2000\n"), "s.toml");
  std::string message;
  try {
    LatticeFill(scene);
  } catch (const InputError& e) {
    message = e.what();
  }
  EXPECT_NE(message.find("s.toml:12: fill.grains = 2000: 2000 grains do not fit"), std::string::npos) << message;
  const std::int64_t fit = FitNamedIn(message);
  EXPECT_EQ(LatticeFill(ParseScene(SmallHopper(fmt::format("method = \"lattice\"\ngrains = {}\n", fit)), "s.toml")).size(),
            static_cast<std::size_t>(fit));
  EXPECT_THROW(LatticeFill(ParseScene(SmallHopper(fmt::format("method = \"lattice\"\ngrains = {}\n", fit + 1)), "s.toml")),
               InputError);
  // The height named holds all 2000 (the height rounded up to the 0.1 mm printed).
  const double height_mm = HeightNamedIn(message) + 0.1;
  const std::string raised = fmt::format(
      "[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10\nbaffle_length_d = 5\nheight_mm = {}\nfill_height_mm = 60\n"
      "[grains]\nyoungs_modulus_Pa = 1e8\n[fill]\nmethod = \"lattice\"\ngrains = 2000\n",
      height_mm);
  EXPECT_EQ(LatticeFill(ParseScene(raised, "s.toml")).size(), 2000u);
}

TEST(SceneReliability, DepositThatDoesNotFitNamesTheFillHeight) {
  // N from the fill height: 0.82 of a 30 mm x 275 mm box, in a box of 100 mm (a too-low height_mm).
  const std::string text =
      "[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10\nbaffle_length_d = 5\nheight_mm = 1000\nfill_height_mm = 300\n";
  Scene scene = ParseScene(text, "s.toml");
  scene.geometry.height_m = 0.1;  // as if height_mm = 100 (the parser refuses H < H_p itself)
  std::string message;
  try {
    DepositFill(scene);
  } catch (const InputError& e) {
    message = e.what();
  }
  EXPECT_NE(message.find("s.toml:7: geometry.fill_height_mm = 300: "), std::string::npos) << message;
  EXPECT_NE(message.find("lower geometry.fill_height_mm"), std::string::npos) << message;
  const std::int64_t fit = FitNamedIn(message);
  scene.fill.grains = fit;  // the same seed drops the same first grains: exactly these fit
  EXPECT_EQ(DepositFill(scene).size(), static_cast<std::size_t>(fit));
  // The height named (extrapolated from the pile so far) is within 10 % of what N needs.
  scene.fill.grains = 0;
  scene.geometry.height_m = MmToM(1.1 * HeightNamedIn(message));
  EXPECT_EQ(DepositFill(scene).size(), static_cast<std::size_t>(HopperGrainCount(scene)));
}

TEST(SceneReliability, NumericOptionsAreFiniteInRangeAndPrintedShort) {
  test::ScratchDir dir("scene_reliability_options");
  Write(dir / "s.toml", SmallHopper("method = \"lattice\"\n"));
  struct Case {
    const char* option;
    const char* value;
    const char* expected;
  };
  const Case cases[] = {
      {"--duration-s", "nan", "--duration-s: nan is not a finite number (expected 0 < value <= 10000 s)"},
      {"--duration-s", "1e5", "--duration-s: 1e5 is out of range (expected 0 < value <= 10000 s)"},
      {"--checkpoint-interval-s", "-1", "--checkpoint-interval-s: -1 is out of range (expected 0 <= value <= 3.2e+07 s)"},
      {"--stop-after-s", "inf", "--stop-after-s: inf is not a finite number"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(fmt::format("{} {}", c.option, c.value));
    const test::CommandResult r =
        test::RunHopper(fmt::format("sim {} --out {} {} {}", dir / "s.toml", dir / "out", c.option, c.value));
    EXPECT_EQ(r.status, 2) << r.err;
    EXPECT_NE(r.err.find(c.expected), std::string::npos) << r.err;
    EXPECT_LT(r.err.size(), 200u) << "a range is printed with a sane precision: " << r.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "out"));
  }
}

TEST(SceneReliability, RunTooLargeForTheMemoryIsRefusedWithTheEstimate) {
  // 1e8 grains (the most fill.grains allows) in a box that holds them: 10 m x 16 m.
  const std::string text = "[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10\nwidth_mm = 10000\nheight_mm = 16000\n"
                           "fill_height_mm = 15000\n[fill]\ngrains = 100000000\n";
  const Scene scene = ParseScene(text, "big.toml");
  const double need = EstimateRunMemoryBytes(scene, scene.time.duration_s);
  EXPECT_GT(need, 1e8 * kRunBytesPerGrain);
  // The estimate grows with N: half the grains, about half the memory.
  Scene half = scene;
  half.fill.grains = 50000000;
  EXPECT_NEAR(EstimateRunMemoryBytes(half, scene.time.duration_s) / need, 0.5, 0.01);
  const double have = AvailableMemoryBytes();
  ASSERT_GT(have, 0) << "MemAvailable not found";
  if (have > need) GTEST_SKIP() << "this machine has " << have / 1e9 << " GB available, more than the " << need / 1e9 << " GB";
  test::ScratchDir dir("scene_reliability_memory");
  Write(dir / "big.toml", text);
  const test::CommandResult r = test::RunHopper("sim " + (dir / "big.toml") + " --out " + (dir / "out"));
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("big.toml:9: fill.grains = 100000000: the run needs about"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("GB are available"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("bad_alloc"), std::string::npos) << r.err;
}

TEST(SceneReliability, PileSurfaceReinjectionNeedsBaffles) {
  const std::string base = "[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10\nbaffle_length_mm = 0\nheight_mm = 100\n"
                           "fill_height_mm = 60\n[reinject]\nmode = ";
  const std::string message = ErrorOf(base + "\"pile_surface\"\n");
  EXPECT_NE(message.find("s.toml:9: reinject.mode = \"pile_surface\" with a baffle length of 0 (s.toml:5: "
                         "geometry.baffle_length_mm = 0)"),
            std::string::npos)
      << message;
  EXPECT_NE(message.find("use reinject.mode = \"periodic\""), std::string::npos);
  // W = D given as widths: the same rule, naming width_mm.
  EXPECT_NE(ErrorOf("[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10\nwidth_mm = 10\n[reinject]\nmode = \"pile_surface\"\n")
                .find("s.toml:5: geometry.width_mm = 10"),
            std::string::npos);
  // Periodic re-entry at the top of the box (the free-fall limit of W_B = 0) is accepted; its
  // run is in the stability suite.
  EXPECT_DOUBLE_EQ(ParseScene(base + "\"periodic\"\n", "s.toml").geometry.width_m, 0.010);
}

TEST(SceneReliability, AllowUnsafeDtIsRecordedInTheResults) {
  test::ScratchDir dir("scene_reliability_unsafe");
  // Two grains meeting at 1 m/s, dt twice the stable bound (still resolved: 20 steps a contact).
  const double bound = ParseScene("[scene]\nkind = \"grains\"\n[[grain]]\nx_mm = 0\ny_mm = 0\n", "b.toml").time.stable_bound_s;
  Write(dir / "g.toml",
        fmt::format("[scene]\nkind = \"grains\"\n[gravity]\ngravity_m_s2 = 0\n[time]\nstep_s = {}\nduration_s = 1e-3\n"
                    "[[grain]]\nx_mm = 0\ny_mm = 0\nvx_m_s = 0.5\n[[grain]]\nx_mm = 2.1\ny_mm = 0\nvx_m_s = -0.5\n",
                    2 * bound));
  for (const bool allow : {true, false}) {
    SCOPED_TRACE(allow);
    const std::string out = dir / (allow ? "allowed" : "refused");
    const test::CommandResult r =
        test::RunHopper(fmt::format("sim {} --out {} --threads 1{}", dir / "g.toml", out, allow ? " --allow-unsafe-dt" : ""));
    if (!allow) {
      EXPECT_EQ(r.status, 2) << r.err;
      continue;
    }
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.out.find("(--allow-unsafe-dt: above the stable bound"), std::string::npos) << r.out;
    std::ifstream f(out + "/results.json");
    const nlohmann::json j = nlohmann::json::parse(f);
    EXPECT_EQ(j["allow_unsafe_dt"], true);
    EXPECT_EQ(j["dt_above_stable_bound"], true);
    EXPECT_NEAR(j["dt_stable_bound_s"].get<double>(), bound, 1e-12 * bound);
    const H5File h5 = H5File::OpenRead(out + "/results.h5");
    EXPECT_EQ(H5ReadInts(h5.id(), "/results/allow_unsafe_dt"), std::vector<std::int64_t>{1});
    EXPECT_EQ(H5ReadInts(h5.id(), "/results/dt_above_stable_bound"), std::vector<std::int64_t>{1});
  }
  // A safe dt with the flag: recorded too, and not above the bound.
  Write(dir / "safe.toml", "[scene]\nkind = \"grains\"\n[time]\nduration_s = 1e-4\n[[grain]]\nx_mm = 0\ny_mm = 0\n");
  ASSERT_EQ(test::RunHopper(fmt::format("sim {} --out {} --allow-unsafe-dt -q", dir / "safe.toml", dir / "safe")).status, 0);
  std::ifstream f(dir / "safe/results.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["allow_unsafe_dt"], true);
  EXPECT_EQ(j["dt_above_stable_bound"], false);
}

// No grain ever passes (an outlet barely wider than a grain, or a horizontal hopper) is
// reported as no_flow with its reason by `hopper sim`, never as "steady, Q = 0 +- 0".
TEST(SceneReliability, NoGrainPassingIsNoFlowEndToEnd) {
  test::ScratchDir dir("scene_reliability_no_flow");
  const auto scene = [](const std::string& outlet_mm, const std::string& inclination_deg) {
    return "[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = " + outlet_mm +
           "\nbaffle_length_d = 5\nheight_mm = 100\nfill_height_mm = 40\n[grains]\ndiameter_mm = 2\nyoungs_modulus_Pa = 1e8\n"
           "[gravity]\ninclination_deg = " + inclination_deg +
           "\n[fill]\nmethod = \"lattice\"\nsettle_max_s = 0.05\n[time]\nduration_s = 0.3\nwarmup_min_s = 0.05\n";
  };
  for (const auto& [name, text] : {std::pair<std::string, std::string>{"narrow", scene("2.1", "15")},
                                   std::pair<std::string, std::string>{"flat", scene("10", "0")}}) {
    SCOPED_TRACE(name);
    Write(dir / (name + ".toml"), text);
    const std::string out = dir / name;
    const test::CommandResult r = test::RunHopper(fmt::format("sim {} --out {} --threads 1 -q", dir / (name + ".toml"), out));
    ASSERT_EQ(r.status, 0) << r.err;
    std::ifstream in(out + "/results.json");
    const nlohmann::json j = nlohmann::json::parse(in);
    EXPECT_EQ(j.at("status"), "no_flow") << j.dump(1);
    EXPECT_NE(j.value("message", std::string()).find("no grain passed the outlet"), std::string::npos) << j.dump(1);
  }
}

TEST(SceneReliability, FillingWithoutGravitySettlesAtOnce) {
  // g* = 0: nothing falls, the lattice stays at rest as placed. It used to wait for a minimum
  // settling time of 2 sqrt(2 h / 1e-9 m/s²) (hours), then warn "rms speed 0 m/s > 0.01 m/s".
  const Scene scene = ParseScene(SmallHopper("method = \"lattice\"\nsettle_max_s = 0.05\n", "[gravity]\ngravity_m_s2 = 0\n"), "g0.toml");
  FillReport report;
  const World world = FillHopper(scene, MakeSolverOptions(scene, 1, false), &report);
  EXPECT_TRUE(report.settled);
  EXPECT_DOUBLE_EQ(report.rms_speed_m_s, 0.0);
  EXPECT_LT(report.settle_time_s, 0.01) << "one chunk of settling, not settle_max_s";
  EXPECT_EQ(world.particles.size(), static_cast<std::size_t>(HopperGrainCount(scene)));
  // Pouring without gravity needs a pouring speed.
  EXPECT_NE(ErrorOf(SmallHopper("method = \"pour\"\npour_speed_m_s = 0\n", "[gravity]\ngravity_m_s2 = 0\n"))
                .find("fill.pour_speed_m_s = 0 violates pour_speed_m_s > 0 when gravity.gravity_m_s2 = 0"),
            std::string::npos);
}

TEST(SceneReliability, NonFiniteAndHugeSceneValuesAreRefused) {
  EXPECT_NE(ErrorOf("[scene]\nkind = \"hopper\"\n[geometry]\nheight_mm = inf\n").find("s.toml:4: geometry.height_mm = inf"),
            std::string::npos);
  EXPECT_NE(ErrorOf("[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = inf\n").find("s.toml:4: geometry.outlet_mm = inf"),
            std::string::npos);
  EXPECT_NE(ErrorOf("[scene]\nkind = \"hopper\"\n[fill]\nsettle_max_s = inf\n").find("fill.settle_max_s = inf violates"),
            std::string::npos);
  EXPECT_NE(ErrorOf("[scene]\nkind = \"hopper\"\n[run]\ncheckpoint_interval_s = inf\n").find("run.checkpoint_interval_s = inf"),
            std::string::npos);
  EXPECT_NE(ErrorOf("[scene]\nkind = \"grains\"\n[[grain]]\nx_mm = nan\ny_mm = 0\n").find("s.toml:4: grain[0].x_mm = nan violates x_mm finite"),
            std::string::npos)
      << ErrorOf("[scene]\nkind = \"grains\"\n[[grain]]\nx_mm = nan\ny_mm = 0\n");
}

}  // namespace
}  // namespace hopper::sim
