// The outlet line and the one rule for counting grains through it, used by the simulation's
// flow counter (sim/scene/observers.hpp), the video's outlet counter (exp/video/analyse.hpp)
// and the truth of a synthetic clip (`hopper synth video`), so that Q is counted alike in all.
//
// The line is y = y with an x band [x_min, x_max] (unbounded by default). Its downstream side is
// y < line when `downstream_below` (SI coordinates, y up, the simulation) and y >= line otherwise
// (pixel coordinates, y down, the video); the other side is upstream. A point moving from the
// upstream to the downstream side between two observations crossed downstream (+1), back
// upstream (-1), provided the crossing — x interpolated linearly at the line — lies in the band.
// A grain's count is the sum over its moves, so a bead jittering about the line nets zero.
//
//   hopper::CrossingLine line{150.0, 60.0, 240.0, /*downstream_below=*/false};  // pixels
//   net += line.Crossing(x_before, y_before, x_now, y_now);                   // -1, 0 or +1
#pragma once

#include <limits>

namespace hopper {

struct CrossingLine {
  double y = 0.0;
  double x_min = -std::numeric_limits<double>::infinity();
  double x_max = std::numeric_limits<double>::infinity();
  bool downstream_below = true;

  bool Downstream(double y_point) const { return downstream_below ? y_point < y : y_point >= y; }
  // +1 downstream, -1 upstream, 0 no crossing (or outside the band) from (x0, y0) to (x1, y1).
  int Crossing(double x0, double y0, double x1, double y1) const {
    const bool before = Downstream(y0), after = Downstream(y1);
    if (before == after) return 0;
    if (x_min > -std::numeric_limits<double>::infinity() || x_max < std::numeric_limits<double>::infinity()) {
      const double u = (y - y0) / (y1 - y0);
      const double xc = x0 + u * (x1 - x0);
      if (!(xc >= x_min && xc <= x_max)) return 0;
    }
    return after ? +1 : -1;
  }
};

}  // namespace hopper
