// HDF5 layout of the video results (one file per tracked video), written in a stream:
//
//   /tracks/frame [n] int64, /tracks/time_s [n] (unit s), /tracks/track_id [n] int64,
//   /tracks/x_px, /tracks/y_px [n] (unit px; pixel centres at integer coordinates, y down),
//   /tracks/x_m, /tracks/y_m [n] (unit m; y up, origin at scale.origin_px),
//   /tracks/vx_m_s, /tracks/vy_m_s [n] (unit m/s; NaN for single-point tracks),
//   /tracks/confidence [n] (unit 1),
//   /tracks/misfit [n] (unit 1; back-lit goodness of fit, NaN front-lit; exp/video/locate.hpp),
//   /tracks/partial [n] int64 (1: the bead's disc is cut by the frame border),
//   /tracks/population [n] int64 (index of the bead's [[population]]; 0 without populations;
//       attribute `names`: the populations' names, comma-separated, in index order)
//       one row per detection, every detection belongs to a track (possibly of length 1);
//   /frames/frame, /frames/time_s, /frames/detections, /frames/rejected_misfit (candidates the
//                    bead model did not fit)      one row per frame;
//   /fields/...      cg::WriteFields layout (same as the simulation's fields);
//   /flow_rate       the flow-rate block (core/flow_result.hpp: datasets Q_grains_per_s, ...,
//                    attributes status, Q_se_method) and attributes crossings, duration_s,
//                    block_frames, line_y_px, x0_px, x1_px; dataset crossings_per_frame [frames];
//   /outlet_profile  outlet profile from the tracks (exp/video/outlet_profile.hpp layout);
//   /populations/<name>  with [[population]] tables (tracking.cpp WritePopulations): attributes
//                    index, look, diameter_px, diameter_m, detections, tracks, partial_detections;
//                    flow_rate (the population's flow-rate block, attribute crossings); fields/...;
//   root attributes: provenance (core/h5.hpp WriteProvenance) and the summary numbers.
//
// The truth file of a synthetic clip (`hopper synth video`) holds /truth/frame, /truth/id,
// /truth/x_px, /truth/y_px, /truth/vx_px_frame, /truth/vy_px_frame (one row per bead per frame)
// and root attributes look, diameter_px, mm_per_px, fps, width_px, height_px, flow_rate_per_frame
// (true grains per frame through the outlet band [outlet_x0_px, outlet_x1_px]). A clip of several
// populations (--population) adds /truth/population (attribute names) and /populations/<name>
// (index, diameter_px, look, fraction, flow_rate_grains_per_s); diameter_px is the largest.
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <string>
#include <vector>

#include "exp/video/analyse.hpp"
#include "exp/video/synthetic.hpp"

namespace hopper::video {

// A 1-D dataset grown by blocks of values (chunked, extendible), double or int64.
class ColumnAppender {
 public:
  ColumnAppender(hid_t file, const std::string& path, const std::string& unit, bool integer);
  ~ColumnAppender();
  ColumnAppender(const ColumnAppender&) = delete;
  ColumnAppender& operator=(const ColumnAppender&) = delete;
  void Append(const std::vector<double>& values);
  void Append(const std::vector<std::int64_t>& values);
  hsize_t rows() const { return rows_; }

 private:
  void AppendRaw(const void* data, hsize_t n, hid_t mem_type);
  hid_t dataset_ = -1;
  hsize_t rows_ = 0;
  std::string path_;
};

class TrackWriter {
 public:
  explicit TrackWriter(hid_t file);
  void Write(const TrackRows& rows);
  std::int64_t rows() const { return static_cast<std::int64_t>(frame_.rows()); }

 private:
  ColumnAppender frame_, time_, id_, x_px_, y_px_, x_m_, y_m_, vx_, vy_, confidence_, misfit_, partial_, population_;
  ColumnAppender frames_frame_, frames_time_, frames_count_, frames_rejected_;
};

void WriteFlowRate(hid_t file, const FlowRateResult& flow, const OutletLine& line);

class TruthWriter {
 public:
  explicit TruthWriter(hid_t file);
  void Write(const TruthFrame& truth);

 private:
  ColumnAppender frame_, id_, x_, y_, vx_, vy_;
};

}  // namespace hopper::video
