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
// or below the line with x between outlet_x0_px and outlet_x1_px (interpolated at the line).
// Q = N / T (grains/s) over the frames seen; its standard error comes from block averaging of the
// per-frame rates (Flyvbjerg & Petersen, J. Chem. Phys. 91 (1989) 461) and is never below the
// Poisson value sqrt(N)/T. Blocks are doubled (level j: blocks of 2^j frames) and the level is
// chosen by Jonsson's test (Phys. Rev. E 98 (2018) 043304): the first level j whose
// M_j = sum_{i>=j} n_i ((n_i-1) s_i^2/n_i^2 + g_i)^2 / s_i^4 (s_i^2 variance, g_i lag-1
// autocovariance of the n_i block means) is below the 99 % quantile of chi^2 with (levels - j)
// degrees of freedom; the estimate is the largest of levels j..j+2 that keep >= 32 blocks, each
// sqrt(sum (y - mean)^2 / (m (m - 1))) of its m block means y. The first uncorrelated level is
// biased low by about tau/B; the two further levels remove most of it (AR(1) with rho = 0.9,
// 2^14 values: mean -1 %, spread 8 %; white noise: +0.5 %, 1.3 %; 300 values at rho = 0.5, where
// 32 blocks cap B at 8: -9 %). Keeping the largest estimate of ALL levels down to 8 blocks (as
// earlier) biased it high by 11-14 % with a 14-16 % spread: the few-block levels, relative
// spread 1/sqrt(2 (m - 1)) for m blocks, dominate the maximum.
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
  double q_grains_s = 0.0, q_se_grains_s = 0.0;
  std::int64_t crossings = 0;
  std::int64_t frames = 0;
  double duration_s = 0.0;
  int block_frames = 0;  // block length behind the standard error (0: too few frames, Poisson only)
  std::vector<std::int64_t> counts_per_frame;
};

class OutletCounter {
 public:
  OutletCounter(const OutletLine& line, double fps, int memory_frames);
  void Push(const Detections& linked);
  FlowRateResult Result() const;

 private:
  OutletLine line_;
  double fps_;
  int memory_;
  struct Last {
    double x, y;
    std::int64_t frame;
  };
  std::unordered_map<std::int64_t, Last> last_;
  std::vector<std::int64_t> counts_;
};

// Block-averaged standard error of the mean of `values` (see the header comment); NaN for fewer
// than 16 values. `block_length` (if given) receives the block length of the estimate (0 if NaN).
double BlockStandardError(const std::vector<double>& values, int* block_length = nullptr);

// Feeds completed track rows (points with a finite velocity) to the cg time average as grains of
// diameter `diameter_m` (mass 1 per grain: the velocity is then the number-weighted mean).
void AddToFields(const TrackRows& rows, double diameter_m, cg::TimeAveragedFields* fields);

}  // namespace hopper::video
