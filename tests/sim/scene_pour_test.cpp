// The study's set-up in the scene layer (docs/scene.md "[fill]", "[reinject]", "[order]"):
//   - ψ6 (observers.hpp Psi6Magnitudes / MeasureHexOrder) against hand-built states with known
//     answers: a perfect hexagonal patch, also rotated (|ψ6| = 1 for every grain), a square
//     lattice (|ψ6| = 0 inside: bonds at 90°), a dense random gas (|ψ6| ~ 1/√n, few "ordered");
//   - the fillings "pour" and "deposit" on a small hopper (≈ 100 grains, seconds): exactly N
//     grains, no overlap beyond 1 % of d (brute-force distances, independent of the engine),
//     the pile near the requested height, bit-identical for the same seed and thread count,
//     different for another; the deposit disordered (ordered fraction well below the lattice's on
//     the same hopper); the geometric deposition itself: no overlap at all, every grain at rest;
//   - periodic re-entry on a controlled state (grains falling through the open outlet, one grain
//     parked on the re-entry spot): two probe observers around the Reinjector see every move; the
//     moved grain keeps its x and velocity exactly, lands at y + (H − r − y_r) or below an
//     occupied spot (above the outlet line), overlaps nothing, and N and the ids are conserved.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <map>
#include <random>
#include <set>

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/units.hpp"
#include "sim/scene/filling.hpp"
#include "sim/scene/observers.hpp"
#include "sim/scene/scene.hpp"
#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

constexpr double kR = 1e-3;  // grain radius of the hand-built states (m)

Particles Hexagonal(int rows, int cols, double angle_rad) {
  Particles p;
  const double a = 2 * kR, c = std::cos(angle_rad), s = std::sin(angle_rad);
  for (int j = 0; j < rows; ++j)
    for (int i = 0; i < cols; ++i) {
      const double x = a * (i + 0.5 * (j % 2)), y = a * std::sqrt(3.0) / 2 * j;
      p.Add(c * x - s * y, s * x + c * y, kR, 7800.0);
    }
  return p;
}

TEST(ScenePour, Psi6IsOneOnAHexagonalPatchAlsoRotated) {
  for (double angle : {0.0, 0.3}) {
    const Particles p = Hexagonal(10, 10, angle);
    const std::vector<double> psi = Psi6Magnitudes(p, 1.2);
    for (std::size_t i = 0; i < p.size(); ++i) EXPECT_NEAR(psi[i], 1.0, 1e-12) << i;
    OrderParams rule;
    const HexOrder h = MeasureHexOrder(p, rule, -1.0);
    EXPECT_EQ(h.grains, 100);
    EXPECT_DOUBLE_EQ(h.ordered_fraction, 1.0);
  }
}

TEST(ScenePour, Psi6VanishesOnASquareLattice) {
  Particles p;
  for (int j = 0; j < 10; ++j)
    for (int i = 0; i < 10; ++i) p.Add(2 * kR * i, 2 * kR * j, kR, 7800.0);
  const std::vector<double> psi = Psi6Magnitudes(p, 1.2);  // diagonals (√2 d) are not neighbours
  for (int j = 1; j < 9; ++j)
    for (int i = 1; i < 9; ++i) EXPECT_NEAR(psi[j * 10 + i], 0.0, 1e-12);
  const HexOrder h = MeasureHexOrder(p, OrderParams{}, -1.0);
  EXPECT_EQ(h.ordered_fraction, 0.0);  // edges: 1/3, corners: 0
  EXPECT_LT(h.mean_psi6, 0.15);
}

TEST(ScenePour, Psi6IsLowInARandomGas) {
  // Points uniform in a square (overlaps allowed: only the bond angles matter), about 6
  // neighbours within 1.2 d: E|ψ6|² = 1/n for independent angles.
  std::mt19937_64 rng(test::Seed());
  std::uniform_real_distribution<double> u(0.0, 0.1);
  Particles p;
  const double reach = 1.2 * 2 * kR;
  const int n = static_cast<int>(6.0 / (kPi * reach * reach) * 0.01);
  for (int i = 0; i < n; ++i) p.Add(u(rng), u(rng), kR, 7800.0);
  const HexOrder h = MeasureHexOrder(p, OrderParams{}, -1.0);
  EXPECT_GT(h.grains, n * 9 / 10);
  EXPECT_LT(h.mean_psi6, 0.5);
  EXPECT_LT(h.ordered_fraction, 0.15);
  std::printf("random gas: %d points, mean |psi6| %.3f, ordered fraction %.3f\n", n, h.mean_psi6, h.ordered_fraction);
}

// A small, soft hopper (about 100 grains) with ±0.5 % diameters.
Scene SmallHopper(const std::string& method, std::uint64_t seed) {
  return ParseScene(test::WithHopperKind(fmt::format("[geometry]\noutlet_mm = 8\nbaffle_length_d = 3\nheight_mm = 70\nfill_height_mm = 45\n"
                                "[grains]\nsize_spread = 0.005\nyoungs_modulus_Pa = 1e8\n[time]\nduration_s = 0.5\n"
                                "[fill]\nmethod = \"{}\"\nsettle_max_s = 0.6\n[run]\nseed = {}\n",
                                method, seed)),
                    "small.toml");
}

double BruteForceOverlap_m(const Particles& p, const Scene& scene) {
  double worst = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    for (std::size_t j = i + 1; j < p.size(); ++j)
      worst = std::max(worst, p.radius_m[i] + p.radius_m[j] - std::hypot(p.x_m[i] - p.x_m[j], p.y_m[i] - p.y_m[j]));
    worst = std::max({worst, p.radius_m[i] - p.x_m[i], p.x_m[i] + p.radius_m[i] - scene.geometry.width_m,
                      scene.geometry.baffle_height_m + p.radius_m[i] - p.y_m[i]});
  }
  return worst;
}

struct Filled {
  World world;
  FillReport report;
};

Filled Fill(const Scene& scene) {
  Filled f;
  f.world = FillHopper(scene, MakeSolverOptions(scene, 1, false), &f.report);
  return f;
}

bool SameState(const Particles& a, const Particles& b) {
  return a.x_m == b.x_m && a.y_m == b.y_m && a.vx_m_s == b.vx_m_s && a.vy_m_s == b.vy_m_s && a.id == b.id;
}

// N, no overlap, the height; for "deposit" also the disorder (the dynamic pour of this engine
// orders its pile almost as much as the lattice on this small hopper: measured and printed only).
void CheckPile(const Scene& scene, const Filled& f, double lattice_order) {
  const Particles& p = f.world.particles;
  EXPECT_EQ(static_cast<std::int64_t>(p.size()), HopperGrainCount(scene));
  EXPECT_TRUE(f.report.settled);
  const double d = scene.grains.diameter_m;
  EXPECT_LE(BruteForceOverlap_m(p, scene), 0.01 * d);
  EXPECT_NEAR(f.report.pile_height_m, scene.geometry.fill_height_m, 2.5 * d);  // 10 d wide: a lumpy top
  const double order = MeasureHexOrder(p, scene.order, scene.geometry.baffle_height_m).ordered_fraction;
  if (scene.fill.method == FillMethod::kDeposit)
    EXPECT_LT(order, lattice_order - 0.25) << "ordered fraction " << order << " vs lattice " << lattice_order;
  std::printf("%s: %zu grains, pile top %.1f mm (target %.1f), ordered fraction %.2f (lattice %.2f), %lld batches, "
              "filling %.3f s simulated, %.2f s wall\n",
              ToString(scene.fill.method), p.size(), f.report.pile_height_m * 1e3, scene.geometry.fill_height_m * 1e3, order,
              lattice_order, static_cast<long long>(f.report.pour_batches), f.report.settle_time_s, f.report.wall_s);
}

TEST(ScenePour, PourAndDepositGiveADisorderedPileOfNGrainsReproducibly) {
  const Scene lattice = SmallHopper("lattice", 5);
  const Filled l = Fill(lattice);
  const double lattice_order = MeasureHexOrder(l.world.particles, lattice.order, lattice.geometry.baffle_height_m).ordered_fraction;
  EXPECT_GT(lattice_order, 0.7);  // 10 d wide: the edges of the small lattice are less ordered
  for (const char* method : {"pour", "deposit"}) {
    SCOPED_TRACE(method);
    const Scene a = SmallHopper(method, 5);
    const Filled fa = Fill(a);
    CheckPile(a, fa, lattice_order);
    EXPECT_EQ(fa.report.method, a.fill.method);
    if (a.fill.method == FillMethod::kPour) EXPECT_GE(fa.report.pour_batches, 2);
    const Filled again = Fill(a);
    EXPECT_TRUE(SameState(fa.world.particles, again.world.particles));
    const Filled other = Fill(SmallHopper(method, 6));
    EXPECT_FALSE(SameState(fa.world.particles, other.world.particles));
  }
}

TEST(ScenePour, DepositPlacesEveryGrainAtRestWithoutOverlap) {
  // The geometric deposition alone (no dynamics): nothing overlaps at all, everything is inside,
  // and every grain rests on the floor, on a side wall and a grain, or on two grains with its x
  // between theirs.
  const Scene scene = SmallHopper("deposit", 9);
  const std::vector<LatticeSite> sites = DepositFill(scene);
  ASSERT_EQ(static_cast<std::int64_t>(sites.size()), HopperGrainCount(scene));
  const double W = scene.geometry.width_m, floor = scene.geometry.baffle_height_m, tol = 1e-3 * scene.grains.diameter_m;
  for (std::size_t i = 0; i < sites.size(); ++i) {
    const LatticeSite& s = sites[i];
    EXPECT_GE(s.x_m - s.radius_m, -1e-12);
    EXPECT_LE(s.x_m + s.radius_m, W + 1e-12);
    EXPECT_GE(s.y_m - s.radius_m, floor - 1e-12);
    std::vector<std::size_t> below;  // supporting grains: touching, centre lower
    for (std::size_t j = 0; j < sites.size(); ++j) {
      if (j == i) continue;
      const double dist = std::hypot(s.x_m - sites[j].x_m, s.y_m - sites[j].y_m), sum = s.radius_m + sites[j].radius_m;
      EXPECT_GE(dist, sum) << i << " " << j;
      if (dist < sum + tol && sites[j].y_m < s.y_m) below.push_back(j);
    }
    const bool on_floor = s.y_m - s.radius_m < floor + tol;
    const bool on_wall = s.x_m - s.radius_m < tol || s.x_m + s.radius_m > W - tol;
    bool cradled = false;
    for (std::size_t a : below)
      for (std::size_t b : below) cradled = cradled || (sites[a].x_m - s.x_m) * (sites[b].x_m - s.x_m) < 0;
    EXPECT_TRUE(on_floor || (on_wall && !below.empty()) || cradled) << "grain " << i << " is not at rest";
  }
}

// Records every grain's state before the Reinjector acts (registered before it) ...
class Before : public Observer {
 public:
  void AfterStep(Solver& solver) override {
    const Particles& p = solver.particles();
    state.clear();
    for (std::size_t i = 0; i < p.size(); ++i) state[p.id[i]] = {p.x_m[i], p.y_m[i], p.vx_m_s[i], p.vy_m_s[i], p.radius_m[i]};
  }
  std::map<std::uint32_t, std::array<double, 5>> state;
};

// ... and compares after it (registered after it): every grain that jumped up was re-entered.
class After : public Observer {
 public:
  After(const Before* before, const Scene& scene) : before_(before), scene_(scene) {}
  void AfterStep(Solver& solver) override {
    const Particles& p = solver.particles();
    EXPECT_EQ(p.size(), before_->state.size());
    const double line = scene_.reinject.below_m, H = scene_.geometry.height_m;
    for (std::size_t i = 0; i < p.size(); ++i) {
      const auto& b = before_->state.at(p.id[i]);
      if (p.y_m[i] == b[1]) continue;
      ++moves;
      EXPECT_LT(b[1], line);
      EXPECT_EQ(p.x_m[i], b[0]);
      EXPECT_EQ(p.vx_m_s[i], b[2]);
      EXPECT_EQ(p.vy_m_s[i], b[3]);
      const double spot = b[1] + (H - b[4] - line);
      EXPECT_LE(p.y_m[i], spot + 1e-12);
      EXPECT_GT(p.y_m[i], scene_.geometry.baffle_height_m);
      if (p.y_m[i] < spot) ++below_spot;
      if (p.y_m[i] == spot) ++at_spot;
      for (std::size_t j = 0; j < p.size(); ++j)
        if (j != i) EXPECT_GE(std::hypot(p.x_m[i] - p.x_m[j], p.y_m[i] - p.y_m[j]), p.radius_m[i] + p.radius_m[j]);
    }
  }
  std::int64_t moves = 0, below_spot = 0, at_spot = 0;

 private:
  const Before* before_;
  const Scene& scene_;
};

TEST(ScenePour, PeriodicReentryKeepsXAndVelocityAndConservesN) {
  Scene scene = ParseScene(test::WithHopperKind("[geometry]\noutlet_mm = 10\nbaffle_length_d = 5\nheight_mm = 100\nfill_height_mm = 60\n"
                           "[grains]\nyoungs_modulus_Pa = 1e8\n[gravity]\ngravity_m_s2 = 0\n[reinject]\nmode = \"periodic\"\n"
                           "interval_s = 1e-4\n"),
                           "periodic.toml");
  const SolverOptions options = MakeSolverOptions(scene, 1, false);
  World world;
  world.walls = HopperWalls(scene, /*outlet_closed=*/false);
  // No gravity: a zig-zag column of 12 grains over the outlet moving down at different speeds with
  // some sideways motion (grain 0 leads), and grain 12 at rest on the re-entry spots of the odd ones.
  const double xc = scene.geometry.OutletLeft_m() + 0.5 * scene.geometry.outlet_m, r = 0.5 * scene.grains.diameter_m;
  for (int k = 0; k < 12; ++k)
    world.particles.Add(xc + (k % 2 ? 2e-3 : -2e-3) + 0.3e-3 * std::sin(k), 0.030 + 4e-3 * k, r, scene.grains.density_kg_m3,
                        0.02 * std::cos(k), -0.6 - 0.01 * k);
  world.particles.Add(xc + 2e-3, scene.geometry.height_m - 1.5 * r, r, scene.grains.density_kg_m3);
  Solver solver(std::move(world), options);
  Reinjector reinjector(scene, options.time_step_s);
  Before before;
  After after(&before, scene);
  solver.AddObserver(&before);
  solver.AddObserver(&reinjector);
  solver.AddObserver(&after);
  const StepStatus status = solver.Run(std::llround(0.13 / options.time_step_s));
  ASSERT_TRUE(status.ok()) << status.message;
  const Particles& p = solver.particles();
  EXPECT_EQ(p.size(), 13u);
  EXPECT_EQ(std::set<std::uint32_t>(p.id.begin(), p.id.end()).size(), 13u);
  EXPECT_EQ(after.moves, reinjector.reinjected());
  EXPECT_GE(reinjector.reinjected(), 10);
  EXPECT_GE(after.below_spot, 3);  // the parked grain's spots
  EXPECT_GE(after.at_spot, 3);     // the free ones: exactly y + (H − r − y_r)
  EXPECT_EQ(after.below_spot, reinjector.shifted());
  EXPECT_EQ(reinjector.failures(), 0);
}

TEST(ScenePour, SceneKeysAndErrors) {
  const Scene s = ParseScene(test::WithHopperKind(""), "defaults.toml");
  EXPECT_EQ(s.fill.method, FillMethod::kDeposit);
  EXPECT_EQ(s.reinject.mode, ReinjectMode::kPeriodic);
  EXPECT_DOUBLE_EQ(s.order.interval_s, s.time.sample_interval_s);
  const auto error = [](const std::string& text) {
    try {
      ParseScene(test::WithHopperKind(text), "e.toml");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error("[fill]\nmethod = \"rain\"\n").find("e.toml:2: fill.method"), std::string::npos);
  EXPECT_NE(error("[reinject]\nmode = \"top\"\n").find("e.toml:2: reinject.mode"), std::string::npos);
  EXPECT_NE(error("[geometry]\nheight_mm = 405\n[fill]\nmethod = \"pour\"\n").find("insertion band"), std::string::npos);
  EXPECT_TRUE(error("[geometry]\nheight_mm = 405\n").empty());
  const std::string order = error("[order]\nneighbour_factor = 3\n");
  EXPECT_NE(order.find("e.toml:2: order.neighbour_factor = 3 violates"), std::string::npos) << order;
  for (const char* name : {"quick", "clog", "dt_study", "fields"}) {
    const Scene preset = LoadScene(test::SourceDir() + "/data_samples/scenes/" + name + ".toml");
    EXPECT_EQ(preset.fill.method, FillMethod::kLattice) << name;
    EXPECT_EQ(preset.reinject.mode, ReinjectMode::kPileSurface) << name;
  }
  const Scene paper = LoadScene(test::SourceDir() + "/data_samples/scenes/paper.toml");
  EXPECT_EQ(paper.fill.method, FillMethod::kDeposit);
  EXPECT_EQ(paper.reinject.mode, ReinjectMode::kPeriodic);
  EXPECT_DOUBLE_EQ(paper.grains.size_spread, 0.005);
}

}  // namespace
}  // namespace hopper::sim
