// A hopper run through the scene layer (filling, flow with friction and re-injection onto the
// pile) is bit-identical on 1 and 2 threads: the same flow-rate series (samples), crossings, final
// grains and fill report (docs/model.md "Neighbour search and threads"). The engine-level check
// on 1, 2 and 3 threads is tests/sim/thread_count_test.cpp.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include "sim/scene/run.hpp"
#include "sim/scene/scene.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

using test::AppendBits;
using test::DoubleBits;

// A small, soft, frictional, steep hopper (548 grains: three blocks) opened before the pile has
// settled, whose grains leave through the outlet and are re-injected onto the pile (4 of them)
// within 0.025 s of flow: about 8,500 steps in all.
constexpr char kHopperScene[] = R"(
[scene]
name = "threads"
kind = "hopper"
[geometry]
outlet_mm = 10.0
baffle_length_d = 5.0
height_mm = 100.0
baffle_height_mm = 25.0
fill_height_mm = 95.0
[grains]
diameter_mm = 2.0
density_kg_m3 = 7800.0
youngs_modulus_Pa = 3.0e7
poisson_ratio = 0.3
[contact]
friction = 0.5
wall_friction = 0.5
restitution = 0.9
[gravity]
inclination_deg = 60.0
[time]
step_s = "auto"
duration_s = 0.025
warmup_min_s = 0.01
sample_interval_s = 0.005
[fill]
method = "lattice"
settle_max_s = 0.01
[reinject]
mode = "pile_surface"
below_mm = 22.9
[run]
seed = 3
)";

// One and two threads here: three threads on a two-core machine that is busy spend most of a step
// waiting for a descheduled thread at the barriers (about 150 s for this run under a load of 14);
// the engine test above covers three threads, re-injection included.
TEST(ThreadCount, HopperRunIsBitIdenticalOnOneAndTwoThreads) {
  test::ScratchDir dir("thread_count_hopper");
  const std::string path = dir / "threads.toml";
  std::ofstream(path) << kHopperScene;
  const Scene scene = LoadScene(path);
  std::vector<std::vector<std::uint64_t>> prints;
  for (int threads : {1, 2}) {
    RunOptions options;
    options.threads = threads;
    const RunResult r = RunScene(scene, options);
    ASSERT_NE(r.status, ResultStatus::kFailed) << r.message;
    EXPECT_EQ(r.threads, threads);
    EXPECT_GT(r.grains, 300);
    EXPECT_GT(r.reinjected, 0) << "the scene must exercise re-injection";
    std::vector<std::uint64_t> v;
    for (const TimeSample& t : r.samples)
      for (double q : {t.time_s, t.cumulative, t.kinetic_energy_J, t.max_overlap_m}) v.push_back(DoubleBits(q));
    for (const Crossing& c : r.crossings) {
      v.push_back(DoubleBits(c.time_s));
      v.push_back(static_cast<std::uint64_t>(c.sign));
    }
    const Particles& p = r.final_particles;
    for (const auto* a : {&p.x_m, &p.y_m, &p.vx_m_s, &p.vy_m_s, &p.omega_rad_s}) AppendBits(&v, *a);
    for (std::uint32_t id : p.id) v.push_back(id);
    for (double q : {r.fill.pile_height_m, r.fill.max_overlap_d, r.max_overlap_m, r.kinetic_energy_J,
                     static_cast<double>(r.reinjected), static_cast<double>(r.steps)})
      v.push_back(DoubleBits(q));
    prints.push_back(std::move(v));
  }
  EXPECT_TRUE(prints[0] == prints[1]) << "1 and 2 threads differ";
}

}  // namespace
}  // namespace hopper::sim
