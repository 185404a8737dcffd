// The renderer's looks against their analytic profiles (exp/video/synthetic.hpp): a back-lit
// transparent bead (lens flag) is a dark ring around a bright centre, an opaque bead a dark disc;
// a dark band (DarkLine) has its transmission on its axis and none beyond its edge. Noise-free,
// uniform illumination, so the grey levels are the background times the transmission.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "exp/video/synthetic.hpp"

namespace hopper::video {
namespace {

RenderOptions Clean() {
  RenderOptions r;
  r.read_noise = 0.0;
  r.shot_gain = 0.0;
  r.illumination_gradient = 0.0;
  r.illumination_vignette = 0.0;
  r.bit_depth = 16;  // fine grey levels
  return r;
}

double Level(const cv::Mat& f, int x, int y) { return f.at<std::uint16_t>(y, x) / 257.0; }

TEST(Render, LensBeadIsADarkRingAroundABrightCentre) {
  const RenderOptions r = Clean();
  std::mt19937_64 rng(1);
  const double d = 24.0, cx = 40.0, cy = 30.0;
  const cv::Mat lens = RenderPositions({cx}, {cy}, {d}, std::vector<std::uint8_t>{1}, cv::Size(80, 60), r, rng);
  const cv::Mat opaque = RenderPositions({cx}, {cy}, {d}, std::vector<std::uint8_t>{0}, cv::Size(80, 60), r, rng);
  const double bg = r.background_level;
  // Centre: the centre transmission; ring (between f r and r, away from both edges): the ring's;
  // outside: the background. The opaque bead is its plain transmission throughout the disc.
  EXPECT_NEAR(Level(lens, 40, 30), bg * r.lens_centre_transmission, 0.01 * bg);
  const int ring_x = static_cast<int>(cx + 0.5 * (r.lens_centre_fraction + 1.0) * 0.5 * d);
  EXPECT_NEAR(Level(lens, ring_x, 30), bg * r.lens_ring_transmission, 0.01 * bg);
  EXPECT_NEAR(Level(lens, 5, 5), bg, 0.01 * bg);
  EXPECT_NEAR(Level(opaque, 40, 30), bg * r.transmission, 0.01 * bg);
  EXPECT_NEAR(Level(opaque, ring_x, 30), bg * r.transmission, 0.01 * bg);
  // Radially symmetric about the true centre.
  EXPECT_NEAR(Level(lens, ring_x, 30), Level(lens, static_cast<int>(2 * cx) - ring_x, 30), 1e-3 * bg);
  EXPECT_NEAR(Level(lens, 40, 30 + (ring_x - 40)), Level(lens, 40, 30 - (ring_x - 40)), 1e-3 * bg);
  // Without lens flags the overload draws what the plain one does.
  std::mt19937_64 rng2(1);
  const cv::Mat plain = RenderPositions({cx}, {cy}, std::vector<double>{d}, cv::Size(80, 60), r, rng2);
  EXPECT_EQ(cv::norm(plain, opaque, cv::NORM_INF), 0.0);
  RenderOptions bad = r;
  bad.lens_centre_transmission = 0.1;  // darker than the ring
  std::string why;
  EXPECT_FALSE(bad.Validate(&why));
  EXPECT_NE(why.find("ring"), std::string::npos) << why;
}

TEST(Render, DarkLineHasItsTransmissionOnItsAxisAndNoneBeyond) {
  RenderOptions r = Clean();
  DarkLine line;
  line.x0_px = 0.0;
  line.x1_px = 10.0;
  line.y0_px = line.y1_px = 20.0;
  line.width_px = 6.0;
  line.transmission = 0.3;
  r.dark_lines = {line};
  std::mt19937_64 rng(1);
  const cv::Mat f = RenderPositions({}, {}, 12.0, cv::Size(50, 40), r, rng);
  const double bg = r.background_level;
  EXPECT_NEAR(Level(f, 25, 20), bg * 0.3, 0.01 * bg);
  EXPECT_NEAR(Level(f, 25, 20 + 3), bg * 0.65, 0.02 * bg);  // half way at the edge
  EXPECT_NEAR(Level(f, 25, 30), bg, 0.01 * bg);
  EXPECT_NEAR(Level(f, 25, 10), bg, 0.01 * bg);
}

}  // namespace
}  // namespace hopper::video
