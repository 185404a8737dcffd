// `hopper synth video` and `hopper track` end to end: a rendered clip is tracked and its flow
// rate compared with the exact rate; bad inputs exit 2 and leave nothing behind.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "core/h5.hpp"
#include "test_util.hpp"

namespace hopper::video {
namespace {

namespace fs = std::filesystem;
using hopper::test::RunHopper;

std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

class TrackCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new hopper::test::ScratchDir("video_cli");
    const auto r = RunHopper(fmt::format("--quiet synth video --out {} --frames 60 --width-px 200 --height-px 140 --seed {}",
                                         dir_->path().string(), hopper::test::Seed()));
    ASSERT_EQ(r.status, 0) << r.err;
  }
  static void TearDownTestSuite() { delete dir_; }
  static hopper::test::ScratchDir* dir_;
  std::string D(const std::string& f) const { return (*dir_) / f; }
};
hopper::test::ScratchDir* TrackCli::dir_ = nullptr;

TEST_F(TrackCli, TracksTheClipAndRecoversTheFlowRate) {
  const auto r = RunHopper(fmt::format("--quiet track {} --config {} --out {}", D("clip.mkv"), D("track.toml"), D("out/tracks.h5")));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("beads per frame"), std::string::npos);
  EXPECT_NE(r.out.find("frames/s processed"), std::string::npos);
  EXPECT_NE(r.out.find("frames/s end to end"), std::string::npos);
  const nlohmann::json j = nlohmann::json::parse(Slurp(D("out/tracks.json")));
  EXPECT_EQ(j["frames"], 60);
  // The end-to-end rate is the frames over the whole command's wall time, start-up included (no
  // speed is asserted, only that the figures are consistent).
  const double wall = j["wall_s"], startup = j["startup_s"];
  EXPECT_GE(startup, 0.0);
  EXPECT_GT(wall, startup);
  EXPECT_NEAR(j["frames_per_s_end_to_end"].get<double>(), 60.0 / wall, 1e-9 * 60.0 / wall);
  EXPECT_GT(j["cpu_s"].get<double>(), 0.0);
  EXPECT_TRUE(j.contains("provenance"));
  // Goodness of fit and partial beads are reported: a clean clip has (almost) nothing rejected,
  // and the beads cut by the border are tracked.
  EXPECT_LE(j["rejected_misfit"].get<double>(), 1e-3 * j["detections"].get<double>());
  EXPECT_GT(j["partial_detections"].get<std::int64_t>(), 100);
  EXPECT_NE(r.out.find("rejected (misfit)"), std::string::npos);
  H5File truth = H5File::OpenRead(D("truth.h5"));
  const double q_true = H5GetDoubleAttribute(truth.id(), "/", "flow_rate_grains_per_s");
  const double q = j["flow_rate"]["Q_grains_per_s"], se = j["flow_rate"]["Q_se_grains_per_s"];
  EXPECT_GT(se, 0.0);
  // Counting a finite clip: within 3 standard errors of the exact rate.
  EXPECT_NEAR(q, q_true, 3.0 * se) << "Q = " << q << " +- " << se;
  H5File out = H5File::OpenRead(D("out/tracks.h5"));
  EXPECT_TRUE(H5Exists(out.id(), "/fields/vy_m_s"));
  EXPECT_TRUE(H5Exists(out.id(), "/tracks/track_id"));
  EXPECT_TRUE(H5Exists(out.id(), "/tracks/partial"));
  EXPECT_TRUE(H5Exists(out.id(), "/tracks/misfit"));
  EXPECT_TRUE(H5Exists(out.id(), "/frames/rejected_misfit"));
  EXPECT_EQ(H5GetStringAttribute(out.id(), "/tracks/x_m", "unit"), "m");
  EXPECT_FALSE(H5GetStringAttribute(out.id(), "/", "config").empty());

  // The output exists now: without --force the command refuses and keeps it.
  const auto again = RunHopper(fmt::format("--quiet track {} --config {} --out {}", D("clip.mkv"), D("track.toml"), D("out/tracks.h5")));
  EXPECT_EQ(again.status, 2);
  EXPECT_NE(again.err.find("exists"), std::string::npos) << again.err;
}

TEST_F(TrackCli, BadInputsExitTwoAndWriteNothing) {
  const std::string config = Slurp(D("track.toml"));
  auto write_config = [&](const std::string& name, const std::string& from, const std::string& to) {
    std::string text = config;
    const auto pos = text.find(from);
    EXPECT_NE(pos, std::string::npos) << from;
    text.replace(pos, from.size(), to);
    std::ofstream(D(name)) << text;
    return D(name);
  };
  {
    std::ofstream(D("broken.mkv")) << "not a video";
    // The first quarter of the clip (the logger or the copy stopped mid-file).
    const std::string clip = Slurp(D("clip.mkv"));
    std::ofstream(D("truncated.mkv"), std::ios::binary) << clip.substr(0, clip.size() / 4);
  }
  // Empty frames (a blank, evenly lit image sequence): nothing to find.
  fs::create_directories(D("blank"));
  for (int f = 0; f < 3; ++f) cv::imwrite(D(fmt::format("blank/f{}.png", f)), cv::Mat(140, 200, CV_8UC1, cv::Scalar(190)));
  struct Case {
    std::string video, config, expect;
  };
  const std::vector<Case> cases = {
      {D("broken.mkv"), D("track.toml"), "cannot open as a video"},
      {D("missing.mkv"), D("track.toml"), "no such video"},
      {D("clip.mkv"), write_config("key.toml", "diameter_px = 12", "diameter_px = 12\ndiameter_mm = 2"), "diameter_mm"},
      {D("clip.mkv"), write_config("scale.toml", "mm_per_px = 0.16666", "mm_per_px = 1.6666"), "scale makes no sense"},
      {D("clip.mkv"), write_config("typo.toml", "memory_frames", "memory_frame"), "memory_frame"},
      {D("blank"), D("track.toml"), "the bead size matches nothing: 0 beads"},
      // A bead size that matches nothing names the size of what the frame shows (12 px beads).
      {D("clip.mkv"), write_config("small.toml", "bead_diameter_mm = 2\n\n[detect]\nlook = \"backlit\"\ndiameter_px = 12\n",
                                         "bead_diameter_mm = 1.1667\n\n[detect]\nlook = \"backlit\"\ndiameter_px = 7\n"), "the dark blobs of this frame are 1"},
      // A truncated file: today 2 frames and Q = 1000 +- 1000 grains/s with exit 0.
      {D("truncated.mkv"), D("track.toml"), "the file is truncated or damaged"},
      {D("clip.mkv"), write_config("fps.toml", "fps = 1000", "fps = -5"), "fps = -5"},
  };
  for (const Case& c : cases) {
    const std::string out = D("bad/tracks.h5");
    const auto r = RunHopper(fmt::format("--quiet track {} --config {} --out {}", c.video, c.config, out));
    EXPECT_EQ(r.status, 2) << c.config << ": " << r.err;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
    EXPECT_FALSE(fs::exists(D("bad/tracks.json")));
    if (fs::exists(D("bad")))
      for (const auto& e : fs::directory_iterator(D("bad"))) ADD_FAILURE() << "left behind: " << e.path();
  }
}

TEST_F(TrackCli, SynthRejectsBadOptions) {
  const auto r = RunHopper(fmt::format("--quiet synth video --out {} --look sideways", D("s2")));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("sideways"), std::string::npos);
  const auto r2 = RunHopper(fmt::format("--quiet synth video --out {} --bit-depth 16", D("s3")));
  EXPECT_EQ(r2.status, 2);
}

}  // namespace
}  // namespace hopper::video

namespace hopper::video {
namespace {

// The shipped clips (data_samples/video, README there): tracked with their own track.toml, the
// flow rate agrees with the exact rate stored in truth.h5 and every frame has its beads.
TEST(ShippedClips, TrackedFlowRateAgreesWithTheTruthFile) {
  hopper::test::ScratchDir dir("video_cli_samples");
  for (const std::string look : {"backlit", "frontlit"}) {
    const std::string base = hopper::test::SourceDir() + "/data_samples/video/" + look;
    const std::string out = dir / (look + ".h5");
    const auto r = RunHopper(fmt::format("--quiet track {}/clip.mkv --config {}/track.toml --out {}", base, base, out));
    ASSERT_EQ(r.status, 0) << r.err;
    const nlohmann::json j = nlohmann::json::parse(Slurp(dir / (look + ".json")));
    H5File truth = H5File::OpenRead(base + "/truth.h5");
    EXPECT_EQ(H5GetStringAttribute(truth.id(), "/", "look"), look);
    const double q_true = H5GetDoubleAttribute(truth.id(), "/", "flow_rate_grains_per_s");
    EXPECT_NEAR(j["flow_rate"]["Q_grains_per_s"].get<double>(), q_true, 3.0 * j["flow_rate"]["Q_se_grains_per_s"].get<double>()) << look;
    EXPECT_EQ(j["frames"], 200) << look;
    EXPECT_GT(j["beads_per_frame"].get<double>(), 80.0) << look;
  }
}

}  // namespace
}  // namespace hopper::video
