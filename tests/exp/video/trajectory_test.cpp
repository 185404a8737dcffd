// Rendering DEM trajectories (exp/video/trajectory_source.hpp, `hopper synth video --trajectory`):
// an H5MD file with known grain positions is written by the simulation's own writer
// (sim::H5mdWriter), read back frame by frame, mapped to pixels, rendered in both looks and
// detected; the detections must recover the known positions (analytic mapping x_px = x / s,
// y_px = (y_0 - y) / s). Bad inputs must be rejected with the file and dataset named.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/provenance.hpp"
#include "exp/video/locate.hpp"
#include "exp/video/trajectory_source.hpp"
#include "sim/scene/h5md_writer.hpp"
#include "test_util.hpp"
#include "video_test_util.hpp"

namespace hopper::video {
namespace {

namespace fs = std::filesystem;

constexpr double kWidth_m = 0.030, kHeight_m = 0.040, kRadius_m = 0.001, kDt_s = 0.002, kVy_m_s = -0.05;
constexpr double kMmPerPx = 1.0 / 6.0;  // d = 12 px

// A triangular packing of spacing 2.1 mm with random offsets, falling at kVy_m_s (exact in time).
struct KnownTrajectory {
  std::vector<double> x0_m, y0_m;
  double X(std::size_t i, int) const { return x0_m[i]; }
  double Y(std::size_t i, int k) const { return y0_m[i] + kVy_m_s * kDt_s * k; }
};

KnownTrajectory WriteTrajectory(const std::string& path, int frames, std::uint64_t seed) {
  KnownTrajectory t;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-3e-5, 3e-5);
  const double s = 0.0021, row = s * std::sqrt(3.0) / 2.0;
  for (int r = 0; 0.002 + r * row < kHeight_m - 0.002; ++r)
    for (double x = 0.0015 + (r & 1) * 0.5 * s; x < kWidth_m - 0.0015; x += s) {
      t.x0_m.push_back(x + jitter(rng));
      t.y0_m.push_back(0.002 + r * row + jitter(rng));
    }
  const std::size_t n = t.x0_m.size();
  sim::H5mdWriter w(path, fs::path(path).filename().string(), MakeProvenance(), std::vector<double>(n, kRadius_m), {kWidth_m, kHeight_m});
  std::vector<double> x(n), y(n), vx(n, 0.0), vy(n, kVy_m_s);
  for (int k = 0; k < frames; ++k) {
    for (std::size_t i = 0; i < n; ++i) x[i] = t.X(i, k), y[i] = t.Y(i, k);
    w.WriteFrame(100 * k, 0.5 + kDt_s * k, x, y, vx, vy);
  }
  w.Close();
  return t;
}

TEST(TrajectorySource, ReadsFramesMapsToPixelsAndDetectionRecoversThem) {
  hopper::test::ScratchDir dir("video_traj");
  const std::string path = dir / "trajectory.h5";
  const KnownTrajectory known = WriteTrajectory(path, 4, hopper::test::Seed());
  const TrajectorySource traj(path);
  ASSERT_EQ(traj.frames(), 4);
  ASSERT_EQ(traj.grains(), known.x0_m.size());
  EXPECT_NEAR(traj.MedianInterval_s(), kDt_s, 1e-12);
  ASSERT_EQ(traj.box_m().size(), 2u);
  EXPECT_TRUE(traj.has_velocity());

  const PixelMapping map{kMmPerPx, 0.0, kHeight_m};
  const double s = kMmPerPx * 1e-3;
  const cv::Size size(static_cast<int>(std::ceil(kWidth_m / s)) + 1, static_cast<int>(std::ceil(kHeight_m / s)) + 1);
  for (const Look look : {Look::kBackLit, Look::kFrontLit}) {
    RenderOptions r;
    r.look = look;
    if (look == Look::kFrontLit) r.background_level = 40.0;
    LocateOptions lo;
    lo.look = look;
    lo.diameter_px = 12.0;
    std::mt19937_64 rng(hopper::test::Seed() + 3);
    for (int k = 0; k < traj.frames(); ++k) {
      const TrajectoryFrame f = traj.Read(k);
      EXPECT_DOUBLE_EQ(f.time_s, 0.5 + kDt_s * k);
      std::vector<double> d_px;
      const TruthFrame truth = ToPixels(f, traj.radius_m(), map, kDt_s, size, &d_px);
      ASSERT_EQ(truth.size(), known.x0_m.size());  // every grain is inside this view
      for (std::size_t j = 0; j < truth.size(); ++j) {
        const std::size_t i = static_cast<std::size_t>(truth.id[j]);
        ASSERT_NEAR(truth.x_px[j], known.X(i, k) / s, 1e-9);
        ASSERT_NEAR(truth.y_px[j], (kHeight_m - known.Y(i, k)) / s, 1e-9);
        ASSERT_NEAR(truth.vy_px_frame[j], -kVy_m_s * kDt_s / s, 1e-9);  // 0.6 px/frame downward
        ASSERT_NEAR(d_px[j], 12.0, 1e-9);
      }
      const cv::Mat frame = RenderPositions(truth.x_px, truth.y_px, d_px, size, r, rng);
      const Detections det = Locate(frame, lo);
      const test::MatchStats m = test::Match(truth, det, size, 12.0, 3.0);
      EXPECT_EQ(m.matched, m.truth) << ToString(look) << " frame " << k;
      EXPECT_GT(m.truth, 150);
      EXPECT_EQ(m.matched_detections, m.detected) << ToString(look) << " frame " << k;
      // Triangular packing with 5 % gaps: six close neighbours per bead. The requirement of the
      // issue (0.1 px) for both looks; back-lit measures ~0.035 px (all beads fitted with their
      // neighbours modelled), front-lit ~0.03 px (spot centroid on the frame itself; 0.08 px when
      // it was taken on I / B, whose envelope B is tilted across the beads near empty areas).
      EXPECT_LT(m.rms_px, 0.1) << ToString(look) << " frame " << k;
      RecordProperty(fmt::format("rms_px_{}_{}", ToString(look), k), std::to_string(m.rms_px));
      std::fprintf(stderr, "%s frame %d: %ld/%ld found, rms %.4f px, mean (%.4f, %.4f) px\n", ToString(look), k,
                   static_cast<long>(m.matched), static_cast<long>(m.truth), m.rms_px, m.mean_dx_px, m.mean_dy_px);
    }
  }
}

TEST(TrajectorySource, PartOfTheBoxInViewKeepsOnlyTheGrainsInside) {
  hopper::test::ScratchDir dir("video_traj_view");
  const std::string path = dir / "trajectory.h5";
  const KnownTrajectory known = WriteTrajectory(path, 2, hopper::test::Seed());
  const TrajectorySource traj(path);
  // A 60 x 60 px window whose top-left pixel centre images (10 mm, 20 mm).
  const PixelMapping map{kMmPerPx, 0.010, 0.020};
  std::vector<double> d_px;
  const TruthFrame t = ToPixels(traj.Read(1), traj.radius_m(), map, kDt_s, cv::Size(60, 60), &d_px);
  std::size_t expected = 0;
  const double s = kMmPerPx * 1e-3;
  for (std::size_t i = 0; i < known.x0_m.size(); ++i) {
    const double x = (known.X(i, 1) - 0.010) / s, y = (0.020 - known.Y(i, 1)) / s;
    if (x >= -12 && x <= 59 + 12 && y >= -12 && y <= 59 + 12) ++expected;
  }
  EXPECT_EQ(t.size(), expected);
  EXPECT_GT(t.size(), 10u);
  std::string why;
  EXPECT_FALSE((PixelMapping{-1.0, 0.0, 0.0}).Validate(&why));
  EXPECT_NE(why.find("mm_per_px = -1"), std::string::npos) << why;
}

TEST(TrajectorySource, BadFilesNameTheFileAndDataset) {
  hopper::test::ScratchDir dir("video_traj_bad");
  auto expect_error = [](const std::string& path, const std::string& needle) {
    try {
      TrajectorySource t(path);
      ADD_FAILURE() << path << ": no error";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(fs::path(path).filename().string()), std::string::npos) << e.what();
    }
  };
  expect_error(dir / "missing.h5", "missing.h5");
  {
    H5File f = H5File::Create(dir / "plain.h5");
    H5WriteDoubles(f.id(), "/x", {1.0}, {1}, "m");
  }
  expect_error(dir / "plain.h5", "not an H5MD");
  {
    H5File f = H5File::Create(dir / "noradius.h5");
    H5EnsureGroup(f.id(), "/h5md");
    H5WriteDoubles(f.id(), "/particles/all/position/value", std::vector<double>(2 * 3 * 2, 0.0), {2, 3, 2}, "m");
    H5WriteDoubles(f.id(), "/particles/all/position/time", {0.0, 0.1}, {2}, "s");
  }
  expect_error(dir / "noradius.h5", "/particles/all/radius is missing");
  {
    H5File f = H5File::Create(dir / "shape.h5");
    H5EnsureGroup(f.id(), "/h5md");
    H5WriteDoubles(f.id(), "/particles/all/position/value", std::vector<double>(2 * 3, 0.0), {2, 3}, "m");
    H5WriteDoubles(f.id(), "/particles/all/position/time", {0.0, 0.1}, {2}, "s");
    H5WriteDoubles(f.id(), "/particles/all/radius", {1e-3, 1e-3, 1e-3}, {3}, "m");
  }
  expect_error(dir / "shape.h5", "has shape (2, 3)");
  {
    H5File f = H5File::Create(dir / "time.h5");
    H5EnsureGroup(f.id(), "/h5md");
    H5WriteDoubles(f.id(), "/particles/all/position/value", std::vector<double>(2 * 3 * 2, 0.0), {2, 3, 2}, "m");
    H5WriteDoubles(f.id(), "/particles/all/position/time", {0.1, 0.1}, {2}, "s");
    H5WriteDoubles(f.id(), "/particles/all/radius", {1e-3, 1e-3, 1e-3}, {3}, "m");
  }
  expect_error(dir / "time.h5", "/particles/all/position/time[1] = 0.1 s is not after");
  // Units are checked as for a scene's grains_file (core/h5md.hpp): a length in mm, a velocity
  // without its unit attribute.
  const auto write_units = [&](const std::string& name, const std::string& position_unit, const std::string& velocity_unit) {
    H5File f = H5File::Create(dir / name);
    H5EnsureGroup(f.id(), "/h5md");
    H5WriteDoubles(f.id(), "/particles/all/position/value", std::vector<double>(2 * 3 * 2, 0.0), {2, 3, 2}, position_unit);
    H5WriteDoubles(f.id(), "/particles/all/velocity/value", std::vector<double>(2 * 3 * 2, 0.0), {2, 3, 2}, velocity_unit);
    H5WriteDoubles(f.id(), "/particles/all/position/time", {0.0, 0.1}, {2}, "s");
    H5WriteDoubles(f.id(), "/particles/all/radius", {1e-3, 1e-3, 1e-3}, {3}, "m");
  };
  write_units("mm.h5", "mm", "m s-1");
  expect_error(dir / "mm.h5", "mm.h5: dataset /particles/all/position/value has unit = \"mm\"; expected \"m\" (SI)");
  write_units("nounit.h5", "m", "");
  expect_error(dir / "nounit.h5",
               "nounit.h5: dataset /particles/all/velocity/value has no \"unit\" attribute; expected \"m s-1\" or \"m/s\" (SI)");
  write_units("good.h5", "m", "m/s");
  EXPECT_NO_THROW(TrajectorySource t(dir / "good.h5"));
}

}  // namespace
}  // namespace hopper::video
