// Solver state for checkpoints (SolverState, sim/solver.hpp) and its HDF5 round trip
// (sim/scene/checkpoint.hpp): a pile of frictional grains with plate friction in a box, with
// re-injections (MoveGrain) along the way, run 2100 steps in one go and 900 + save + a NEW solver
// loaded from the state (through the checkpoint file) + 1200: every position, velocity, spin,
// force, tangential spring and anchor is bit-identical, with one and with two threads. A
// second, independent check: the state after the load equals the saved one array by array.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "core/error.hpp"
#include "core/provenance.hpp"
#include "sim/scene/checkpoint.hpp"
#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

constexpr double kR = 1e-3, kRho = 7800.0, kW = 0.03;

World Pile(std::uint64_t seed) {
  World w;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.05e-3, 0.05e-3), speed(-0.3, 0.3);  // m, m/s: many collisions
  for (int row = 0; row < 12; ++row)
    for (int col = 0; col < 12; ++col)
      w.particles.Add(2e-3 + col * 2.05e-3 + jitter(rng), 2e-3 + row * 2.05e-3 + jitter(rng), kR * (0.9 + 0.01 * (col % 3)),
                      kRho, speed(rng), speed(rng));
  w.walls = {{0, 0, kW, 0}, {0, 0, 0, 0.1}, {kW, 0, kW, 0.1}};
  return w;
}

SolverOptions Options(int threads) {
  SolverOptions o;
  o.time_step_s = 2e-6;
  o.gravity_y_m_s2 = -9.8;
  o.grain_material = {1e8, 0.3};
  o.wall_material = {1e8, 0.3};
  o.friction = 0.5;
  o.wall_friction = 0.4;
  o.plate.enabled = true;
  o.plate.mu_p = 0.2;
  o.plate.normal_accel_m_s2 = 9.0;
  o.threads = threads;
  o.domain = {-0.01, kW + 0.01, -0.01, 0.2};
  return o;
}

// Moves the lowest grain to a free spot above the pile every 300 steps (as the re-injection does).
void Advance(Solver& s, std::int64_t steps) {
  for (std::int64_t k = 0; k < steps; k += 100) {
    const StepStatus st = s.Steps(100);
    ASSERT_TRUE(st.ok()) << st.message;
    if (s.step() % 300 == 0) {
      std::size_t low = 0;
      for (std::size_t i = 0; i < s.particles().size(); ++i)
        if (s.particles().y_m[i] < s.particles().y_m[low]) low = i;
      s.MoveGrain(low, 0.004 + 0.003 * static_cast<double>(s.step() / 300 % 8), 0.06, 0.0, -0.1);
    }
  }
}

bool SameBits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

void ExpectSameState(const SolverState& a, const SolverState& b) {
  EXPECT_EQ(a.step, b.step);
  EXPECT_EQ(a.rebuild_count, b.rebuild_count);
  EXPECT_EQ(a.particles.id, b.particles.id);
  EXPECT_TRUE(SameBits(a.particles.x_m, b.particles.x_m));
  EXPECT_TRUE(SameBits(a.particles.y_m, b.particles.y_m));
  EXPECT_TRUE(SameBits(a.particles.vx_m_s, b.particles.vx_m_s));
  EXPECT_TRUE(SameBits(a.particles.vy_m_s, b.particles.vy_m_s));
  EXPECT_TRUE(SameBits(a.particles.omega_rad_s, b.particles.omega_rad_s));
  EXPECT_TRUE(SameBits(a.particles.fx_N, b.particles.fx_N));
  EXPECT_TRUE(SameBits(a.particles.torque_N_m, b.particles.torque_N_m));
  EXPECT_EQ(a.pair_j, b.pair_j);
  EXPECT_TRUE(SameBits(a.pair_spring, b.pair_spring));
  EXPECT_EQ(a.wall_index, b.wall_index);
  EXPECT_TRUE(SameBits(a.wall_spring, b.wall_spring));
  EXPECT_TRUE(SameBits(a.anchor_x, b.anchor_x));
  EXPECT_TRUE(SameBits(a.anchor_y, b.anchor_y));
  EXPECT_TRUE(SameBits(a.x_ref, b.x_ref));
  EXPECT_EQ(a.moved, b.moved);
  EXPECT_EQ(a.need_rebuild, b.need_rebuild);
}

class SolverStateTest : public ::testing::TestWithParam<int> {};

TEST_P(SolverStateTest, ContinuationFromACheckpointFileIsBitIdentical) {
  const int threads = GetParam();
  test::ScratchDir dir("checkpoint_state_" + std::to_string(threads));
  Solver straight(Pile(3), Options(threads));
  Advance(straight, 2100);

  Solver first(Pile(3), Options(threads));
  Advance(first, 900);  // a re-injection at step 900 is pending in the state (moved, need_rebuild)
  const SolverState saved = first.SaveState();
  ASSERT_GT(saved.pair_j.size(), 100u);
  double springs = 0, anchors = 0;
  for (double s : saved.pair_spring) springs += std::abs(s);
  for (double a : saved.anchor_x) anchors += std::abs(a);
  ASSERT_GT(springs, 0.0) << "no tangential spring to carry";
  ASSERT_GT(anchors, 0.0) << "no plate anchor to carry";

  CheckpointInfo info;
  info.scene_sha256 = "test";
  info.step = saved.step;
  info.walls = Pile(3).walls;
  WriteCheckpoint(dir / "checkpoint.h5", MakeProvenance(), info, first, CheckpointObservers{});
  SolverState loaded = ReadSolverState(dir / "checkpoint.h5");
  ExpectSameState(saved, loaded);
  EXPECT_EQ(ReadCheckpointInfo(dir / "checkpoint.h5").step, 900);
  EXPECT_TRUE(saved.need_rebuild);

  World world;
  world.particles = loaded.particles;
  world.walls = ReadCheckpointInfo(dir / "checkpoint.h5").walls;
  Solver resumed(std::move(world), Options(threads));
  resumed.LoadState(std::move(loaded));
  ExpectSameState(saved, resumed.SaveState());
  Advance(resumed, 1200);  // re-injections by absolute step: the same as in `straight`
  ExpectSameState(straight.SaveState(), resumed.SaveState());
  EXPECT_EQ(straight.max_overlap_m(), resumed.max_overlap_m());
}

INSTANTIATE_TEST_SUITE_P(Threads, SolverStateTest, ::testing::Values(1, 2));

TEST(SolverState, LoadRefusesAStateOfAnotherPile) {
  Solver a(Pile(3), Options(1));
  Advance(a, 200);
  SolverState s = a.SaveState();
  s.particles.x_m.pop_back();
  World small;
  small.particles.Add(0.01, 0.01, kR, kRho);
  Solver b(std::move(small), Options(1));
  EXPECT_THROW(b.LoadState(a.SaveState()), InputError);
  SolverState broken = a.SaveState();
  broken.pair_j[0] = 100000;
  Solver c(Pile(3), Options(1));
  EXPECT_THROW(c.LoadState(broken), InputError);
}

TEST(SolverState, NotACheckpointIsAnInputError) {
  test::ScratchDir dir("checkpoint_state_bad");
  {
    H5File f = H5File::Create(dir / "other.h5");
    H5WriteDoubles(f.id(), "/x", {1.0}, {1}, "m");
    f.Close();
  }
  try {
    ReadCheckpointInfo(dir / "other.h5");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("not a hopperflow checkpoint"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace hopper::sim
