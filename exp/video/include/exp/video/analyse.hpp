// Analysis of linked frames (the "analyse" stage): pixel -> SI conversion, per-point velocities
// from the tracks, the outlet flow rate from beads crossing a line, and the coarse-grained
// velocity / packing-fraction fields computed by cg/ exactly as for the simulation.
//
// Physical frame: x_m = (x_px - origin_x_px) m_per_px, y_m = (origin_y_px - y_px) m_per_px, i.e.
// y points UP in metres (as in the simulation: gravity along -y) while it points down in pixels.
// Velocities: central difference over the nearest earlier and later points of the same track
// (one-sided at track ends, NaN for a single point), v = dx / dt with dt = frames / fps.
//
// Flow rate: a crossing is a track whose consecutive points go from above (y_px < line) to on
// or below the line with x between outlet_x0_px and outlet_x1_px (interpolated at the line),
// counted +1, and back up -1: the rule of core/crossing_line.hpp, shared with the simulation.
// Q = N / T (grains/s) over the frames seen; its standard error is the blocking error of the
// per-frame rates (core/block_error.hpp, the same rule as the simulation's), never below the
// Poisson value sqrt(N)/T (Q_se_method "blocking" or "poisson"; degrees of freedom: the blocks
// minus one, or the normal quantile for Poisson). The video does not test stationarity: the
// status is "steady" when grains crossed (a flow that starts or stops inside the video gives
// the mean over the video), "no_flow" when none did, "too_short" with fewer than two frames.
// FlowRateResult::Block() is the flow-rate block of docs/formats.md (core/flow_result.hpp).
//
//   hopper::video::PixelScale s{1.667e-4, 0.0, 199.0, 1000.0};
//   hopper::video::VelocityStage velocities(s, memory_frames);
//   for (...) for (const TrackRows& rows : velocities.Push(linked)) write(rows);
//   for (const TrackRows& rows : velocities.Flush()) write(rows);
#pragma once

#include <cstdint>
#include <deque>
#include <string>
#include <unordered_map>
#include <vector>

#include "cg/coarse_graining.hpp"
#include "core/crossing_line.hpp"
#include "core/flow_result.hpp"
#include "exp/video/detections.hpp"

namespace hopper::video {

struct PixelScale {
  double m_per_px = 0.0;
  double origin_x_px = 0.0, origin_y_px = 0.0;  // image point of the physical origin
  double fps = 0.0;                             // frames per second
  double XToM(double x_px) const { return (x_px - origin_x_px) * m_per_px; }
  double YToM(double y_px) const { return (origin_y_px - y_px) * m_per_px; }
  bool Validate(std::string* why) const;
};

// One frame of track points in pixels and SI.
struct TrackRows {
  std::int64_t frame = 0;
  double time_s = 0.0;
  std::vector<std::int64_t> track_id;
  std::vector<double> x_px, y_px, x_m, y_m, vx_m_s, vy_m_s, confidence;
  std::vector<double> misfit;           // Detections::misfit
  std::vector<std::uint8_t> partial;    // Detections::partial
  std::vector<std::uint8_t> population;  // Detections::population
  std::int64_t rejected_misfit = 0;     // Detections::rejected_misfit of the frame
  std::size_t size() const { return track_id.size(); }
};

// Completes frames once every track point in them has its velocity: a frame is released when
// `memory_frames + 2` newer frames have arrived; as many older ones are kept (bounded memory).
class VelocityStage {
 public:
  VelocityStage(const PixelScale& scale, int memory_frames);
  std::vector<TrackRows> Push(const Detections& linked);
  std::vector<TrackRows> Flush();

 private:
  TrackRows Complete(std::size_t k) const;
  PixelScale scale_;
  std::size_t window_;
  std::size_t pending_ = 0;  // index in frames_ of the next frame to release
  std::deque<Detections> frames_;
  std::deque<std::unordered_map<std::int64_t, int>> index_;  // track id -> row, per frame
};

struct OutletLine {
  double y_px = 0.0;
  double x0_px = 0.0, x1_px = 0.0;
};

struct FlowRateResult {
  ResultStatus status = ResultStatus::kTooShort;
  double q_grains_s = 0.0, q_se_grains_s = 0.0;
  double q_se_dof = 0.0;           // NaN with the Poisson error (normal quantile)
  std::string q_se_method;         // "blocking" or "poisson"
  double window_start_s = 0.0, window_end_s = 0.0;  // times of the first and last frame
  std::int64_t crossings = 0;
  std::int64_t frames = 0;
  double duration_s = 0.0;
  int block_frames = 0;  // block length behind the standard error (0: too few frames, Poisson only)
  std::vector<std::int64_t> counts_per_frame;
  // The schema's flow-rate block (grain mass unknown: no g/s values).
  FlowRate Block() const;
};

class OutletCounter {
 public:
  OutletCounter(const OutletLine& line, double fps, int memory_frames);
  void Push(const Detections& linked);
  FlowRateResult Result() const;

 private:
  OutletLine line_;
  CrossingLine crossing_;  // the counting rule of core/crossing_line.hpp on line_
  double fps_;
  int memory_;
  struct Last {
    double x, y;
    std::int64_t frame;
  };
  std::unordered_map<std::int64_t, Last> last_;
  std::vector<std::int64_t> counts_;
  std::int64_t first_frame_ = 0, last_frame_ = 0;
};

// Feeds completed track rows (points with a finite velocity) to the cg time average as grains of
// diameter `diameter_m` (mass 1 per grain: the velocity is then the number-weighted mean).
void AddToFields(const TrackRows& rows, double diameter_m, cg::TimeAveragedFields* fields);

}  // namespace hopper::video
