// The [detect] keys of track.toml that reach LocateOptions (exp/video/tracking.hpp): fit_sweeps
// read, defaulted and validated with the file, line, value and rule in the message.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include <string>

#include "core/config.hpp"
#include "core/error.hpp"
#include "exp/video/frame_source.hpp"
#include "exp/video/tracking.hpp"
#include "test_util.hpp"

namespace hopper::video {
namespace {

class TrackConfigDetect : public ::testing::Test {
 protected:
  void SetUp() override {
    const cv::Mat frame(40, 60, CV_8UC1, cv::Scalar(128));
    FrameSink sink(dir_ / "frames", "png", frame.size(), 100.0);
    sink.Write(frame);
  }
  TrackOptions Read(const std::string& detect_lines) {
    FrameSource source(dir_ / "frames");
    const std::string text = "[video]\nfps = 500\n[scale]\nmm_per_px = 0.1667\n[detect]\ndiameter_px = 12\n" + detect_lines;
    return ReadTrackOptions(ConfigFile::FromString(text, "t.toml"), source);
  }
  hopper::test::ScratchDir dir_{"video_track_config"};
};

TEST_F(TrackConfigDetect, FitSweepsDefaultsToLocateOptionsAndIsRead) {
  EXPECT_EQ(Read("").locate.fit_sweeps, LocateOptions().fit_sweeps);
  EXPECT_EQ(Read("fit_sweeps = 2\n").locate.fit_sweeps, 2);
  EXPECT_EQ(Read("fit_sweeps = 10\n").locate.fit_sweeps, 10);
}

TEST_F(TrackConfigDetect, FitSweepsOutOfRangeOrNotAnIntegerIsAnInputError) {
  for (const std::string bad : {"0", "11", "-1", "99999999999"}) {
    try {
      Read("fit_sweeps = " + bad + "\n");
      FAIL() << "no error for fit_sweeps = " << bad;
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("t.toml"), std::string::npos) << what;
      EXPECT_NE(what.find("fit_sweeps = " + bad), std::string::npos) << what;
      EXPECT_NE(what.find("1 <= fit_sweeps <= 10"), std::string::npos) << what;
    }
  }
  EXPECT_THROW(Read("fit_sweeps = 1.5\n"), InputError);
  EXPECT_THROW(Read("fit_sweeps = \"two\"\n"), InputError);
}

}  // namespace
}  // namespace hopper::video
