// The outlet-line counting rule (core/crossing_line.hpp) on hand-made moves: both orientations,
// the band tested at the interpolated crossing (not at either end point), a bead jittering about
// the line netting zero, and a point on the line counted on the downstream side.
#include <gtest/gtest.h>

#include "core/crossing_line.hpp"

namespace hopper {
namespace {

TEST(CrossingLine, SimulationOrientationDownstreamBelow) {
  const CrossingLine line{0.05};  // y up, whole width
  EXPECT_EQ(line.Crossing(0.0, 0.051, 0.0, 0.049), +1);
  EXPECT_EQ(line.Crossing(0.0, 0.049, 0.0, 0.051), -1);
  EXPECT_EQ(line.Crossing(0.0, 0.051, 0.0, 0.052), 0);
  EXPECT_EQ(line.Crossing(0.0, 0.05, 0.0, 0.049), +1) << "a point on the line is upstream when downstream is below";
}

TEST(CrossingLine, PixelOrientationWithABandAtTheInterpolatedCrossing) {
  const CrossingLine line{150.0, 60.0, 240.0, /*downstream_below=*/false};  // y down in pixels
  EXPECT_EQ(line.Crossing(100.0, 149.0, 100.0, 151.0), +1);
  EXPECT_EQ(line.Crossing(100.0, 151.0, 100.0, 149.0), -1);
  EXPECT_EQ(line.Crossing(100.0, 149.0, 100.0, 150.0), +1) << "on the line is downstream in pixels";
  // From x = 50 to x = 70 across y = 150 at mid-way: crossing at x = 60, in the band.
  EXPECT_EQ(line.Crossing(50.0, 149.0, 70.0, 151.0), +1);
  // From x = 40 to x = 70 with the line reached a sixth of the way: x = 45, outside, although the
  // end point is inside.
  EXPECT_EQ(line.Crossing(40.0, 149.0, 70.0, 155.0), 0);
  // Jitter: down, up, down nets one grain.
  int net = 0;
  for (auto [y0, y1] : {std::pair{149.5, 150.5}, std::pair{150.5, 149.5}, std::pair{149.5, 150.5}})
    net += line.Crossing(100.0, y0, 100.0, y1);
  EXPECT_EQ(net, 1);
}

}  // namespace
}  // namespace hopper
