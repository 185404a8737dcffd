// Hopper runs through the scene layer (small, soft scenes so they take seconds):
//   - filling: overlap after settling below 1 % of d, pile close to the requested height;
//   - re-injection: N and the set of ids conserved, every counted crossing is either re-injected
//     or still falling below the outlet (exact bookkeeping), no overlap blow-up;
//   - clogging: the D = 3 d preset stops with status "clogged", a clog time, and an arch of
//     touching grains that spans the outlet; no flow rate is reported.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "sim/scene/run.hpp"
#include "sim/scene/scene.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

TEST(SceneHopper, ReinjectionConservesGrainsAndCountsEveryCrossing) {
  Scene scene = LoadScene(test::SourceDir() + "/data_samples/scenes/quick.toml");
  RunOptions options;
  options.duration_s = 0.3;
  options.threads = 1;
  const RunResult r = RunScene(scene, options);
  ASSERT_NE(r.status, ResultStatus::kFailed) << r.message;
  // Filling.
  EXPECT_TRUE(r.fill.settled);
  EXPECT_LE(r.fill.max_overlap_d, 0.01);
  EXPECT_NEAR(r.fill.pile_height_m, scene.geometry.fill_height_m, 0.15 * (scene.geometry.fill_height_m - 0.025));
  // N and ids conserved.
  const Particles& p = r.final_particles;
  ASSERT_EQ(static_cast<std::int64_t>(p.size()), r.grains);
  std::set<std::uint32_t> ids(p.id.begin(), p.id.end());
  EXPECT_EQ(ids.size(), p.size());
  EXPECT_EQ(*ids.rbegin(), p.size() - 1);
  // Bookkeeping: net crossings = re-injected + grains now below the outlet line (those that
  // crossed since the last 10 µs check are not counted yet: at most a handful).
  long long below = 0;
  for (std::size_t i = 0; i < p.size(); ++i) below += p.y_m[i] < scene.geometry.baffle_height_m;
  EXPECT_GT(r.reinjected, 20);
  long long net = 0;
  for (const Crossing& c : r.crossings) net += c.sign;
  EXPECT_LE(std::llabs(net - (r.reinjected + below)), 3) << net << " " << r.reinjected << " " << below;
  EXPECT_EQ(r.reinjection_failures, 0);
  // Re-injected grains were placed without overlap: the run never got near the overlap limit.
  EXPECT_LT(r.max_overlap_d, 0.02);
  for (std::size_t i = 0; i < p.size(); ++i) {
    EXPECT_GE(p.x_m[i], 0.0);
    EXPECT_LE(p.x_m[i], scene.geometry.width_m);
    EXPECT_LE(p.y_m[i], scene.geometry.height_m);
  }
}

TEST(SceneHopper, SmallOutletClogsWithAnArch) {
  const Scene scene = LoadScene(test::SourceDir() + "/data_samples/scenes/clog.toml");
  RunOptions options;
  options.threads = 1;
  const RunResult r = RunScene(scene, options);
  ASSERT_EQ(r.status, ResultStatus::kClogged) << r.message;
  EXPECT_TRUE(r.clogged);
  EXPECT_EQ(r.flow.status, FlowStatus::kClogged);
  EXPECT_NEAR(r.clog_detected_s - r.clog_time_s, scene.clog.no_flow_s, 2e-5);
  // The run stopped at the detection, not at the end of the duration.
  EXPECT_LT(r.simulated_s, scene.time.duration_s);
  ASSERT_TRUE(r.arch.found);
  ASSERT_GE(r.arch.ids.size(), 3u);
  const HopperGeometry& g = scene.geometry;
  // The chain starts left of the outlet and ends right of it, above the outlet line.
  EXPECT_LT(r.arch.x_m.front(), g.OutletLeft_m() + scene.grains.diameter_m);
  EXPECT_GT(r.arch.x_m.back(), g.OutletRight_m() - scene.grains.diameter_m);
  EXPECT_GE(r.arch.span_m, g.outlet_m - 2 * scene.grains.diameter_m);
  for (double y : r.arch.y_m) EXPECT_GE(y, g.baffle_height_m);
  // Consecutive grains of the arch touch (within 1 % of d).
  const Particles& p = r.final_particles;
  const auto index = [&](std::uint32_t id) {
    return static_cast<std::size_t>(std::find(p.id.begin(), p.id.end(), id) - p.id.begin());
  };
  for (std::size_t k = 0; k + 1 < r.arch.ids.size(); ++k) {
    const std::size_t a = index(r.arch.ids[k]), b = index(r.arch.ids[k + 1]);
    EXPECT_LE(std::hypot(p.x_m[a] - p.x_m[b], p.y_m[a] - p.y_m[b]), p.radius_m[a] + p.radius_m[b] + 0.01 * scene.grains.diameter_m);
  }
}

}  // namespace
}  // namespace hopper::sim
