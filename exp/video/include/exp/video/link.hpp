// Linking detections into tracks for dense, directed flow (the "link" stage).
//
// Frames are pushed one after another (Linker::Push, bounded memory: only the active tracks
// are kept); LinkBatch is the convenience over a vector of frames (trackpy's link vs link_iter).
// For every active track a position is predicted for the new frame,
//     x_pred = x_last + v (f - f_last),
// with v the track's last displacement per frame; a track without a velocity yet takes the mean
// velocity of the tracks with one within `neighbour_velocity_radius_px` (trackpy's
// NearestVelocityPredict idea), else `prior_velocity_px_frame`. Candidates are the detections
// within `search_radius_px` of the prediction (gating); candidates compete in a global one-to-one
// assignment minimising the sum of squared distances, where "no link" costs search_radius^2 for
// both sides (exact Hungarian solution per connected component of the gating graph). A track
// missed in a frame is kept for `memory_frames` frames (gap bridging) unless its prediction left
// `bounds_px` (frame border, or below the outlet line): then it ends at once. Unlinked
// detections start new tracks.
//
// The candidate search has a reference (brute force, O(N M)) and a fast path (uniform grid of
// cell size search_radius); both give identical results (tests/exp/video/link_test.cpp).
//
//   hopper::video::LinkOptions o;  o.search_radius_px = 6;  o.memory_frames = 2;
//   hopper::video::Linker linker(o);
//   for (...) { hopper::video::Detections linked = linker.Push(Locate(frame, lo)); }
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "exp/video/detections.hpp"

namespace hopper::video {

enum class CandidateSearch { kGrid, kBruteForce };

struct LinkOptions {
  double search_radius_px = 6.0;
  int memory_frames = 2;
  CandidateSearch search = CandidateSearch::kGrid;
  double prior_vx_px_frame = 0.0, prior_vy_px_frame = 0.0;
  double neighbour_velocity_radius_px = 30.0;  // 0: no neighbour prediction for new tracks
  cv::Rect2d bounds_px;                         // empty: no border rule
  bool Validate(std::string* why) const;
};

struct LinkStats {
  std::int64_t frames = 0, links = 0, tracks_started = 0, tracks_ended = 0, gap_links = 0;
  std::int64_t large_components = 0;  // components solved greedily (more than kMaxExact nodes)
};

class Linker {
 public:
  explicit Linker(const LinkOptions& options);  // InputError if invalid
  // Links one frame (frames must be pushed in increasing order); returns it with track_id set.
  Detections Push(const Detections& frame);
  // Ids of the tracks that ended during the last Push.
  const std::vector<std::int64_t>& ended() const { return ended_; }
  const LinkStats& stats() const { return stats_; }
  std::size_t active_tracks() const { return tracks_.size(); }
  // Components larger than this are solved greedily (nearest first).
  static constexpr int kMaxExact = 400;

 private:
  struct Track {
    std::int64_t id;
    double x, y, vx, vy;
    std::int64_t last_frame;
    bool has_velocity;
  };
  // The steps of Push: the predicted positions of the active tracks in `frame`, and the update
  // of the tracks from the assignment (links, ends, new tracks; the ids written into *out).
  void PredictPositions(std::int64_t frame, std::vector<double>* px, std::vector<double>* py) const;
  void UpdateTracks(const Detections& frame, const std::vector<double>& px, const std::vector<double>& py,
                    const std::vector<int>& track_to_det, Detections* out);
  LinkOptions options_;
  std::vector<Track> tracks_;
  std::vector<std::int64_t> ended_;
  std::int64_t next_id_ = 0;
  std::int64_t last_frame_ = -1;
  LinkStats stats_;
};

std::vector<Detections> LinkBatch(const std::vector<Detections>& frames, const LinkOptions& options, LinkStats* stats = nullptr);

// Neighbour search used by the linker: for each query point, the indices of points within
// `radius` (in increasing index order).
std::vector<std::vector<int>> FindWithin(const std::vector<double>& qx, const std::vector<double>& qy,
                                         const std::vector<double>& px, const std::vector<double>& py, double radius,
                                         CandidateSearch search);

// Minimum-cost assignment of an n x m cost matrix (row-major; a row may stay unassigned at
// cost `unassigned_cost`, likewise a column). Returns for each row the column or -1.
std::vector<int> SolveAssignment(const std::vector<double>& cost, int n, int m, double unassigned_cost);

}  // namespace hopper::video
