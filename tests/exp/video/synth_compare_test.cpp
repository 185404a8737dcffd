// MatchToTruth (exp/video/synthetic.hpp), the comparison behind `hopper synth compare`, on
// hand-made frames whose answer is known: offsets of known length, a missed bead, a false and a
// duplicate detection, beads and detections outside the evaluation area.
#include <gtest/gtest.h>

#include <cmath>

#include "exp/video/synthetic.hpp"

namespace hopper::video {
namespace {

TEST(MatchToTruth, CountsAndErrorsOfAHandMadeFrame) {
  TruthFrame t;
  // Beads 0..3 inside a 100 x 100 frame with margin 10; bead 4 at x = 5 is outside the area.
  const double xs[] = {20.0, 50.0, 80.0, 50.0, 5.0}, ys[] = {20.0, 20.0, 20.0, 70.0, 50.0};
  for (int i = 0; i < 5; ++i) {
    t.id.push_back(i);
    t.x_px.push_back(xs[i]);
    t.y_px.push_back(ys[i]);
  }
  // Bead 0 found 0.5 px off (0.3, 0.4); bead 1 found twice, 0.6 px and 1.0 px off (the nearer
  // pairs, the other is a false detection); bead 2 found exactly; bead 3 missed; a false detection
  // in the empty middle; bead 4 (outside) found and a detection at x = 4 outside the area.
  const std::vector<double> dx = {20.3, 50.6, 51.0, 80.0, 30.0, 5.0}, dy = {20.4, 20.0, 20.0, 20.0, 45.0, 50.0};
  const TruthMatch m = MatchToTruth(t, dx, dy, cv::Size(100, 100), 10.0, 3.0);
  EXPECT_EQ(m.truth, 4);
  EXPECT_EQ(m.matched, 3);
  EXPECT_EQ(m.detections, 5);
  EXPECT_EQ(m.unmatched_detections, 2);  // the duplicate of bead 1 and the one in the middle
  EXPECT_NEAR(m.rms_px(), std::sqrt((0.25 + 0.36 + 0.0) / 3.0), 1e-12);
  EXPECT_NEAR(m.sum_dx_px, 0.3 + 0.6, 1e-12);
  EXPECT_NEAR(m.sum_dy_px, 0.4, 1e-12);
  // Frames add up.
  TruthMatch two = m;
  two.Add(m);
  EXPECT_EQ(two.matched, 6);
  EXPECT_NEAR(two.rms_px(), m.rms_px(), 1e-12);
  // Beyond max_distance nothing pairs.
  const TruthMatch far = MatchToTruth(t, {24.0}, {20.0}, cv::Size(100, 100), 10.0, 3.0);
  EXPECT_EQ(far.matched, 0);
  EXPECT_EQ(far.unmatched_detections, 1);
}

}  // namespace
}  // namespace hopper::video
