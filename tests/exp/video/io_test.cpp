// Frame input/output and the HDF5 writers: lossless FFV1 and 16-bit PNG round trips, MJPG as
// the lossy option, clear errors for unreadable inputs, block-appended columns read back.
#include <gtest/gtest.h>

#include <fstream>
#include <random>

#include "core/error.hpp"
#include "core/h5.hpp"
#include "exp/video/frame_source.hpp"
#include "exp/video/synthetic.hpp"
#include "exp/video/track_io.hpp"
#include "test_util.hpp"

namespace hopper::video {
namespace {

std::vector<cv::Mat> Frames(int n, int depth) {
  KinematicOptions k;
  k.width_px = 96;
  k.height_px = 64;
  KinematicFlow flow(k, hopper::test::Seed());
  RenderOptions r;
  r.bit_depth = depth;
  std::mt19937_64 rng(4);
  std::vector<cv::Mat> out;
  for (int f = 0; f < n; ++f) out.push_back(Render(flow, f, r, rng));
  return out;
}

TEST(FrameIo, Ffv1RoundTripIsLossless) {
  hopper::test::ScratchDir dir("video_io_ffv1");
  const auto frames = Frames(6, 8);
  {
    FrameSink sink(dir / "clip.mkv", "ffv1", frames[0].size(), 1000.0);
    for (const auto& f : frames) sink.Write(f);
    sink.Close();
  }
  FrameSource source(dir / "clip.mkv");
  EXPECT_EQ(source.size(), frames[0].size());
  EXPECT_NEAR(source.container_fps(), 1000.0, 1e-6);
  cv::Mat f;
  int n = 0;
  while (source.Read(&f)) {
    ASSERT_LT(n, 6);
    ASSERT_EQ(f.type(), CV_8UC1);
    EXPECT_EQ(cv::norm(f, frames[n], cv::NORM_INF), 0.0) << "frame " << n;
    ++n;
  }
  EXPECT_EQ(n, 6);
}

TEST(FrameIo, SixteenBitPngSequenceRoundTrip) {
  hopper::test::ScratchDir dir("video_io_png");
  const auto frames = Frames(3, 16);
  FrameSink sink(dir / "frames", "png", frames[0].size(), 500.0);
  for (const auto& f : frames) sink.Write(f);
  FrameSource source(dir / "frames");
  EXPECT_EQ(source.frame_count(), 3);
  cv::Mat f;
  for (int n = 0; n < 3; ++n) {
    ASSERT_TRUE(source.Read(&f));
    ASSERT_EQ(f.type(), CV_16UC1);
    EXPECT_EQ(cv::norm(f, frames[n], cv::NORM_INF), 0.0);
  }
  EXPECT_FALSE(source.Read(&f));
}

TEST(FrameIo, MjpgIsLossyButClose) {
  hopper::test::ScratchDir dir("video_io_mjpg");
  const auto frames = Frames(3, 8);
  {
    FrameSink sink(dir / "clip.avi", "mjpg", frames[0].size(), 1000.0);
    for (const auto& f : frames) sink.Write(f);
  }
  FrameSource source(dir / "clip.avi");
  cv::Mat f;
  ASSERT_TRUE(source.Read(&f));
  const double diff = cv::norm(f, frames[0], cv::NORM_L1) / f.total();
  EXPECT_GT(diff, 0.0);
  EXPECT_LT(diff, 10.0);
}

TEST(FrameIo, UnreadableInputsAreInputErrors) {
  hopper::test::ScratchDir dir("video_io_bad");
  EXPECT_THROW(FrameSource(dir / "missing.mkv"), InputError);
  {
    std::ofstream(dir / "text.mkv") << "this is not a video\n";
  }
  try {
    FrameSource s(dir / "text.mkv");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("text.mkv"), std::string::npos) << e.what();
  }
  std::filesystem::create_directories(dir / "empty");
  EXPECT_THROW(FrameSource(dir / "empty"), InputError);
  EXPECT_THROW(FrameSink(dir / "x.mkv", "h265", cv::Size(10, 10), 10.0), InputError);
}

TEST(TrackIo, ColumnsAreAppendedInBlocksAndReadBack) {
  hopper::test::ScratchDir dir("video_io_h5");
  {
    H5File f = H5File::Create(dir / "t.h5");
    TrackWriter w(f.id());
    for (int frame = 0; frame < 3; ++frame) {
      TrackRows r;
      r.frame = frame;
      r.time_s = frame * 1e-3;
      for (int i = 0; i <= frame; ++i) {
        r.track_id.push_back(i);
        r.x_px.push_back(i + 0.25);
        r.y_px.push_back(frame);
        r.x_m.push_back(i);
        r.y_m.push_back(frame);
        r.vx_m_s.push_back(0.1);
        r.vy_m_s.push_back(-0.1);
        r.confidence.push_back(1.0);
      }
      w.Write(r);
    }
    EXPECT_EQ(w.rows(), 6);
  }
  H5File f = H5File::OpenRead(dir / "t.h5");
  EXPECT_EQ(H5ReadInts(f.id(), "/tracks/frame"), (std::vector<std::int64_t>{0, 1, 1, 2, 2, 2}));
  EXPECT_EQ(H5ReadDoubles(f.id(), "/tracks/x_px"), (std::vector<double>{0.25, 0.25, 1.25, 0.25, 1.25, 2.25}));
  EXPECT_EQ(H5ReadInts(f.id(), "/frames/detections"), (std::vector<std::int64_t>{1, 2, 3}));
  EXPECT_EQ(H5GetStringAttribute(f.id(), "/tracks/vy_m_s", "unit"), "m/s");
}

}  // namespace
}  // namespace hopper::video

#include "core/config.hpp"
#include "exp/video/tracking.hpp"

namespace hopper::video {
namespace {

TEST(TrackConfig, ScaleFromTwoMarkedPointsAndChecks) {
  hopper::test::ScratchDir dir("video_io_config");
  const auto frames = Frames(1, 8);
  FrameSink sink(dir / "frames", "png", frames[0].size(), 100.0);
  sink.Write(frames[0]);
  FrameSource source(dir / "frames");
  // Two walls 78 mm apart marked 468 px apart: 1/6 mm per px; bead 12 px = 2 mm.
  const std::string base = "[video]\nfps = 500\n[detect]\ndiameter_px = 12\n[scale]\n";
  const TrackOptions o = ReadTrackOptions(
      ConfigFile::FromString(base + "points_px = [10, 40, 478, 40]\ndistance_mm = 78\n", "t.toml"), source);
  EXPECT_NEAR(o.scale.m_per_px, 78e-3 / 468.0, 1e-15);
  EXPECT_EQ(o.scale.fps, 500.0);
  EXPECT_EQ(o.scale.origin_y_px, frames[0].rows - 1.0);
  try {
    ReadTrackOptions(ConfigFile::FromString(base + "mm_per_px = 1.0\n", "t.toml"), source);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("scale makes no sense"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadTrackOptions(ConfigFile::FromString(base, "t.toml"), source), InputError);  // no scale at all
  // An image sequence stores no frame rate: fps is then required.
  EXPECT_THROW(ReadTrackOptions(ConfigFile::FromString("[detect]\ndiameter_px = 12\n[scale]\nmm_per_px = 0.1667\n", "t.toml"), source),
               InputError);
}

}  // namespace
}  // namespace hopper::video
