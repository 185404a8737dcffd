// The keys of track.toml that reach LocateOptions and the input (exp/video/tracking.hpp):
// fit_sweeps and the goodness-of-fit / partial-bead keys read, defaulted and validated with the
// file, line, value and rule in the message; the mask conventions (mask_keep / mask_exclude) and
// their check; frames of another size than [video] width_px / height_px; a file pattern that
// leaves a mask out of an image folder.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <fstream>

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
  TrackOptions Read(const std::string& detect_lines, const std::string& video_lines = "", const std::string& input = "frames") {
    FrameSource source(dir_ / input);
    const std::string text =
        "[video]\nfps = 500\n" + video_lines + "[scale]\nmm_per_px = 0.1667\n[detect]\ndiameter_px = 12\n" + detect_lines;
    return ReadTrackOptions(ConfigFile::FromString(text, dir_ / "t.toml"), source);
  }
  // An InputError whose message holds every one of `parts`.
  void ExpectError(const std::string& detect_lines, const std::vector<std::string>& parts, const std::string& video_lines = "",
                   const std::string& input = "frames") {
    try {
      Read(detect_lines, video_lines, input);
      ADD_FAILURE() << "no error for " << detect_lines << video_lines;
    } catch (const InputError& e) {
      for (const std::string& p : parts) EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what() << "\nmissing: " << p;
    }
  }
  void WriteMask(const std::string& name, int kept_columns) {
    cv::Mat m(40, 60, CV_8UC1, cv::Scalar(0));
    m(cv::Rect(0, 0, kept_columns, 40)).setTo(255);
    cv::imwrite(dir_ / name, m);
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

TEST_F(TrackConfigDetect, GoodnessOfFitAndPartialBeadKeys) {
  const TrackOptions defaults = Read("");
  EXPECT_EQ(defaults.locate.max_misfit, LocateOptions().max_misfit);
  EXPECT_GT(defaults.locate.max_misfit, 0.0) << "the cut is on by default";
  EXPECT_EQ(defaults.locate.min_visible, LocateOptions().min_visible);
  const TrackOptions set = Read("max_misfit = 0.3\nmisfit_factor = 4\nmin_visible = 0.8\n");
  EXPECT_EQ(set.locate.max_misfit, 0.3);
  EXPECT_EQ(set.locate.misfit_factor, 4.0);
  EXPECT_EQ(set.locate.min_visible, 0.8);
  EXPECT_EQ(Read("max_misfit = 0\n").locate.max_misfit, 0.0);
  ExpectError("max_misfit = -1\n", {"t.toml:7", "max_misfit = -1", "0 <= max_misfit <= 10"});
  ExpectError("min_visible = 0\n", {"t.toml:7", "min_visible = 0", "0 < min_visible <= 1"});
  ExpectError("misfit_factor = 0.5\n", {"misfit_factor = 0.5", "1 <= misfit_factor <= 100"});
  // Partial beads may have their centre outside the frame: their tracks must not end there.
  EXPECT_LT(defaults.link.bounds_px.x, 0.0);
}

TEST_F(TrackConfigDetect, MaskConventionIsStatedAndChecked) {
  WriteMask("keep_left.png", 20);  // keeps a third of the frame
  const TrackOptions keep = Read("mask_keep = \"keep_left.png\"\n");
  EXPECT_EQ(keep.locate.mask.at<std::uint8_t>(10, 5), 255);
  EXPECT_EQ(keep.locate.mask.at<std::uint8_t>(10, 50), 0);
  const TrackOptions exclude = Read("mask_exclude = \"keep_left.png\"\n");
  EXPECT_EQ(exclude.locate.mask.at<std::uint8_t>(10, 5), 0);
  EXPECT_EQ(exclude.locate.mask.at<std::uint8_t>(10, 50), 255);
  // The old key does not say which convention it follows.
  ExpectError("mask = \"keep_left.png\"\n", {"t.toml:7", "mask_keep", "mask_exclude"});
  ExpectError("mask_keep = \"keep_left.png\"\nmask_exclude = \"keep_left.png\"\n", {"not both"});
  // A mask that keeps almost nothing names the mask, what it keeps and the other convention.
  WriteMask("nearly_all_set.png", 59);  // one column of 60 left at 0
  ExpectError("mask_exclude = \"nearly_all_set.png\"\n", {"t.toml:7", "nearly_all_set.png", "keeps 1.67 %", "mask_keep"});
  EXPECT_NO_THROW(Read("mask_keep = \"nearly_all_set.png\"\n"));
  ExpectError("mask_keep = \"missing.png\"\n", {"missing.png", "cannot read"});
}

TEST_F(TrackConfigDetect, FramesOfAnotherSizeThanTheConfigAreAnError) {
  EXPECT_NO_THROW(Read("", "width_px = 60\nheight_px = 40\n"));
  ExpectError("", {"t.toml:3", "width_px = 64", "60x40 px"}, "width_px = 64\n");
  ExpectError("", {"height_px = 48", "60x40 px"}, "height_px = 48\n");
}

TEST_F(TrackConfigDetect, FramePatternLeavesTheMaskOutOfTheFolder) {
  // A folder of frames with the mask saved beside them: read as a folder, the mask is a frame.
  const cv::Mat frame(40, 60, CV_8UC1, cv::Scalar(128));
  std::filesystem::create_directories(dir_ / "shots");
  for (int i = 0; i < 3; ++i) cv::imwrite(dir_ / ("shots/img_" + std::to_string(i) + ".tif"), frame);
  WriteMask("shots/mask.tif", 30);
  EXPECT_EQ(FrameSource(dir_ / "shots").frame_count(), 4);
  ExpectError("mask_keep = \"shots/mask.tif\"\n", {"mask.tif", "is one of the frames", "*.tif"}, "", "shots");
  // With a pattern only the frames are read.
  FrameSource pattern(dir_ / "shots/img_*.tif");
  EXPECT_EQ(pattern.frame_count(), 3);
  EXPECT_NO_THROW(Read("mask_keep = \"shots/mask.tif\"\n", "", "shots/img_*.tif"));
  EXPECT_THROW(FrameSource(dir_ / "shots/none_*.tif"), InputError);
  // [video] frames names the input, relative to the configuration file.
  const ConfigFile config = ConfigFile::FromString("[video]\nframes = \"shots/img_*.tif\"\n", dir_ / "t.toml");
  EXPECT_EQ(VideoFromConfig(config), dir_ / "shots/img_*.tif");
}

}  // namespace
}  // namespace hopper::video
