// `hopper track` on the shipped bidisperse clip (data_samples/video/bidisperse: large opaque and
// small glass beads, truth in truth.h5) as a user runs it: per population, recall and precision
// >= 99.5 % and RMS <= 0.1 px against the truth (a true bead counts as found only by a detection
// labelled with its own population), the flow rate of each population within 3 se of its true
// rate, and the tracks.json / tracks.h5 population outputs. Writes an overlay of frame 12 (opaque:
// red, glass: green circles of the population's diameter) to the scratch folder, and to
// $HOPPER_OVERLAY_OUT when set, for a look.
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <fstream>
#include <map>
#include <sstream>

#include "core/h5.hpp"
#include "exp/video/frame_source.hpp"
#include "exp/video/synthetic.hpp"
#include "test_util.hpp"

namespace hopper::video {
namespace {

using hopper::test::RunHopper;

std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Rows of a /truth or /tracks group by frame, for one population.
std::map<std::int64_t, TruthFrame> ByFrame(const H5File& f, const std::string& group, std::int64_t population) {
  const std::vector<std::int64_t> frame = H5ReadInts(f.id(), group + "/frame"), label = H5ReadInts(f.id(), group + "/population");
  const std::vector<double> x = H5ReadDoubles(f.id(), group + "/x_px"), y = H5ReadDoubles(f.id(), group + "/y_px");
  std::map<std::int64_t, TruthFrame> out;
  for (std::size_t i = 0; i < frame.size(); ++i) {
    TruthFrame& t = out[frame[i]];
    t.frame = frame[i];
    if (label[i] != population) continue;
    t.id.push_back(static_cast<std::int64_t>(i));
    t.x_px.push_back(x[i]);
    t.y_px.push_back(y[i]);
  }
  return out;
}

TEST(ShippedBidisperseClip, EveryPopulationFoundWithItsLabel) {
  hopper::test::ScratchDir dir("video_population_cli");
  const std::string base = hopper::test::SourceDir() + "/data_samples/video/bidisperse";
  const std::string out = dir / "tracks.h5";
  const auto r = RunHopper(fmt::format("--quiet track {}/clip.mkv --config {}/track.toml --out {}", base, base, out));
  ASSERT_EQ(r.status, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(Slurp(dir / "tracks.json"));
  ASSERT_EQ(j["populations"].size(), 2u);
  H5File truth = H5File::OpenRead(base + "/truth.h5"), tracks = H5File::OpenRead(out);
  EXPECT_EQ(H5GetStringAttribute(tracks.id(), "/tracks/population", "names"), "large,small");
  const cv::Size size(static_cast<int>(H5GetDoubleAttribute(truth.id(), "/", "width_px")),
                      static_cast<int>(H5GetDoubleAttribute(truth.id(), "/", "height_px")));
  const char* names[2] = {"large", "small"};
  std::map<std::int64_t, TruthFrame> detected[2];
  for (int p = 0; p < 2; ++p) {
    SCOPED_TRACE(names[p]);
    const nlohmann::json& pj = j["populations"][p];
    EXPECT_EQ(pj["name"], names[p]);
    const std::string group = std::string("/populations/") + names[p];
    const double d = H5GetDoubleAttribute(truth.id(), group, "diameter_px");
    const auto t = ByFrame(truth, "/truth", p);
    detected[p] = ByFrame(tracks, "/tracks", p);
    TruthMatch m;
    for (const auto& [frame, beads] : t) {
      const TruthFrame& det = detected[p][frame];
      m.Add(MatchToTruth(beads, det.x_px, det.y_px, size, 12.0, 0.25 * d));
    }
    ASSERT_GT(m.truth, 500);
    const double recall = static_cast<double>(m.matched) / m.truth;
    const double precision = static_cast<double>(m.detections - m.unmatched_detections) / m.detections;
    EXPECT_GE(recall, 0.995) << m.matched << " of " << m.truth;
    EXPECT_GE(precision, 0.995) << m.unmatched_detections << " false of " << m.detections;
    EXPECT_LE(m.rms_px(), 0.1);
    RecordProperty(std::string(names[p]) + "_recall", std::to_string(recall));
    RecordProperty(std::string(names[p]) + "_rms_px", std::to_string(m.rms_px()));
    const double q_true = H5GetDoubleAttribute(truth.id(), group, "flow_rate_grains_per_s");
    const nlohmann::json& flow = pj["flow_rate"];
    EXPECT_NEAR(flow["Q_grains_per_s"].get<double>(), q_true, 3.0 * flow["Q_se_grains_per_s"].get<double>());
    EXPECT_TRUE(H5Exists(tracks.id(), group + "/fields/vy_m_s"));
  }
  // Overlay of frame 12 for a look.
  FrameSource source(base + "/clip.mkv");
  cv::Mat frame;
  for (int f = 0; f <= 12; ++f) ASSERT_TRUE(source.Read(&frame));
  cv::Mat colour;
  cv::cvtColor(frame, colour, cv::COLOR_GRAY2BGR);
  cv::resize(colour, colour, cv::Size(), 4.0, 4.0, cv::INTER_NEAREST);
  for (int p = 0; p < 2; ++p) {
    const TruthFrame& det = detected[p][12];
    for (std::size_t i = 0; i < det.size(); ++i)
      cv::circle(colour, cv::Point2d(4.0 * det.x_px[i] + 1.5, 4.0 * det.y_px[i] + 1.5), p == 0 ? 24 : 16,
                 p == 0 ? cv::Scalar(0, 0, 255) : cv::Scalar(0, 200, 0), 1, cv::LINE_AA);
  }
  EXPECT_TRUE(cv::imwrite(dir / "overlay_frame12.png", colour));
  if (const char* keep = std::getenv("HOPPER_OVERLAY_OUT")) cv::imwrite(keep, colour);  // the scratch folder is removed
}

}  // namespace
}  // namespace hopper::video
