// The explicit-grains scene path and the outputs of a run:
//   - a two-grain head-on collision defined in a scene file rebounds with the scene's e
//     (the ratio of relative normal speeds after/before, within 1 %), momentum conserved;
//   - a grain dropped on a single wall segment bounces with e as well;
//   - the H5MD trajectory, read back with the plain HDF5 C API, has the H5MD layout, the
//     initial positions in frame 0 and the final state in the last frame;
//   - the filling lattice: N as asked, no overlaps, inside the box, reproducible from the seed.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <fmt/format.h>

#include <cmath>

#include "core/units.hpp"
#include "sim/scene/filling.hpp"
#include "sim/scene/run.hpp"
#include "sim/scene/scene.hpp"
#include "test_h5_util.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

// Restitution of the engine's damping rule is exact up to the integration error; 1 % as in
// MercuryDPM's HertzContactRestitutionUnitTest.
constexpr double kRestitutionTolerance = 0.01;

TEST(SceneGrains, TwoGrainHeadOnCollisionGivesRestitution) {
  for (double e : {0.5, 0.9}) {
    SCOPED_TRACE(e);
    const Scene scene = ParseScene(test::WithHopperKind(fmt::format(R"(
[scene]
kind = "grains"
[gravity]
gravity_m_s2 = 0
[contact]
friction = 0.5
restitution = {}
[time]
duration_s = 1e-3
[[grain]]
x_mm = 0
y_mm = 0
vx_m_s = 0.5
[[grain]]
x_mm = 2.4
y_mm = 0
vx_m_s = -0.5
)",
                                                   e)),
                                       "two.toml");
    const RunResult r = RunScene(scene, RunOptions{});
    ASSERT_EQ(r.status, ResultStatus::kCompleted) << r.message;
    const Particles& p = r.final_particles;
    ASSERT_EQ(p.size(), 2u);
    const std::size_t a = p.id[0] == 0 ? 0 : 1, b = 1 - a;
    const double v_rel_after = p.vx_m_s[b] - p.vx_m_s[a];
    EXPECT_NEAR(v_rel_after / 1.0, e, kRestitutionTolerance * e);
    EXPECT_NEAR(p.vx_m_s[a] + p.vx_m_s[b], 0.0, 1e-12);  // equal masses: momentum
    EXPECT_NEAR(p.vy_m_s[a], 0.0, 1e-12);
  }
}

TEST(SceneGrains, GrainOnAPlaneBouncesWithRestitution) {
  const Scene scene = ParseScene(test::WithHopperKind(R"(
[scene]
kind = "grains"
[gravity]
gravity_m_s2 = 0
[contact]
restitution = 0.7
[time]
duration_s = 1e-3
[[grain]]
x_mm = 0
y_mm = 1.2
vy_m_s = -0.4
[[wall]]
from_mm = [-50, 0]
to_mm = [50, 0]
)"),
                                 "plane.toml");
  const RunResult r = RunScene(scene, RunOptions{});
  ASSERT_EQ(r.status, ResultStatus::kCompleted);
  EXPECT_NEAR(r.final_particles.vy_m_s[0] / 0.4, 0.7, kRestitutionTolerance * 0.7);
}

TEST(SceneGrains, H5mdTrajectoryReadsBackWithPlainHdf5) {
  test::ScratchDir dir("scene_h5md");
  const Scene scene = ParseScene(test::WithHopperKind(R"(
[scene]
kind = "grains"
[gravity]
gravity_m_s2 = 2.0
[time]
step_s = 5e-7
duration_s = 2e-3
trajectory_interval_s = 2e-4
[[grain]]
x_mm = 0
y_mm = 0
vx_m_s = 0.3
[[grain]]
x_mm = 5
y_mm = 1
vy_m_s = 0.1
diameter_mm = 1.5
[[grain]]
x_mm = 10
y_mm = 0
omega_rad_s = 3
)"),
                                 "traj.toml");
  RunOptions options;
  options.trajectory_write_path = dir / "t.h5";
  options.trajectory_final_name = "t.h5";
  options.provenance = MakeProvenance();
  const RunResult r = RunScene(scene, options);
  ASSERT_EQ(r.status, ResultStatus::kCompleted);

  const hid_t f = H5Fopen((dir / "t.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  EXPECT_GT(H5Aexists_by_name(f, "/h5md", "version", H5P_DEFAULT), 0);
  EXPECT_GT(H5Aexists_by_name(f, "/h5md/author", "name", H5P_DEFAULT), 0);
  EXPECT_GT(H5Aexists_by_name(f, "/h5md/creator", "name", H5P_DEFAULT), 0);
  EXPECT_GT(H5Aexists_by_name(f, "/particles/all/box", "dimension", H5P_DEFAULT), 0);
  EXPECT_GT(H5Aexists_by_name(f, "/", "git_commit", H5P_DEFAULT), 0);  // provenance
  std::vector<hsize_t> dims;
  const std::vector<double> pos = test::ReadPlainDoubles(f, "/particles/all/position/value", &dims);
  ASSERT_EQ(dims.size(), 3u);
  EXPECT_EQ(dims[0], 11u);  // t = 0 and every 0.2 ms up to 2 ms
  EXPECT_EQ(dims[1], 3u);
  EXPECT_EQ(dims[2], 2u);
  const std::vector<double> time = test::ReadPlainDoubles(f, "/particles/all/position/time", &dims);
  ASSERT_EQ(time.size(), 11u);
  for (std::size_t k = 0; k < time.size(); ++k) EXPECT_NEAR(time[k], 2e-4 * k, 1e-3 * r.dt_s + 1e-12);
  const std::vector<double> radius = test::ReadPlainDoubles(f, "/particles/all/radius", &dims);
  EXPECT_DOUBLE_EQ(radius[1], 0.00075);
  // Frame 0: initial positions, rows by id.
  EXPECT_DOUBLE_EQ(pos[2 * 1 + 0], 0.005);
  EXPECT_DOUBLE_EQ(pos[2 * 1 + 1], 0.001);
  // Last frame = final state of the run.
  const std::size_t last = 10 * 3 * 2;
  const Particles& p = r.final_particles;
  for (std::size_t i = 0; i < p.size(); ++i) {
    EXPECT_DOUBLE_EQ(pos[last + 2 * p.id[i]], p.x_m[i]);
    EXPECT_DOUBLE_EQ(pos[last + 2 * p.id[i] + 1], p.y_m[i]);
  }
  const std::vector<double> vel = test::ReadPlainDoubles(f, "/particles/all/velocity/value", &dims);
  EXPECT_DOUBLE_EQ(vel[2 * 0], 0.3);
  // Free flight under g = 2 m/s² along −y: y(t) = y0 + v0 t − g t²/2 for grain 1.
  EXPECT_NEAR(pos[last + 2 * 1 + 1], 0.001 + 0.1 * 2e-3 - 0.5 * 2.0 * 4e-6, 1e-12);
  H5Fclose(f);
  EXPECT_NE(r.xdmf_text.find("t.h5:/particles/all/position/value"), std::string::npos);
  EXPECT_NE(r.xdmf_text.find("<Time Value=\"0.002\"/>"), std::string::npos);
}

TEST(SceneGrains, LatticeFillHasNoOverlapAndIsReproducible) {
  const Scene scene = ParseScene(test::WithHopperKind(R"(
[geometry]
outlet_mm = 10
baffle_length_d = 5
height_mm = 100
fill_height_mm = 60
[grains]
size_spread = 0.1
[fill]
lattice_gap = 0.05
jitter = 0.02
[run]
seed = 11
)"),
                                 "fill.toml");
  const std::vector<LatticeSite> a = LatticeFill(scene), b = LatticeFill(scene);
  ASSERT_EQ(static_cast<std::int64_t>(a.size()), HopperGrainCount(scene));
  Particles p;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].x_m, b[i].x_m);
    EXPECT_EQ(a[i].y_m, b[i].y_m);
    EXPECT_GE(a[i].x_m - a[i].radius_m, 0.0);
    EXPECT_LE(a[i].x_m + a[i].radius_m, scene.geometry.width_m);
    EXPECT_GE(a[i].y_m - a[i].radius_m, scene.geometry.baffle_height_m);
    p.Add(a[i].x_m, a[i].y_m, a[i].radius_m, 7800.0);
  }
  // Brute force over all pairs: gaps stay at least (lattice_gap − 2 jitter) d_max.
  double min_gap = 1e9;
  for (std::size_t i = 0; i < a.size(); ++i)
    for (std::size_t j = i + 1; j < a.size(); ++j)
      min_gap = std::min(min_gap, std::hypot(a[i].x_m - a[j].x_m, a[i].y_m - a[j].y_m) - a[i].radius_m - a[j].radius_m);
  EXPECT_GE(min_gap, 0.0);
  EXPECT_LE(MaxOverlap_m(p, HopperWalls(scene, true)), 0.0);  // nobody touches
  Scene other = scene;
  other.seed = 12;
  EXPECT_NE(LatticeFill(other)[0].x_m, a[0].x_m);
}

}  // namespace
}  // namespace hopper::sim
