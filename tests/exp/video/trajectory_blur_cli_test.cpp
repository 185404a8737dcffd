// `hopper synth video --trajectory --exposure-s` end to end: a lattice of grains falling at a
// known constant velocity (written by sim::H5mdWriter; grains leaving at the bottom re-enter at
// the top, a jump the motion blur must not smear across the frame) is rendered with motion blur,
// tracked with `hopper track`, and the detections compared with the known mid-exposure
// positions, by the test's own matching (truth_compare.hpp) and by `hopper synth compare`.
// Zero exposure must give the unblurred clip exactly; bad exposures exit 2 and write nothing.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <filesystem>

#include "core/h5.hpp"
#include "core/provenance.hpp"
#include "sim/scene/h5md_writer.hpp"
#include "test_util.hpp"
#include "truth_compare.hpp"

namespace hopper::video {
namespace {

namespace fs = std::filesystem;
using hopper::test::RunHopper;

constexpr double kV_m_s = -0.25, kDt_s = 0.002, kPitch_m = 0.0022, kHeight_m = 0.030;
constexpr int kFrames = 24;

// Square lattice of pitch 2.2 mm in a 24 x 30 mm box falling at 0.25 m/s (3 px per frame at
// 1/6 mm/px); the lattice wraps onto itself after 14 rows.
double X0(int column) { return 0.0015 + kPitch_m * column; }
double Y(double y0, int k) {
  double y = y0 + kV_m_s * kDt_s * k;
  while (y < 0.0) y += 14 * kPitch_m;
  return y;
}

void WriteFallingLattice(const std::string& path, std::vector<double>* x0, std::vector<double>* y0) {
  for (double y = 0.0011; y < kHeight_m; y += kPitch_m)
    for (int c = 0; X0(c) < 0.0235; ++c) x0->push_back(X0(c)), y0->push_back(y);
  const std::size_t n = x0->size();
  sim::H5mdWriter w(path, "trajectory.h5", MakeProvenance(), std::vector<double>(n, 0.001), {0.024, kHeight_m});
  std::vector<double> x(n), y(n), vx(n, 0.0), vy(n, kV_m_s);
  for (int k = 0; k < kFrames; ++k) {
    for (std::size_t i = 0; i < n; ++i) x[i] = (*x0)[i], y[i] = Y((*y0)[i], k);
    w.WriteFrame(k, kDt_s * k, x, y, vx, vy);
  }
  w.Close();
}

TEST(SynthVideoTrajectoryBlurCli, BlurredClipIsTrackedAtMidExposure) {
  hopper::test::ScratchDir dir("video_traj_blur_cli");
  std::vector<double> x0, y0;
  WriteFallingLattice(dir / "trajectory.h5", &x0, &y0);
  const double s = 1e-3 / 6.0;
  for (const char* look : {"backlit", "frontlit"}) {
    const std::string out = dir / look;
    // 1.6 ms of a 2 ms interval: a streak of 2.4 px behind each 12 px bead.
    const auto r = RunHopper(fmt::format("--quiet synth video --trajectory {} --mm-per-px {} --look {} --exposure-s 0.0016 --out {}",
                                         dir / "trajectory.h5", 1.0 / 6.0, look, out));
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.out.find("exposure 0.0016 s in up to 5 instants"), std::string::npos) << r.out;  // 2.4 px / 0.5 px
    H5File truth = H5File::OpenRead(out + "/truth.h5");
    EXPECT_DOUBLE_EQ(H5GetDoubleAttribute(truth.id(), "/", "exposure_s"), 0.0016);
    // The truth is the stored (mid-exposure) position: frame 5, y down from the box top.
    const std::vector<std::int64_t> frame = H5ReadInts(truth.id(), "/truth/frame"), id = H5ReadInts(truth.id(), "/truth/id");
    const std::vector<double> ty = H5ReadDoubles(truth.id(), "/truth/y_px");
    int checked = 0;
    for (std::size_t j = 0; j < frame.size(); ++j)
      if (frame[j] == 5) {
        ASSERT_NEAR(ty[j], (kHeight_m - Y(y0[id[j]], 5)) / s, 1e-9);
        ++checked;
      }
    EXPECT_GT(checked, 100);
    const auto t = RunHopper(fmt::format("--quiet track {}/clip.mkv --config {}/track.toml --out {}/tracks.h5", out, out, out));
    ASSERT_EQ(t.status, 0) << t.err;
    const test::TruthComparison c = test::CompareTracksWithTruth(out + "/tracks.h5", out + "/truth.h5", 12.0, 3.0);
    EXPECT_EQ(c.frames, kFrames);
    EXPECT_GT(c.truth, kFrames * 60);
    EXPECT_EQ(c.matched, c.truth) << look;
    // Uniform motion: the streak is symmetric about the mid-exposure position, so the detector
    // stays as accurate as on the unblurred clip (0.1 px there, trajectory_cli_test).
    EXPECT_LT(c.rms_px, 0.1) << look;
    RecordProperty(fmt::format("rms_px_{}", look), std::to_string(c.rms_px));
    // hopper synth compare: the same numbers by the library's matching, and no false detection
    // (a wrapped grain smeared over the frame would leave some).
    const auto cmp = RunHopper(fmt::format("synth compare --truth {}/truth.h5 --tracks {}/tracks.h5", out, out));
    ASSERT_EQ(cmp.status, 0) << cmp.err;
    EXPECT_NE(cmp.out.find(fmt::format("found               {} (100.00 %", c.truth)), std::string::npos) << cmp.out;
    EXPECT_NE(cmp.out.find("false detections 0 of"), std::string::npos) << cmp.out;
    EXPECT_NE(cmp.out.find(fmt::format("RMS error           {:.4f} px", c.rms_px)), std::string::npos) << cmp.out;
  }
}

TEST(SynthVideoTrajectoryBlurCli, ZeroExposureIsTheUnblurredClip) {
  hopper::test::ScratchDir dir("video_traj_blur_zero");
  std::vector<double> x0, y0;
  WriteFallingLattice(dir / "trajectory.h5", &x0, &y0);
  const std::string base = fmt::format("--quiet synth video --trajectory {} --mm-per-px {} --codec png --frames 6", dir / "trajectory.h5",
                                       1.0 / 6.0);
  ASSERT_EQ(RunHopper(base + " --out " + dir / "plain").status, 0);
  ASSERT_EQ(RunHopper(base + " --exposure-s 0 --out " + dir / "zero").status, 0);
  ASSERT_EQ(RunHopper(base + " --exposure-s 0.001 --out " + dir / "blur").status, 0);
  int frames = 0;
  for (const auto& entry : fs::directory_iterator(dir / "plain/frames")) {
    const cv::Mat plain = cv::imread(entry.path().string(), cv::IMREAD_UNCHANGED);
    const cv::Mat zero = cv::imread((dir.path() / "zero/frames" / entry.path().filename()).string(), cv::IMREAD_UNCHANGED);
    const cv::Mat blur = cv::imread((dir.path() / "blur/frames" / entry.path().filename()).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(plain.empty());
    ASSERT_EQ(zero.size(), plain.size());
    EXPECT_EQ(cv::countNonZero(zero != plain), 0) << entry.path();
    EXPECT_GT(cv::countNonZero(blur != plain), 1000) << entry.path();  // the blur does change the frame
    ++frames;
  }
  EXPECT_EQ(frames, 6);
}

TEST(SynthVideoTrajectoryBlurCli, ReinjectedGrainIsNotSmearedAcrossTheFrame) {
  // One grain falling at 0.25 m/s leaves at the bottom between frames 2 and 3 and re-enters at
  // the top. With the same seed, pixels the grain never covers are identical with and without
  // blur; interpolating across the jump would drag it through the middle of the frame.
  hopper::test::ScratchDir dir("video_traj_blur_jump");
  {
    sim::H5mdWriter w(dir / "trajectory.h5", "trajectory.h5", MakeProvenance(), {0.001}, {0.024, kHeight_m});
    for (int k = 0; k < 6; ++k) {
      const double y = k < 3 ? 0.0035 - 0.0005 * k : 0.0285 - 0.0005 * (k - 3);
      w.WriteFrame(k, kDt_s * k, {0.012}, {y}, {0.0}, {kV_m_s});
    }
    w.Close();
  }
  const std::string base = fmt::format("--quiet synth video --trajectory {} --mm-per-px {} --codec png --bit-depth 16", dir / "trajectory.h5",
                                       1.0 / 6.0);
  ASSERT_EQ(RunHopper(base + " --out " + dir / "plain").status, 0);
  ASSERT_EQ(RunHopper(base + " --exposure-s 0.0016 --out " + dir / "blur").status, 0);
  // Rows imaging y = 8 .. 24 mm (the grain is within 4.5 mm of the bottom or the top).
  const cv::Rect band(0, 36, 145, 97);
  for (const char* name : {"frame_000002.png", "frame_000003.png"}) {
    const cv::Mat plain = cv::imread((dir.path() / "plain/frames" / name).string(), cv::IMREAD_UNCHANGED);
    const cv::Mat blur = cv::imread((dir.path() / "blur/frames" / name).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(plain.empty()) << name;
    ASSERT_EQ(plain.size(), cv::Size(145, 181));
    EXPECT_EQ(cv::countNonZero(plain(band) != blur(band)), 0) << name;
    EXPECT_GT(cv::countNonZero(plain != blur), 20) << name;  // the grain itself is blurred
  }
}

TEST(SynthVideoTrajectoryBlurCli, KinematicExposureSecondsIsTheFractionTimesTheFrameInterval) {
  hopper::test::ScratchDir dir("video_blur_kinematic");
  const std::string base = "--quiet synth video --codec png --frames 4 --width-px 96 --height-px 64 --fps 1000 --seed 5";
  ASSERT_EQ(RunHopper(base + " --exposure 0.5 --out " + dir / "fraction").status, 0);
  ASSERT_EQ(RunHopper(base + " --exposure-s 0.0005 --out " + dir / "seconds").status, 0);
  for (const auto& entry : fs::directory_iterator(dir / "fraction/frames")) {
    const cv::Mat a = cv::imread(entry.path().string(), cv::IMREAD_UNCHANGED);
    const cv::Mat b = cv::imread((dir.path() / "seconds/frames" / entry.path().filename()).string(), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(a.size(), b.size());
    double max_diff = 0.0;
    cv::minMaxLoc(cv::abs(a - b) + cv::abs(b - a), nullptr, &max_diff);
    EXPECT_LE(max_diff, 1.0) << entry.path();  // 0.0005 s x 1000 /s = 0.5 up to rounding of the instants
  }
}

TEST(SynthVideoTrajectoryBlurCli, BadExposuresExitTwoAndWriteNothing) {
  hopper::test::ScratchDir dir("video_traj_blur_bad");
  std::vector<double> x0, y0;
  WriteFallingLattice(dir / "trajectory.h5", &x0, &y0);
  {
    H5File f = H5File::Create(dir / "novelocity.h5");
    H5EnsureGroup(f.id(), "/h5md");
    H5WriteDoubles(f.id(), "/particles/all/position/value", {0.01, 0.01, 0.012, 0.01, 0.01, 0.0099, 0.012, 0.0099}, {2, 2, 2}, "m");
    H5WriteDoubles(f.id(), "/particles/all/position/time", {0.0, 0.002}, {2}, "s");
    H5WriteDoubles(f.id(), "/particles/all/radius", {1e-3, 1e-3}, {2}, "m");
    H5WriteDoubles(f.id(), "/particles/all/box/edges", {0.024, 0.030}, {2}, "m");
  }
  struct Case {
    std::string args, expect;
  };
  const std::string good = "--trajectory " + dir / "trajectory.h5" + " --mm-per-px 0.1667";
  const std::vector<Case> cases = {
      {good + " --exposure-s 0.0021", "--exposure-s = 0.0021 s violates 0 <= exposure_s <= 0.00"},
      {good + " --exposure-s -0.001", "--exposure-s = -0.001 s violates"},
      {good + " --exposure 0.5", "give the exposure time as --exposure-s"},
      {"--trajectory " + dir / "novelocity.h5" + " --mm-per-px 0.1667 --exposure-s 0.001", "--exposure-s needs the velocities"},
      {"--exposure 0.5 --exposure-s 0.0005", "not both"},
      {"--fps 1000 --exposure-s 0.002", "--exposure-s = 0.002 s violates 0 <= exposure_s <= 1 / fps = 0.001 s"},
  };
  for (const Case& c : cases) {
    const std::string out = dir / "bad";
    const auto r = RunHopper(fmt::format("--quiet synth video {} --out {}", c.args, out));
    EXPECT_EQ(r.status, 2) << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.args << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
  const auto r = RunHopper(fmt::format("synth compare --truth {} --tracks {}", dir / "missing.h5", dir / "trajectory.h5"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("missing.h5: no such file"), std::string::npos) << r.err;
  const auto r2 = RunHopper(fmt::format("synth compare --truth {} --tracks {}", dir / "trajectory.h5", dir / "trajectory.h5"));
  EXPECT_EQ(r2.status, 2);
  EXPECT_NE(r2.err.find("root attribute width_px is missing"), std::string::npos) << r2.err;
}

}  // namespace
}  // namespace hopper::video
