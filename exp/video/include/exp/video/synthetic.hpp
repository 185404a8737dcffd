// Synthetic videos with exact ground truth (like trackpy's artificial.py), shared by the tests,
// the benchmarks and `hopper synth video`.
//
// Kinematic model (KinematicFlow): a dense packing of beads flowing down towards an outlet.
// Beads sit in vertical chains ("columns") spaced s = d (1 + gap) apart in x; within a chain
// beads are s apart and the whole chain moves down at one speed, so beads never overlap
// (neighbouring chains touch when their beads are level). Column c at x_c moves at
//     v_y(x_c) = v_far + (v_outlet - v_far) sqrt(max(0, 1 - ((x_c - x_o) / R)^2))
// (Janda et al., PRL 108 (2012) 248001 self-similar profile, R the outlet half-width, x_o its
// centre); image y points down, so v_y > 0 is downward. Positions are analytic in time:
//     y_n(t) = phi_c + v_c t - n s   (bead n of column c, random phase phi_c),
// beads leave at the bottom and new ones enter at the top. The true flow rate through any
// horizontal line is sum_c v_c / s over the columns inside the outlet (grains per frame).
//
// Renderer (Render): each bead is drawn analytically at its exact sub-pixel centre; the
// intensity is a radially symmetric function of the distance rho to the centre, so every
// symmetric estimator is unbiased and the truth is exact:
//   edge(rho) = 0.5 erfc((rho - r) / (sqrt(2) s_e)),  s_e^2 = psf_sigma^2 + 1/12 (pixel box);
//   back-lit:  I = B(x, y) * prod_i (1 - (1 - transmission) edge_i);
//   front-lit: I = B(x, y) * (background + sum_i edge_i (shade_i(rho) - background) + spot_i),
//              shade = disc_level (0.55 + 0.45 sqrt(1 - (rho/r)^2)), spot = spot_level exp(-rho^2 / 2 s^2);
//   B(x, y) = 1 + illumination_gradient (x / W - 0.5) + illumination_vignette (1 - (r/r_max)^2) - ...
// Motion blur: the exposure (fraction of the frame interval) is sampled at `motion_samples`
// instants symmetric about the frame time, so the blurred bead stays centred on its true
// position (RenderExposure: the same average over instants given by the caller). Sensor noise: Gaussian with variance read_noise^2 + shot_gain * I (grey levels),
// then rounding to 8 or 16 bit. All intensities are in grey levels of the chosen depth.
//
//   hopper::video::KinematicOptions k;  k.width_px = 320;  k.height_px = 200;
//   hopper::video::KinematicFlow flow(k, seed);
//   hopper::video::RenderOptions r;  r.look = hopper::video::Look::kFrontLit;
//   std::mt19937_64 rng(seed);
//   for (int f = 0; f < 100; ++f) {
//     hopper::video::TruthFrame truth = flow.At(f);
//     cv::Mat frame = hopper::video::Render(flow, f, r, rng);
//   }
#pragma once

#include <opencv2/core.hpp>

#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "exp/video/locate.hpp"

namespace hopper::video {

struct KinematicOptions {
  int width_px = 320, height_px = 200;
  double diameter_px = 12.0;
  double gap = 0.02;                  // extra spacing between beads as a fraction of d
  double v_outlet_px_frame = 3.0;     // chain speed at the outlet centre [px/frame]
  double v_far_px_frame = 0.3;        // speed far from the outlet [px/frame]
  double outlet_centre_px = -1.0;     // x_o; <0: frame centre
  double outlet_half_width_px = -1.0; // R; <0: 0.35 width
  bool Validate(std::string* why) const;
};

// True positions of every bead whose centre is in the frame (margin d/2 outside included).
struct TruthFrame {
  std::int64_t frame = 0;
  std::vector<std::int64_t> id;
  std::vector<double> x_px, y_px;
  std::vector<double> vx_px_frame, vy_px_frame;
  std::size_t size() const { return id.size(); }
};

class KinematicFlow {
 public:
  KinematicFlow(const KinematicOptions& options, std::uint64_t seed);  // InputError if invalid
  // Beads at (fractional) frame time t, with centres in [-d, W + d] x [-d, H + d].
  TruthFrame At(double t_frame) const;
  // Speed of column `c` [px/frame, downward].
  double ColumnSpeed(int c) const { return speed_[c]; }
  double ColumnX(int c) const { return x_[c]; }
  int columns() const { return static_cast<int>(x_.size()); }
  double spacing_px() const { return spacing_; }
  // True number of beads crossing a horizontal line per frame for columns with x in [x0, x1].
  double FlowRatePerFrame(double x0_px, double x1_px) const;
  // True downward velocity at x [px/frame] (the profile above, evaluated anywhere).
  double SpeedAt(double x_px) const;
  const KinematicOptions& options() const { return options_; }

 private:
  KinematicOptions options_;
  double spacing_ = 0.0;
  std::vector<double> x_, speed_, phase_;
};

// A dark straight band that is not a bead (a water or free-surface line, a plate edge, a shadow,
// a scratch): the light is multiplied by 1 - (1 - transmission) e(|dist| - width / 2), e the erf
// edge of the beads, dist the distance to the line through (x0, y0) and (x1, y1) [px]. A band
// centred on the frame border with width 2 w darkens a strip of w px along it (a dark frame edge).
struct DarkLine {
  double x0_px = 0.0, y0_px = 0.0, x1_px = 1.0, y1_px = 0.0;
  double width_px = 3.0;
  double transmission = 0.15;
};

struct RenderOptions {
  Look look = Look::kBackLit;
  int bit_depth = 8;                    // 8 or 16
  double background_level = 200.0;      // back-lit: bright background; front-lit: dark plate (8-bit grey levels)
  double transmission = 0.15;           // back-lit: fraction of light passing a bead
  double disc_level = 90.0;             // front-lit: diffuse disc level
  double spot_level = 140.0;            // front-lit: specular spot peak above the disc
  double spot_sigma_fraction = 0.12;    // front-lit spot sigma / d
  double psf_sigma_px = 0.7;            // optical blur
  double illumination_gradient = 0.15;  // relative change across the width
  double illumination_vignette = 0.10;  // relative darkening in the corners
  double read_noise = 2.0;              // grey levels (8-bit scale)
  double shot_gain = 0.05;              // variance per grey level (8-bit scale)
  double exposure_fraction = 0.0;       // motion blur: open-shutter fraction of the frame interval
  int motion_samples = 5;               // instants sampled over the exposure (when > 0)
  std::vector<DarkLine> dark_lines;     // dark bands drawn over the scene (both looks)
  // Back-lit transparent (glass) beads, RenderPositions with lens flags: the bead acts as a lens,
  // a dark ring with a bright centre. Transmission 1 - (1 - ring) e(rho; r) + (centre - ring)
  // e(rho; f r), e the erf edge, f = lens_centre_fraction.
  double lens_ring_transmission = 0.2;
  double lens_centre_transmission = 0.9;
  double lens_centre_fraction = 0.45;
  bool Validate(std::string* why) const;
};

// Renders frame `t_frame` of `flow` (CV_8UC1 or CV_16UC1). Levels are given on the 8-bit scale
// and multiplied by 257 for 16 bit.
cv::Mat Render(const KinematicFlow& flow, double t_frame, const RenderOptions& options, std::mt19937_64& rng);
// Renders explicit positions (e.g. a DEM snapshot) of beads of diameter d.
cv::Mat RenderPositions(const std::vector<double>& x_px, const std::vector<double>& y_px, double diameter_px,
                        cv::Size size, const RenderOptions& options, std::mt19937_64& rng);
// Same with one diameter per bead (polydisperse DEM snapshots; exp/video/trajectory_source.hpp).
cv::Mat RenderPositions(const std::vector<double>& x_px, const std::vector<double>& y_px,
                        const std::vector<double>& diameters_px, cv::Size size, const RenderOptions& options,
                        std::mt19937_64& rng);

// Same with a lens flag per bead (1: a transparent bead, drawn as a dark ring with a bright
// centre back-lit; RenderOptions::lens_*), e.g. a bidisperse flow of opaque and glass beads.
cv::Mat RenderPositions(const std::vector<double>& x_px, const std::vector<double>& y_px, const std::vector<double>& diameters_px,
                        const std::vector<std::uint8_t>& lens, cv::Size size, const RenderOptions& options, std::mt19937_64& rng);

// Bead centres and diameters [px] at one instant of an exposure (one diameter per bead).
struct BeadsAt {
  std::vector<double> x_px, y_px, diameters_px;
};
// Motion blur from explicit instants (e.g. DEM grains between trajectory frames,
// exp/video/trajectory_source.hpp): the time average of the scenes at `instants` (equal
// weights: the instants sample the open shutter uniformly), then illumination and noise as in
// RenderPositions. With one instant the result is RenderPositions' exactly (same pixels for the
// same rng state).
cv::Mat RenderExposure(const std::vector<BeadsAt>& instants, cv::Size size, const RenderOptions& options, std::mt19937_64& rng);

// Detections of a synthetic frame against its truth (`hopper synth compare`): true beads and
// detections are paired one to one, nearest pairs first, among pairs closer than
// max_distance_px. Counted over the evaluation area (centres at least margin_px inside the
// frame): a true bead by its true centre, a detection by its detected centre.
struct TruthMatch {
  std::int64_t truth = 0;                 // true beads in the area
  std::int64_t matched = 0;               // of those, paired with a detection
  std::int64_t detections = 0;            // detections in the area
  std::int64_t unmatched_detections = 0;  // of those, paired with no true bead (false positives)
  double sum_sq_px = 0.0, sum_dx_px = 0.0, sum_dy_px = 0.0;  // over the matched true beads (detected - true)
  void Add(const TruthMatch& other);
  double rms_px() const { return matched > 0 ? std::sqrt(sum_sq_px / static_cast<double>(matched)) : 0.0; }
};
TruthMatch MatchToTruth(const TruthFrame& truth, const std::vector<double>& x_px, const std::vector<double>& y_px, cv::Size size,
                        double margin_px, double max_distance_px);

// Isolated or touching Gaussian-free test scenes: a triangular packing of spacing `spacing_px`
// with random sub-pixel offsets (uniform in +-jitter_px) over a size.width x size.height frame.
TruthFrame RandomPacking(cv::Size size, double diameter_px, double spacing_px, double jitter_px, std::uint64_t seed);

// A triangular packing (rows along x, the first row on y = 0 starting at x = 0) of centre spacing
// `spacing_px` with independent uniform offsets in +-jitter_px in x and y, over the frame plus one
// spacing: spacing = diameter touches, spacing < diameter overlaps as soft DEM grains do.
TruthFrame TriangularPacking(cv::Size size, double spacing_px, double jitter_px, std::uint64_t seed);

}  // namespace hopper::video
