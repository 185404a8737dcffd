// Compares the detections of `hopper track` (tracks.h5: /tracks/frame, x_px, y_px) with the truth
// of `hopper synth video` (truth.h5: /truth/frame, x_px, y_px) frame by frame: each true bead
// whose centre is at least `margin_px` inside the frame is matched to the nearest detection within
// `max_distance_px` (greedy, one-to-one; exact when max_distance is below half the spacing).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/h5.hpp"

namespace hopper::video::test {

struct TruthComparison {
  std::int64_t frames = 0, truth = 0, matched = 0, detections = 0;
  double rms_px = 0.0;
};

inline TruthComparison CompareTracksWithTruth(const std::string& tracks_path, const std::string& truth_path, double margin_px,
                                              double max_distance_px) {
  H5File tracks = H5File::OpenRead(tracks_path), truth = H5File::OpenRead(truth_path);
  const double w = H5GetDoubleAttribute(truth.id(), "/", "width_px"), h = H5GetDoubleAttribute(truth.id(), "/", "height_px");
  struct Points {
    std::vector<double> x, y;
  };
  auto load = [](const H5File& f, const std::string& group) {
    const std::vector<std::int64_t> frame = H5ReadInts(f.id(), group + "/frame");
    const std::vector<double> x = H5ReadDoubles(f.id(), group + "/x_px"), y = H5ReadDoubles(f.id(), group + "/y_px");
    std::map<std::int64_t, Points> by_frame;
    for (std::size_t i = 0; i < frame.size(); ++i) {
      by_frame[frame[i]].x.push_back(x[i]);
      by_frame[frame[i]].y.push_back(y[i]);
    }
    return by_frame;
  };
  const auto t = load(truth, "/truth"), d = load(tracks, "/tracks");
  TruthComparison c;
  double se = 0.0;
  for (const auto& [frame, truth_points] : t) {
    ++c.frames;
    const auto it = d.find(frame);
    const Points empty;
    const Points& det = it == d.end() ? empty : it->second;
    c.detections += static_cast<std::int64_t>(det.x.size());
    std::vector<bool> used(det.x.size(), false);
    for (std::size_t j = 0; j < truth_points.x.size(); ++j) {
      const double x = truth_points.x[j], y = truth_points.y[j];
      if (x < margin_px || y < margin_px || x > w - 1 - margin_px || y > h - 1 - margin_px) continue;
      ++c.truth;
      int best = -1;
      double best_d = max_distance_px;
      for (std::size_t i = 0; i < det.x.size(); ++i) {
        const double dd = std::hypot(det.x[i] - x, det.y[i] - y);
        if (!used[i] && dd < best_d) best_d = dd, best = static_cast<int>(i);
      }
      if (best < 0) continue;
      used[best] = true;
      ++c.matched;
      se += best_d * best_d;
    }
  }
  c.rms_px = c.matched > 0 ? std::sqrt(se / c.matched) : 0.0;
  return c;
}

}  // namespace hopper::video::test
