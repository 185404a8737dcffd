// Neighbour search and bookkeeping: forces of the cell/Verlet-list engine (several threads,
// sorting, many rebuilds) equal an O(N²) brute-force evaluation with the same kernel;
// bit-identical results for the same inputs and thread count; contact records that add up to
// the grains' forces; contacts per grain against a brute-force count; re-injection
// (MoveGrain) drops the grain's history; springs keep their value across forced rebuilds.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <utility>
#include <vector>

#include "sim/contact/hertz_mindlin_kernel.hpp"
#include "sim/material.hpp"
#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

constexpr double kRho = 7800.0;

// A jittered, slightly compressed triangular packing of n polydisperse grains in a box.
World DenseBox(int n, std::uint64_t seed, double polydispersity) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  World w;
  const int cols = 20;
  const double d = 2e-3 - 2e-6;  // mean grains touch, larger ones overlap by up to the polydispersity
  for (int k = 0; k < n; ++k) {
    const int row = k / cols, col = k % cols;
    const double r = 1e-3 * (1.0 + polydispersity * u(rng));
    w.particles.Add(1.2e-3 + d * (col + 0.5 * (row % 2)) + 1e-7 * u(rng), 1.2e-3 + row * d * 0.866 + 1e-7 * u(rng), r,
                    kRho, 0.05 * u(rng), 0.05 * u(rng), 10 * u(rng));
  }
  const double width = (cols + 1.5) * d, height = (n / cols + 3) * d;
  w.walls = {{0, 0, width, 0}, {0, 0, 0, height}, {width, 0, width, height}, {0, height, width, height}};
  return w;
}

SolverOptions DenseOptions(int threads) {
  SolverOptions o;
  o.gravity_y_m_s2 = -9.81;
  o.threads = threads;
  o.max_overlap_fraction = 0.3;
  o.time_step_s = 5e-7;
  return o;
}

TEST(Neighbours, ForcesEqualBruteForceEvaluation) {
  // 3 threads on a 2-core machine: the step team's threads also wait by sleeping, not only spinning.
  for (auto [poly, threads] : {std::pair{0.0, 2}, std::pair{0.1, 2}, std::pair{0.1, 3}}) {
    SolverOptions o = DenseOptions(threads);
    o.contact_model = "hertz_frictionless";
    o.friction = o.wall_friction = 0.0;
    o.restitution = o.wall_restitution = 1.0;  // forces depend on positions only
    o.skin_m = 4e-6;                           // many rebuilds and re-sorts
    Solver s(DenseBox(300, test::Seed(), poly), o);
    for (int k = 0; k < 200; ++k) {
      const StepStatus st = s.Step();
      ASSERT_TRUE(st.ok()) << st.message;
    }
    EXPECT_GT(s.rebuild_count(), 3);
    const Particles& p = s.particles();
    const HertzMindlinParams gg = FromMaterial(1e9, 0.3, 1.0, 0.0);
    const HertzMindlinParams gw = FromMaterials(o.grain_material, o.wall_material, 1.0, 0.0);
    double scale = 0.0, worst = 0.0;
    int touching = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {
      double fx = 0.0, fy = 0.0;
      for (std::size_t j = 0; j < p.size(); ++j) {
        if (j == i) continue;
        const double dx = p.x_m[i] - p.x_m[j], dy = p.y_m[i] - p.y_m[j], r = std::hypot(dx, dy);
        const double ri = p.radius_m[i], rj = p.radius_m[j];
        if (r >= ri + rj) continue;
        ++touching;
        PairGeometry g{ri + rj - r, 0.0, 0.0, ri * rj / (ri + rj), p.mass_kg[i] * p.mass_kg[j] / (p.mass_kg[i] + p.mass_kg[j])};
        const double f = HertzNormalForce(gg, g).f_n_N;
        fx += f * dx / r;
        fy += f * dy / r;
      }
      for (const Wall& wall : s.walls()) {
        double cx, cy;
        ClosestPointOnWall(wall, p.x_m[i], p.y_m[i], &cx, &cy);
        const double dx = p.x_m[i] - cx, dy = p.y_m[i] - cy, r = std::hypot(dx, dy);
        if (r >= p.radius_m[i]) continue;
        PairGeometry g{p.radius_m[i] - r, 0.0, 0.0, p.radius_m[i], p.mass_kg[i]};
        const double f = HertzNormalForce(gw, g).f_n_N;
        fx += f * dx / r;
        fy += f * dy / r;
      }
      scale = std::max(scale, std::hypot(fx, fy));
      worst = std::max(worst, std::hypot(fx - p.fx_N[i], fy - p.fy_N[i]));
    }
    EXPECT_GT(touching, 400);  // each touching pair counted from both sides
    EXPECT_LT(worst, 1e-11 * scale) << "polydispersity " << poly << ", " << threads << " threads";
  }
}

std::vector<double> State(const Solver& s) {
  std::vector<double> v;
  const Particles& p = s.particles();
  for (std::size_t i = 0; i < p.size(); ++i)
    for (double q : {p.x_m[i], p.y_m[i], p.vx_m_s[i], p.vy_m_s[i], p.omega_rad_s[i], static_cast<double>(p.id[i])})
      v.push_back(q);
  return v;
}

TEST(Neighbours, BitIdenticalForSameInputsAndThreadCount) {
  for (int threads : {1, 2, 3}) {
    SolverOptions o = DenseOptions(threads);
    o.plate.enabled = true;
    o.plate.mu_p = 0.1;
    o.plate.normal_accel_m_s2 = 9.47;
    o.skin_m = 5e-6;
    Solver a(DenseBox(300, 7, 0.1), o), b(DenseBox(300, 7, 0.1), o);
    for (int k = 0; k < 300; ++k) {
      ASSERT_TRUE(a.Step().ok());
      ASSERT_TRUE(b.Step().ok());
    }
    EXPECT_GT(a.rebuild_count(), 1);
    EXPECT_TRUE(State(a) == State(b)) << threads << " threads";
  }
}

TEST(Neighbours, MoreThreadsThanGrains) {
  // Two grains in contact on four threads: two threads own no grain; the collision still
  // conserves momentum to rounding, exactly as on one thread.
  std::vector<std::vector<double>> states;
  for (int threads : {1, 4}) {
    World w;
    w.particles.Add(0.0100, 0.01, 1e-3, 7800.0, 0.1, 0.0);
    w.particles.Add(0.0121, 0.01, 1e-3, 7800.0, -0.1, 0.0);
    SolverOptions o = DenseOptions(threads);
    o.gravity_y_m_s2 = 0.0;
    Solver s(std::move(w), o);
    ASSERT_TRUE(s.Run(4000).ok());
    const Particles& p = s.particles();
    EXPECT_NEAR(p.mass_kg[0] * p.vx_m_s[0] + p.mass_kg[1] * p.vx_m_s[1], 0.0, 1e-18);
    EXPECT_LT(p.vx_m_s[s.IndexOfId(0)], 0.0);  // they have bounced
    states.push_back(State(s));
  }
  EXPECT_TRUE(states[0] == states[1]);  // one grain per thread chunk or both in one: same sums
}

TEST(Neighbours, ContactRecordsAddUpToGrainForces) {
  SolverOptions o = DenseOptions(2);
  Solver s(DenseBox(300, test::Seed(), 0.1), o);
  for (int k = 0; k < 100; ++k) ASSERT_TRUE(s.Step().ok());
  s.RequestContacts();
  ASSERT_TRUE(s.Step().ok());
  EXPECT_EQ(s.contacts_step(), s.step());
  const Particles& p = s.particles();
  std::vector<double> fx(p.size(), 0.0), fy(p.size(), 0.0), tq(p.size(), 0.0);
  for (const ContactRecord& c : s.contacts()) {
    EXPECT_GT(c.overlap_m, 0.0);
    fx[c.i] += c.fx_N;
    fy[c.i] += c.fy_N;
    // the engine's lever arm is the grain radius: τ_i = −r_i F_t, τ_j = −r_j F_t, F_t = F·t
    const double f_t = -c.fx_N * c.ny + c.fy_N * c.nx;
    tq[c.i] -= p.radius_m[c.i] * f_t;
    // the recorded point lies on the line of centres, inside the overlap
    const double along = (p.x_m[c.i] - c.x_m) * c.nx + (p.y_m[c.i] - c.y_m) * c.ny;
    EXPECT_NEAR(along, p.radius_m[c.i] - (c.is_wall() ? c.overlap_m : 0.5 * c.overlap_m), 1e-12);
    if (!c.is_wall()) {
      fx[c.j] -= c.fx_N;
      fy[c.j] -= c.fy_N;
      tq[c.j] -= p.radius_m[c.j] * f_t;
    }
  }
  double scale = 0.0, worst = 0.0, tscale = 0.0, tworst = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    scale = std::max(scale, std::hypot(p.fx_N[i], p.fy_N[i]));
    worst = std::max(worst, std::hypot(p.fx_N[i] - fx[i], p.fy_N[i] - fy[i]));
    tscale = std::max(tscale, std::fabs(p.torque_N_m[i]));
    tworst = std::max(tworst, std::fabs(p.torque_N_m[i] - tq[i]));
  }
  EXPECT_LT(worst, 1e-12 * scale);
  EXPECT_GT(tscale, 0.0);
  EXPECT_LT(tworst, 1e-12 * tscale);
  // the count per grain matches
  const std::vector<int> per_grain = s.ContactsPerGrain();
  std::vector<int> from_records(p.size(), 0);
  for (const ContactRecord& c : s.contacts()) {
    ++from_records[c.i];
    if (!c.is_wall()) ++from_records[c.j];
  }
  EXPECT_EQ(per_grain, from_records);
}

TEST(Neighbours, ContactsPerGrainMatchesBruteForce) {
  Solver s(DenseBox(200, test::Seed(), 0.1), DenseOptions(1));
  for (int k = 0; k < 200; ++k) {
    const StepStatus st = s.Step();
    ASSERT_TRUE(st.ok()) << st.message;
  }
  const Particles& p = s.particles();
  const std::vector<int> count = s.ContactsPerGrain();
  for (std::size_t i = 0; i < p.size(); ++i) {
    int n = 0;
    for (std::size_t j = 0; j < p.size(); ++j)
      if (j != i && std::hypot(p.x_m[i] - p.x_m[j], p.y_m[i] - p.y_m[j]) < p.radius_m[i] + p.radius_m[j]) ++n;
    for (const Wall& wall : s.walls()) {
      double cx, cy;
      ClosestPointOnWall(wall, p.x_m[i], p.y_m[i], &cx, &cy);
      if (std::hypot(p.x_m[i] - cx, p.y_m[i] - cy) < p.radius_m[i]) ++n;
    }
    EXPECT_EQ(count[i], n) << "grain " << p.id[i];
  }
}

// Two grains pressed together and sheared: a non-zero spring. A forced rebuild (moving a far,
// unrelated grain) keeps it; re-injecting one of the two grains drops it, even when the grain is
// put back at the very same place.
TEST(Neighbours, ReinjectionDropsHistoryRebuildKeepsIt) {
  auto make = []() {
    World w;
    w.particles.Add(0.0, 0.0, 1e-3, kRho, 0.0, 0.0, 0.0);
    w.particles.Add(1.999e-3, 0.0, 1e-3, kRho, 0.0, 0.01, 0.0);
    w.particles.Add(0.05, 0.05, 1e-3, kRho);  // far away
    SolverOptions o;
    o.time_step_s = 2e-7;
    return Solver(std::move(w), o);
  };
  Solver a = make(), b = make();
  for (int k = 0; k < 20; ++k) {
    ASSERT_TRUE(a.Step().ok());
    ASSERT_TRUE(b.Step().ok());
  }
  const double spring = a.TangentialSpring_m(0, 1);
  ASSERT_NE(spring, 0.0);
  EXPECT_EQ(a.TangentialSpring_m(1, 0), spring);  // no orientation
  const std::int64_t rebuilds = b.rebuild_count();
  const std::size_t far = b.IndexOfId(2);
  b.MoveGrain(far, 0.05, 0.05, 0.0, 0.0);
  ASSERT_TRUE(a.Step().ok());
  ASSERT_TRUE(b.Step().ok());
  EXPECT_EQ(b.rebuild_count(), rebuilds + 1);
  EXPECT_NEAR(b.TangentialSpring_m(0, 1), a.TangentialSpring_m(0, 1), 1e-12 * std::fabs(spring));
  // re-inject grain 1 at its own position and velocity: its contact starts afresh
  const std::size_t i1 = b.IndexOfId(1);
  const Particles& p = b.particles();
  b.MoveGrain(i1, p.x_m[i1], p.y_m[i1], p.vx_m_s[i1], p.vy_m_s[i1]);
  ASSERT_TRUE(a.Step().ok());
  ASSERT_TRUE(b.Step().ok());
  const double fresh = b.TangentialSpring_m(0, 1), kept = a.TangentialSpring_m(0, 1);
  EXPECT_LT(std::fabs(fresh), 0.2 * std::fabs(kept));
}

// The tangential spring is a scalar along t = (−n_y, n_x) with n from j to i; swapping the roles
// of i and j flips both n and t and leaves it unchanged. Two grains in a sheared contact, and a far
// grain moved so that the rebuild's sort by cell puts them in the other order: the contact goes on
// exactly as in a run without sorting (no jump of the tangential force).
TEST(Neighbours, SpringSurvivesASortThatSwapsThePair) {
  auto make = [](bool sort) {
    World w;
    w.particles.Add(0.0, 0.2e-3, 1e-3, kRho, 0.0, 0.0, 0.0);             // id 0, left and higher
    w.particles.Add(1.989e-3, 0.0, 1e-3, kRho, -0.002, 0.02, 30.0);      // id 1: pressed, sheared, spinning
    w.particles.Add(-0.02, -0.02, 1e-3, kRho);                           // id 2, far away: sets the grid
    SolverOptions o;
    o.time_step_s = 1e-7;
    o.sort_grains = sort;
    return Solver(std::move(w), o);
  };
  Solver a = make(true), ref = make(false);
  for (int k = 0; k < 30; ++k) {
    ASSERT_TRUE(a.Step().ok());
    ASSERT_TRUE(ref.Step().ok());
  }
  ASSERT_NE(ref.TangentialSpring_m(0, 1), 0.0);
  const bool order0 = a.IndexOfId(0) < a.IndexOfId(1);
  // Shift the grid's origin (the far grain is the lowest and leftmost) until the order flips.
  bool swapped = false;
  for (int shift = 1; shift <= 40 && !swapped; ++shift) {
    const double y = -0.02 - shift * 0.11e-3;
    a.MoveGrain(a.IndexOfId(2), -0.02, y, 0.0, 0.0);
    ref.MoveGrain(ref.IndexOfId(2), -0.02, y, 0.0, 0.0);
    ASSERT_TRUE(a.Step().ok());
    ASSERT_TRUE(ref.Step().ok());
    swapped = (a.IndexOfId(0) < a.IndexOfId(1)) != order0;
  }
  ASSERT_TRUE(swapped) << "the test set-up no longer swaps the pair";
  for (int k = 0; k < 30; ++k) {
    ASSERT_TRUE(a.Step().ok());
    ASSERT_TRUE(ref.Step().ok());
  }
  ASSERT_NE(ref.TangentialSpring_m(0, 1), 0.0);  // still in contact
  const Particles& pa = a.particles();
  const Particles& pr = ref.particles();
  for (std::uint32_t id = 0; id < 2; ++id) {
    const std::size_t ia = a.IndexOfId(id), ir = ref.IndexOfId(id);
    EXPECT_NEAR(pa.omega_rad_s[ia], pr.omega_rad_s[ir], 1e-9 * 30.0) << "grain " << id;
    EXPECT_NEAR(pa.vx_m_s[ia], pr.vx_m_s[ir], 1e-12) << "grain " << id;
    EXPECT_NEAR(pa.vy_m_s[ia], pr.vy_m_s[ir], 1e-12) << "grain " << id;
  }
  EXPECT_NEAR(a.TangentialSpring_m(0, 1), ref.TangentialSpring_m(0, 1), 1e-9 * std::fabs(ref.TangentialSpring_m(0, 1)));
}

}  // namespace
}  // namespace hopper::sim
