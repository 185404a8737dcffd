// The whole video job: frames -> Locate -> Linker -> VelocityStage / OutletCounter / cg fields
// -> HDF5 (layout in track_io.hpp), streamed frame by frame with bounded memory.
//
// Configuration (TOML, `hopper track VIDEO --config track.toml`; unknown keys are errors):
//   [video]   fps = 1000.0 (frames/s; absent: the container's rate), first_frame = 0,
//             max_frames = 0 (0: all), frames = "dir/*.tif" (the input when the command line
//             gives none), width_px, height_px (optional: frames of another size are an error)
//   [scale]   mm_per_px = 0.1667, or points_px = [x1, y1, x2, y2] with distance_mm (two marked
//             points, e.g. the side walls: the known hopper width); bead_diameter_mm = 2.0
//             (checked against diameter_px * scale within 25 %); origin_px = [x, y] (image
//             point of the physical origin; default: centre of the bottom-left pixel)
//   [detect]  look = "backlit" | "frontlit", diameter_px (required), min_signal, min_separation_px,
//             edge_sigma_px, spot_sigma_px, edge_margin_px, fit_sweeps = 1 (back-lit fit sweeps,
//             1..10), max_misfit = 0.1, misfit_factor = 6, min_visible = 0.35, roi_px = [x, y, w, h],
//             mask_keep = "keep.png" (nonzero = search) or mask_exclude = "out.png" (nonzero =
//             ignore), relative to the config file; full table in docs/video.md
//   [link]    search_radius_px (default 0.5 diameter_px), memory_frames = 2,
//             prior_velocity_px_frame = [vx, vy], neighbour_velocity_radius_px, search = "grid" | "brute"
//   [outlet]  y_px, x0_px, x1_px (optional table: the line whose crossings give Q)
//   [profile] band_mm = bead_diameter_mm, bin_mm = bead_diameter_mm, x0_px, x1_px (default:
//             the [outlet] line's) — the outlet profile from the tracks (exp/video/outlet_profile.hpp),
//             made whenever there is an [outlet]; the table only changes its defaults
//   [[population]] name, diameter_px, look = "opaque" | "glass", diameter_mm (default
//             diameter_px x scale), min_signal, ring_transmission / centre_transmission /
//             centre_fraction (glass): several bead populations (exp/video/populations.hpp),
//             instead of detect.diameter_px and scale.bead_diameter_mm; back-lit only
//   [fields]  cell_mm = 2.0, kernel = "lucy" | "gauss", width_mm = 4.0, block_frames = 50
//             (optional table: the cg grid covers the frame)
//
//   hopper::ConfigFile config = hopper::ConfigFile::Load("track.toml");
//   hopper::video::FrameSource source("clip.mkv");
//   hopper::video::TrackOptions options = hopper::video::ReadTrackOptions(config, source);
//   hopper::video::TrackSummary s = hopper::video::RunTracking(source, options, "out.h5", provenance, nullptr);
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "cg/coarse_graining.hpp"
#include "core/config.hpp"
#include "core/provenance.hpp"
#include "exp/video/analyse.hpp"
#include "exp/video/frame_source.hpp"
#include "exp/video/link.hpp"
#include "exp/video/locate.hpp"
#include "exp/video/outlet_profile.hpp"
#include "exp/video/populations.hpp"

namespace hopper::video {

struct TrackOptions {
  LocateOptions locate;
  LinkOptions link;
  PixelScale scale;
  double bead_diameter_m = 2e-3;
  bool has_outlet = false;
  OutletLine outlet;
  OutletProfileOptions profile;  // set with the outlet
  bool has_fields = false;
  cg::Options fields;
  std::int64_t first_frame = 0, max_frames = 0;
  std::string config_text, config_path;
};

// The input named by [video] frames (a video file, an image folder or a file pattern such as
// "frames/*.tif"), relative to the configuration file; "" when the key is absent.
std::string VideoFromConfig(const ConfigFile& config);

// Reads and validates the configuration for frames of `source` (size, container fps).
// InputError names file:line, key, value and rule.
TrackOptions ReadTrackOptions(const ConfigFile& config, const FrameSource& source);

// Per [[population]]: detections, tracks, the outlet flow rate and (with [fields]) the fields.
struct PopulationSummary {
  std::string name;
  std::int64_t detections = 0, tracks = 0, partial_detections = 0;
  FlowRateResult flow;  // with an [outlet]
};

struct TrackSummary {
  std::int64_t frames = 0, detections = 0, tracks = 0, links = 0;
  std::int64_t rejected_misfit = 0;     // candidates the bead model did not fit (LocateOptions::max_misfit)
  std::int64_t partial_detections = 0;  // detections of beads cut by the frame border
  double beads_per_frame = 0.0;
  double mean_track_length = 0.0;  // detections per track
  double frames_per_s = 0.0;       // processing speed (decode + locate + link + analyse + write)
  bool has_flow = false;
  FlowRateResult flow;
  VideoOutletProfile profile;  // with the flow rate (has_flow)
  LinkStats link_stats;
  std::vector<PopulationSummary> populations;  // empty without [[population]] tables
};

// Processes the frames of `source` and writes `h5_path` (a temporary name; the caller commits).
// `progress(frames_done)` is called after each frame (may be empty). InputError when the first
// frame shows no bead of the configured size (the message gives the sizes it shows), when no
// frame is processed, and when the video ends before the frame count its container announces
// (a truncated file).
TrackSummary RunTracking(FrameSource& source, const TrackOptions& options, const std::string& h5_path,
                         const Provenance& provenance, const std::function<void(std::int64_t)>& progress);

}  // namespace hopper::video
