// Plain column tables passed between the video stages (trackpy style: preprocess -> locate ->
// link -> analyse). One Detections object holds the beads found in ONE frame; index i is one
// bead in every column. Positions are in pixels with the convention of locate.hpp (pixel
// centres at integer coordinates, origin at the centre of the top-left pixel, y pointing down).
//
//   hopper::video::Detections d = hopper::video::Locate(frame, options);   // track_id all -1
//   hopper::video::Detections linked = linker.Push(d);                     // track_id set
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

namespace hopper::video {

struct Detections {
  std::int64_t frame = 0;            // frame index in the stream (0-based)
  double time_s = 0.0;               // frame / fps
  std::vector<double> x_px, y_px;    // sub-pixel centre
  std::vector<double> signal;        // peak of the matched-filter response (normalised image units)
  std::vector<double> confidence;    // 0..1: signal relative to the median signal of the frame
  std::vector<std::int64_t> track_id;  // -1 until linked
  // Back-lit: the fraction of the bead model's energy the fit leaves unexplained,
  // sum (N - model)^2 / sum (A P)^2 over the bead's support (locate.hpp); NaN front-lit.
  std::vector<double> misfit;
  std::vector<std::uint8_t> partial;   // 1: the bead's disc is cut by the frame border
  std::vector<std::uint8_t> population;  // index into LocateOptions::populations (0 with none)
  // Per frame: candidates rejected because the bead model did not fit them (misfit above
  // LocateOptions::max_misfit: dark lines, plate edges, shadows, scratches).
  std::int64_t rejected_misfit = 0;

  std::size_t size() const { return x_px.size(); }
  void Reserve(std::size_t n) {
    x_px.reserve(n);
    y_px.reserve(n);
    signal.reserve(n);
    confidence.reserve(n);
    track_id.reserve(n);
    misfit.reserve(n);
    partial.reserve(n);
    population.reserve(n);
  }
  void Add(double x, double y, double s, double c, std::int64_t id = -1) {
    x_px.push_back(x);
    y_px.push_back(y);
    signal.push_back(s);
    confidence.push_back(c);
    track_id.push_back(id);
    misfit.push_back(std::numeric_limits<double>::quiet_NaN());
    partial.push_back(0);
    population.push_back(0);
  }
};

}  // namespace hopper::video
