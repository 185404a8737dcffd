// A run's result does not depend on the thread count: the same inputs on 1, 2 and 3 threads give
// bit-identical positions, velocities, spins, forces, torques, tangential springs (grain and
// wall), plate anchors, contact records and overlap maxima (the engine sums every grain's force in
// an order fixed by blocks of grains, not by threads: docs/model.md "Neighbour search and
// threads"). The hopper run through the scene layer: thread_count_hopper_test.cpp.
#include <gtest/gtest.h>

#include <random>
#include <utility>
#include <vector>

#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

using test::AppendBits;
using test::DoubleBits;

// Everything that carries the dynamics from one step to the next, plus the last evaluation's
// forces, contact records and overlap maxima, as bits.
std::vector<std::uint64_t> Fingerprint(const Solver& s) {
  const SolverState st = s.SaveState();
  const Particles& p = st.particles;
  std::vector<std::uint64_t> v;
  for (const auto* a : {&p.x_m, &p.y_m, &p.vx_m_s, &p.vy_m_s, &p.omega_rad_s, &p.fx_N, &p.fy_N, &p.torque_N_m,
                        &st.pair_spring, &st.wall_spring, &st.anchor_x, &st.anchor_y})
    AppendBits(&v, *a);
  for (std::uint32_t id : p.id) v.push_back(id);
  for (std::uint32_t j : st.pair_j) v.push_back(j);
  for (const ContactRecord& c : s.contacts())
    for (double q : {double(c.i), double(c.j), c.x_m, c.y_m, c.fx_N, c.fy_N, c.nx, c.ny, c.overlap_m})
      v.push_back(DoubleBits(q));
  v.push_back(DoubleBits(s.max_overlap_m()));
  v.push_back(DoubleBits(s.max_overlap_fraction()));
  v.push_back(static_cast<std::uint64_t>(s.rebuild_count()));
  return v;
}

// A dense, polydisperse, frictional pile of n grains in `cols` columns in a box (four walls),
// jittered and moving.
World Pile(int n, int cols, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  World w;
  const double d = 2e-3 - 2e-6;
  for (int k = 0; k < n; ++k) {
    const int row = k / cols, col = k % cols;
    w.particles.Add(1.2e-3 + d * (col + 0.5 * (row % 2)) + 1e-6 * u(rng), 1.2e-3 + row * d * 0.866 + 1e-6 * u(rng),
                    1e-3 * (1.0 + 0.1 * u(rng)), 7800.0, 0.05 * u(rng), 0.05 * u(rng), 20 * u(rng));
  }
  const double width = (cols + 1.5) * d, height = (n / cols + 3) * d;
  w.walls = {{0, 0, width, 0}, {0, 0, 0, height}, {width, 0, width, height}, {0, height, width, height}};
  return w;
}

// Every 25 steps moves a random grain (by id) to a random place above the pile with a
// random velocity, as re-injection does; asks for the contacts at step 120.
class Shaker : public Observer {
 public:
  void AfterStep(Solver& s) override {
    if (s.step() == 119) s.RequestContacts();
    if (s.step() % 25 != 0) return;
    std::uniform_int_distribution<std::uint32_t> pick(0, static_cast<std::uint32_t>(s.particles().size() - 1));
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const std::size_t i = s.IndexOfId(pick(rng_));
    s.MoveGrain(i, 2e-3 + 0.55 * u(rng_), 0.0075 + 0.0005 * u(rng_), 0.1 * (u(rng_) - 0.5), -0.2 * u(rng_));
  }

 private:
  std::mt19937_64 rng_{2026};
};

TEST(ThreadCount, EngineIsBitIdenticalOnOneTwoAndThreeThreads) {
  // 900 grains: three blocks of 256 grains and a partial one, so that each of three threads owns
  // at least one block. The pile is 300 grains wide and 3 high, so that a grain's partners in the
  // next cell row are up to ~400 grains further on: a block's forces reach the next two blocks,
  // and many grains receive those of two lower blocks (whose order then matters).
  std::vector<std::vector<std::uint64_t>> prints;
  for (int threads : {1, 2, 3}) {
    SolverOptions o;
    o.gravity_y_m_s2 = -9.81;
    o.threads = threads;
    o.time_step_s = 5e-7;
    o.max_overlap_fraction = 0.3;
    o.friction = 0.5;
    o.wall_friction = 0.4;
    o.restitution = 0.7;
    o.plate.enabled = true;
    o.plate.mu_p = 0.1;
    o.plate.normal_accel_m_s2 = 9.47;
    o.skin_m = 5e-6;  // rebuilds (and re-sorts) every few steps
    Solver s(Pile(900, 300, 11), o);
    Shaker shaker;
    s.AddObserver(&shaker);
    const StepStatus st = s.Steps(150);
    ASSERT_TRUE(st.ok()) << st.message;
    EXPECT_GT(s.rebuild_count(), 5);
    EXPECT_EQ(s.contacts_step(), 120);
    EXPECT_GT(s.contacts().size(), 500u);
    prints.push_back(Fingerprint(s));
  }
  EXPECT_TRUE(prints[0] == prints[1]) << "1 and 2 threads differ";
  EXPECT_TRUE(prints[0] == prints[2]) << "1 and 3 threads differ";
}

}  // namespace
}  // namespace hopper::sim
