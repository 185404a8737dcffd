// Re-injection onto the pile surface (sim/scene/observers.hpp, docs/scene.md "[reinject]"),
// checked by an independent probe observer registered after the Reinjector on a real hopper run
// (quick.toml, and the high-Q dt_study.toml where the old "top of everything in the column" rule
// built a rain of falling grains up to the top of the box):
//   - N and the set of ids are conserved;
//   - every placement overlaps no grain at all (brute-force distances, falling grains included);
//   - the kinetic energy a placed grain brings when it first touches another grain is at most
//     ½ m v0² + m g* h with the documented drop height h = 5 d: it is placed 0.05 d above the
//     pile and falls that gap, at most 1 d more when it was put on a grain still in the air, plus
//     what the surface under it sinks or opens meanwhile (dt_study's surface is a dilute,
//     collisional layer: 0.7 contacts per grain; drops measured up to 3.6 d). The old rule
//     dropped grains from up to the top of the box (27 d in dt_study; they arrived at ~0.4 m/s,
//     ½ m v² ≈ 3 times this bound);
//   - no rain: every placement is within 8 d of the pile top after filling (the flowing pile
//     dilates by a few d; plus at most one grain in the air, 1 d), far below H − r, so a try can only
//     fail where a grain in the air covers the spot; the test asserts that at most 2 % of the
//     placements are deferred (the old rule deferred 22 % of them in 3 s of dt_study: 594 of
//     2655, with the rain up to the top of the box).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <unordered_map>

#include "sim/scene/filling.hpp"
#include "sim/scene/observers.hpp"
#include "sim/scene/scene.hpp"
#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

// Watches every grain: a jump upward by more than d between two steps is a placement; the grain
// is then followed until it first overlaps another grain (it has reached the pile).
class PlacementProbe : public Observer {
 public:
  explicit PlacementProbe(double d_m) : d_m_(d_m) {}

  void OnStart(Solver& solver) override {
    const Particles& p = solver.particles();
    previous_y_.assign(p.size(), 0.0);
    for (std::size_t i = 0; i < p.size(); ++i) previous_y_[p.id[i]] = p.y_m[i];
  }

  void AfterStep(Solver& solver) override {
    const Particles& p = solver.particles();
    index_of_id_.assign(p.size(), 0);
    for (std::size_t i = 0; i < p.size(); ++i) index_of_id_[p.id[i]] = i;
    for (std::size_t i = 0; i < p.size(); ++i) {
      const std::uint32_t id = p.id[i];
      if (p.y_m[i] - previous_y_[id] > d_m_) {
        ++placements_;
        max_placement_y_m_ = std::max(max_placement_y_m_, p.y_m[i]);
        min_clearance_m_ = std::min(min_clearance_m_, Clearance_m(p, i));
        in_air_[id] = p.y_m[i];
      }
      previous_y_[id] = p.y_m[i];
    }
    max_in_air_ = std::max(max_in_air_, in_air_.size());
    for (auto it = in_air_.begin(); it != in_air_.end();) {
      const std::size_t i = index_of_id_[it->first];
      const std::size_t j = Touched(p, i);
      if (j != p.size()) {
        const double v2 = p.vx_m_s[i] * p.vx_m_s[i] + p.vy_m_s[i] * p.vy_m_s[i];
        const double ux = p.vx_m_s[i] - p.vx_m_s[j], uy = p.vy_m_s[i] - p.vy_m_s[j];
        landing_energy_J_.push_back(0.5 * p.mass_kg[i] * v2);
        relative_energy_J_.push_back(0.5 * p.mass_kg[i] * (ux * ux + uy * uy));
        landing_mass_kg_.push_back(p.mass_kg[i]);
        drop_m_.push_back(it->second - p.y_m[i]);
        it = in_air_.erase(it);
      } else {
        ++it;
      }
    }
  }

  // The first grain found that overlaps grain i, or p.size() if none.
  static std::size_t Touched(const Particles& p, std::size_t i) {
    for (std::size_t j = 0; j < p.size(); ++j) {
      const double dx = p.x_m[i] - p.x_m[j], dy = p.y_m[i] - p.y_m[j], rs = p.radius_m[i] + p.radius_m[j];
      if (j != i && dx * dx + dy * dy < rs * rs) return j;
    }
    return p.size();
  }

  // Smallest centre distance minus the sum of radii from grain i to any other grain.
  static double Clearance_m(const Particles& p, std::size_t i) {
    double c = std::numeric_limits<double>::infinity();
    for (std::size_t j = 0; j < p.size(); ++j) {
      if (j == i) continue;
      c = std::min(c, std::hypot(p.x_m[i] - p.x_m[j], p.y_m[i] - p.y_m[j]) - p.radius_m[i] - p.radius_m[j]);
    }
    return c;
  }

  double d_m_;
  std::vector<double> previous_y_;
  std::vector<std::size_t> index_of_id_;
  std::unordered_map<std::uint32_t, double> in_air_;  // id -> height of placement
  std::int64_t placements_ = 0;
  std::size_t max_in_air_ = 0;
  double max_placement_y_m_ = 0;
  double min_clearance_m_ = std::numeric_limits<double>::infinity();
  std::vector<double> landing_energy_J_, relative_energy_J_, landing_mass_kg_, drop_m_;
};

struct ProbeRun {
  std::size_t grains = 0;
  std::set<std::uint32_t> ids_after;
  std::int64_t reinjected = 0, deferred = 0, failed_attempts = 0;
  PlacementProbe probe{0.0};
  double width_m = 0, d_m = 0, g_m_s2 = 0, v0_m_s = 0, pile_top_m = 0, box_top_m = 0;
};

ProbeRun RunWithProbe(const std::string& scene_file, double flow_s) {
  const Scene scene = LoadScene(test::SourceDir() + "/data_samples/scenes/" + scene_file);
  const SolverOptions options = MakeSolverOptions(scene, 1, false);
  FillReport fill;
  World world = FillHopper(scene, options, &fill);
  ProbeRun run;
  run.grains = world.particles.size();
  run.width_m = scene.geometry.width_m;
  run.d_m = scene.grains.diameter_m;
  run.g_m_s2 = scene.gravity_m_s2;
  run.v0_m_s = scene.reinject.speed_m_s;
  run.pile_top_m = fill.pile_height_m;
  run.box_top_m = scene.geometry.height_m;
  run.probe = PlacementProbe(run.d_m);
  Solver solver(std::move(world), options);
  Reinjector reinjector(scene, options.time_step_s);
  solver.AddObserver(&reinjector);
  solver.AddObserver(&run.probe);
  const StepStatus status = solver.Run(std::llround(flow_s / options.time_step_s));
  EXPECT_TRUE(status.ok()) << status.message;
  const Particles& p = solver.particles();
  EXPECT_EQ(p.size(), run.grains);
  run.ids_after.insert(p.id.begin(), p.id.end());
  run.reinjected = reinjector.reinjected();
  run.deferred = reinjector.failures();
  run.failed_attempts = reinjector.failed_attempts();
  return run;
}

void CheckPlacements(const ProbeRun& run, std::int64_t min_placements) {
  // N and ids conserved.
  EXPECT_EQ(run.ids_after.size(), run.grains);
  EXPECT_EQ(*run.ids_after.rbegin(), run.grains - 1);
  // Every move the Reinjector counted was seen by the probe, and there were enough of them.
  EXPECT_EQ(run.probe.placements_, run.reinjected);
  EXPECT_GE(run.reinjected, min_placements);
  // No overlap at placement, against every grain (a rounding margin of 1e-9 d).
  EXPECT_GE(run.probe.min_clearance_m_, -1e-9 * run.d_m);
  // Landing energy bounded by ½ m v0² + m g* h, h = 5 d; most grains landed during the run.
  const double h_m = 5.0 * run.d_m;
  EXPECT_GE(run.probe.landing_energy_J_.size(), static_cast<std::size_t>(run.reinjected) * 8 / 10);
  ASSERT_FALSE(run.probe.landing_energy_J_.empty());
  double worst = 0, worst_relative = 0, worst_drop_d = 0;
  for (std::size_t k = 0; k < run.probe.landing_energy_J_.size(); ++k) {
    const double m = run.probe.landing_mass_kg_[k];
    const double bound = 0.5 * m * run.v0_m_s * run.v0_m_s + m * run.g_m_s2 * h_m;
    worst = std::max(worst, run.probe.landing_energy_J_[k] / bound);
    worst_relative = std::max(worst_relative, run.probe.relative_energy_J_[k] / bound);
    worst_drop_d = std::max(worst_drop_d, run.probe.drop_m_[k] / run.d_m);
  }
  EXPECT_LE(worst, 1.0) << "largest landing energy / (½ m v0² + m g* 5 d); largest drop " << worst_drop_d << " d";
  // No rain: placements stay close to the pile top, far below the top of the box.
  EXPECT_LE(run.probe.max_placement_y_m_, run.pile_top_m + 8 * run.d_m);
  EXPECT_LT(run.pile_top_m + 8 * run.d_m, run.box_top_m - run.d_m);
  // Deferred placements.
  EXPECT_LE(static_cast<double>(run.deferred), 0.02 * static_cast<double>(run.reinjected))
      << "failed tries " << run.failed_attempts;
  std::printf("placed %lld, deferred %lld, failed tries %lld, at most %zu grains in the air, landed %zu; largest landing "
              "energy %.3f (relative to the grain touched: %.3f) of ½ m v0² + m g* 5 d, largest drop %.2f d; highest "
              "placement %.1f mm (pile top after filling %.1f mm, box %.1f mm)\n",
              static_cast<long long>(run.reinjected), static_cast<long long>(run.deferred),
              static_cast<long long>(run.failed_attempts), run.probe.max_in_air_, run.probe.landing_energy_J_.size(), worst,
              worst_relative, worst_drop_d, run.probe.max_placement_y_m_ * 1e3, run.pile_top_m * 1e3, run.box_top_m * 1e3);
}

TEST(SceneReinject, QuickScenePlacesOnThePileWithoutOverlapOrEnergy) {
  const ProbeRun run = RunWithProbe("quick.toml", 0.3);
  CheckPlacements(run, 20);
}

TEST(SceneReinject, HighFlowRateDtStudyBuildsNoRain) {
  const ProbeRun run = RunWithProbe("dt_study.toml", 0.3);
  CheckPlacements(run, 100);
}

}  // namespace
}  // namespace hopper::sim
