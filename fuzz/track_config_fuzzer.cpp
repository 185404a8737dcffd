// libFuzzer harness: the tracking configuration (`hopper track --config`), read against a real
// 96x64 frame written once with OpenCV, as ReadTrackOptions validates sizes and scales.
#include <opencv2/imgcodecs.hpp>

#include "core/config.hpp"
#include "exp/video/frame_source.hpp"
#include "exp/video/tracking.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace hopper;
  fuzz::Silence();
  static const std::string frame_path = [] {
    const std::string p = fuzz::ScratchPath("frame.png");
    cv::imwrite(p, cv::Mat(64, 96, CV_8UC1, cv::Scalar(128)));
    return p;
  }();
  static video::FrameSource source(frame_path);
  const std::string config_name = fuzz::ScratchPath("track.toml");  // masks resolve beside it
  fuzz::Expect([&] {
    const ConfigFile config = ConfigFile::FromString(fuzz::AsText(data, size), config_name);
    video::ReadTrackOptions(config, source);
  });
  return 0;
}
