// Walls and baffles: static line segments with rounded ends (capsules of zero radius).
//
// The contact point of a grain with a segment is the closest point P of the segment to the grain
// centre c, so a grain can touch a baffle tip; the normal is n = (c − P)/|c − P| and the overlap
// δ = r − |c − P|. A wall acts as a grain of infinite mass and radius: R* = R_i, m* = m_i.
// Segments that meet at a corner each push the grain; do not split a straight wall into collinear
// pieces (a grain over the joint would feel both ends).
//
//   std::vector<hopper::sim::Wall> walls = {{0, 0, 0, 0.45}, {0.1, 0, 0.1, 0.45}};  // x0, y0, x1, y1 (m)
#pragma once

#include <cmath>

namespace hopper::sim {

struct Wall {
  double x0_m = 0.0, y0_m = 0.0;
  double x1_m = 0.0, y1_m = 0.0;
};

// Closest point of segment w to (px, py); writes it to (*cx, *cy).
inline void ClosestPointOnWall(const Wall& w, double px, double py, double* cx, double* cy) {
  const double ex = w.x1_m - w.x0_m, ey = w.y1_m - w.y0_m;
  const double len2 = ex * ex + ey * ey;
  double s = len2 > 0.0 ? ((px - w.x0_m) * ex + (py - w.y0_m) * ey) / len2 : 0.0;
  s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
  *cx = w.x0_m + s * ex;
  *cy = w.y0_m + s * ey;
}

}  // namespace hopper::sim
