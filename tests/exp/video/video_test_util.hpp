// Helpers shared by the exp/video tests: matching detections to the truth of a synthetic frame.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "exp/video/detections.hpp"
#include "exp/video/link.hpp"
#include "exp/video/synthetic.hpp"

namespace hopper::video::test {

struct MatchStats {
  std::int64_t truth = 0;      // true beads inside the evaluation area
  std::int64_t detected = 0;   // detections inside the evaluation area
  std::int64_t matched = 0;    // true beads inside the area with a detection within max_distance
  std::int64_t matched_detections = 0;  // detections inside the area matched to a true bead
  double rms_px = 0.0;         // localisation error of the matches
  double mean_dx_px = 0.0, mean_dy_px = 0.0;
  double recall() const { return truth > 0 ? static_cast<double>(matched) / truth : 0.0; }
  // Recall is counted by the true position, precision by the detected one (a bead on the rim of
  // the area can be inside by one and outside by the other).
  double precision() const { return detected > 0 ? static_cast<double>(matched_detections) / detected : 0.0; }
  // Pools the matches of another frame into this one: counts summed, RMS and mean offsets over all
  // matches.
  void Pool(const MatchStats& o) {
    const std::int64_t n = matched + o.matched;
    if (n > 0) {
      rms_px = std::sqrt((rms_px * rms_px * matched + o.rms_px * o.rms_px * o.matched) / n);
      mean_dx_px = (mean_dx_px * matched + o.mean_dx_px * o.matched) / n;
      mean_dy_px = (mean_dy_px * matched + o.mean_dy_px * o.matched) / n;
    }
    truth += o.truth;
    detected += o.detected;
    matched = n;
    matched_detections += o.matched_detections;
  }
};

// Matches detections to truth one-to-one (nearest within max_distance, via the Hungarian
// assignment) over beads whose true centre lies at least `margin` inside the frame. `truth_index`
// receives, for each detection, the index of its true bead or -1.
inline MatchStats Match(const TruthFrame& truth, const Detections& d, cv::Size size, double margin, double max_distance,
                        std::vector<int>* truth_index = nullptr) {
  MatchStats s;
  auto inside = [&](double x, double y) { return x >= margin && y >= margin && x <= size.width - 1 - margin && y <= size.height - 1 - margin; };
  const auto near = FindWithin(d.x_px, d.y_px, truth.x_px, truth.y_px, max_distance, CandidateSearch::kGrid);
  std::vector<int> best(d.size(), -1);
  std::vector<double> best_d(truth.size(), 1e9);
  std::vector<int> owner(truth.size(), -1);
  // Greedy nearest matching is exact here: max_distance is below half the bead spacing.
  for (std::size_t i = 0; i < d.size(); ++i) {
    for (int j : near[i]) {
      const double dd = std::hypot(d.x_px[i] - truth.x_px[j], d.y_px[i] - truth.y_px[j]);
      if (dd < best_d[j]) {
        best_d[j] = dd;
        owner[j] = static_cast<int>(i);
      }
    }
  }
  for (std::size_t j = 0; j < truth.size(); ++j)
    if (owner[j] >= 0) best[owner[j]] = static_cast<int>(j);
  double se = 0.0;
  for (std::size_t j = 0; j < truth.size(); ++j)
    if (inside(truth.x_px[j], truth.y_px[j])) ++s.truth;
  for (std::size_t i = 0; i < d.size(); ++i) {
    const bool in = inside(d.x_px[i], d.y_px[i]);
    if (in) ++s.detected;
    const int j = best[i];
    if (in && j >= 0) ++s.matched_detections;
    if (j >= 0 && inside(truth.x_px[j], truth.y_px[j])) {
      ++s.matched;
      const double dx = d.x_px[i] - truth.x_px[j], dy = d.y_px[i] - truth.y_px[j];
      se += dx * dx + dy * dy;
      s.mean_dx_px += dx;
      s.mean_dy_px += dy;
    }
  }
  if (s.matched > 0) {
    s.rms_px = std::sqrt(se / s.matched);
    s.mean_dx_px /= s.matched;
    s.mean_dy_px /= s.matched;
  }
  if (truth_index) *truth_index = best;
  return s;
}

}  // namespace hopper::video::test
