// Bead detection with sub-pixel refinement in dense, touching packings (the "locate" stage).
//
// Pixel conventions (read these before comparing positions with anything else):
//   - origin: the CENTRE of the top-left pixel is (0, 0); pixel (col i, row j) covers
//     [i - 0.5, i + 0.5) x [j - 0.5, j + 0.5) (OpenCV's convention, not trackpy's +0.5 one);
//   - x grows to the right (columns), y grows DOWN (rows), as in the image;
//   - input Mat: one channel, CV_8UC1 or CV_16UC1 (full scale 255 / 65535) or CV_32FC1 (0..1);
//     colour frames must be converted by the caller (FrameSource does it).
//
// Two looks (Look):
//   kBackLit  — each bead is a dark disc on a bright background (shadow of an opaque sphere);
//   kFrontLit — each bead shows a bright specular spot near its centre on a darker disc
//               (coaxial or ring light; the spot is taken as the centre).
//
// Pipeline per frame:
//   1. normalise: B = the local brightness envelope (maxima over blocks of ~d, dilated, smoothed,
//      upsampled with each block's value at its centre: handles uneven illumination); back-lit
//      N = -ln(I/B), the optical density (beads ~ -ln(transmission), gaps ~ 0; overlapping
//      shadows add), front-lit N = (I - box(I, 2d)) / B (the plate ~ 0 also next to empty areas);
//   2. candidates: F = Gauss(N, sigma) with sigma = d/4 (back-lit) or the spot size (front-lit);
//      local maxima of F in a (2 k + 1)^2 window, k = round(min_separation / 2), above min_signal;
//      candidates closer than edge_margin_px to the frame border (or outside the mask) dropped;
//   3. refinement. Back-lit (beads touch; a centroid would be pulled by the neighbours): a
//      least-squares fit of the frame with all beads modelled. Each bead is A_i P(|p - c_i|), P
//      the single-bead optical-density profile -ln(1 - a e(rho)) / -ln(1 - a), e(rho) =
//      0.5 erfc((rho - r) / (sqrt(2) edge_sigma_px)), a the absorbed fraction (from the median
//      plateau); the shadows add in N, so the model of the frame is the sum of the beads'. Start:
//      c_i = vertex of the parabola through the maximum of F, A_i = mean plateau. Then, per bead,
//      one Gauss-Newton step for (c_x, c_y, A, local baseline b) on N minus the model of all the
//      other beads, over the bead's whole support (|p - c| < r + 2.5 edge_sigma); fit_sweeps such
//      sweeps (from the second on, the model follows each bead's step). Front-lit: iterative
//      centroid of the frame I (not N: B varies across spots next to empty areas) in a disc
//      window of radius 2.5 spot sigma with anti-aliased (fractional) weights at the rim and the
//      ring mean as baseline, subtracted with the window's own first moment.
//   4. goodness of fit (back-lit): misfit = sum (N - model - b)^2 / (A^2 sum P^2) over the
//      bead's support after its last step (the fraction of its model's energy left unexplained;
//      a bead ~1e-3..1e-2, a dark line, edge or shadow 0.1..5); candidates above the cut
//      (max_misfit, raised to misfit_factor x the frame's median, doubled next to the border)
//      are rejected in rounds, each round taking them out of the model and refitting their
//      neighbours (Detections::rejected_misfit counts them);
//   5. beads cut by the frame border (back-lit, edge_margin_px < 0): fitted on the visible part
//      of their disc, centre possibly outside the frame, kept when min_visible of the disc is in
//      the frame, flagged Detections::partial.
//   confidence = min(1, signal / median signal of the frame).
//
// References: Crocker & Grier, J. Colloid Interface Sci. 179 (1996) 298 (band-pass, centroid);
// trackpy `locate` (Allan et al., doi:10.5281/zenodo.1213240); fitting overlapping models of all
// objects at once as in crowded-field photometry (Stetson, PASP 99 (1987) 191, DAOPHOT).
//
//   hopper::video::LocateOptions o;
//   o.look = hopper::video::Look::kBackLit;
//   o.diameter_px = 12.0;
//   std::string why;
//   if (!o.Validate(&why)) throw hopper::InputError(why);
//   hopper::video::Detections d = hopper::video::Locate(frame, o);
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <string_view>
#include <vector>

#include "exp/video/detections.hpp"
#include "exp/video/population.hpp"

namespace hopper::video {

enum class Look { kBackLit, kFrontLit };
// "backlit" / "frontlit".
bool ParseLook(std::string_view text, Look* look);
const char* ToString(Look look);

struct LocateOptions {
  Look look = Look::kBackLit;
  double diameter_px = 12.0;       // bead diameter in pixels
  double min_separation_px = 0.0;  // 0: 0.6 diameter
  double min_signal = 0.0;         // threshold on F (normalised units); 0: 0.3 back-lit, 0.1 front-lit
  // Beads whose centre is closer to the border than this are dropped. < 0 (default): back-lit,
  // beads cut by the border are fitted with the visible part of their disc (centre possibly
  // outside the frame) and kept, flagged partial, when at least min_visible of the disc's area is
  // in the frame; front-lit, d/2 (the specular spot must be inside).
  double edge_margin_px = -1.0;
  double min_visible = 0.35;       // back-lit partial beads: least fraction of the disc inside the frame (0.35: centre up to 0.1 d outside)
  // Back-lit goodness of fit: a candidate whose misfit (the fraction of its model's energy the
  // fit leaves unexplained, Detections::misfit) exceeds the cut is not a bead and is rejected
  // (counted in Detections::rejected_misfit). The cut is max_misfit, or misfit_factor times the
  // frame's median misfit when that is larger (noise, blur), at most 5 max_misfit. 0: no cut.
  double max_misfit = 0.1;
  double misfit_factor = 6.0;
  // Back-lit, experimental (docs/video.md, "Beads crossed by a dark line"): a chain of at least 5
  // rejected candidates along a straight line is modelled as a dark band beside the beads, and
  // the rejected beads near it that then fit are kept. Off: not yet accurate enough.
  bool model_dark_bands = false;
  double edge_sigma_px = 0.8;      // back-lit disc edge width (PSF + pixel) of the bead model
  double spot_sigma_px = 0.0;      // front-lit specular spot size; 0: 0.12 diameter
  int refine_iterations = 6;       // centroid iterations at most (front-lit; back-lit without deblend); stops below 1e-3 px
  bool deblend = true;             // back-lit: fit every bead with its neighbours modelled (false: plain centroid)
  int fit_sweeps = 1;              // back-lit Gauss-Newton sweeps over all beads (2: ~30 % smaller error, ~40 % slower)
  cv::Rect roi;                    // empty: whole frame
  cv::Mat mask;                    // optional CV_8UC1 of frame size: 0 = ignore
  // Back-lit: several bead populations, each with its own model (exp/video/populations.hpp);
  // Detections::population labels each bead. Empty: one population of diameter_px. With
  // populations, diameter_px only sets the brightness envelope's block (the largest diameter).
  std::vector<Population> populations;
  // "detect.diameter_px = -3 violates diameter_px >= 3" style messages.
  bool Validate(std::string* why) const;
};

// Reusable buffers (one per thread) so that a stream of frames does not reallocate.
struct LocateWorkspace {
  cv::Mat image, envelope, normalised, filtered, dilated, model, scratch, peaks, scratch8, fixed, fixed_blurred;
};

// Sizes of what a frame shows, for the message when the configured bead size matches nothing:
// the dark (back-lit) or bright (front-lit) blobs after Otsu's threshold, each measured as twice
// the largest distance from its inside to its outline plus one pixel (the largest inscribed disc:
// one bead of a cluster of touching beads) [px]; blobs of at least 3 px across.
std::vector<double> BlobDiameters(const cv::Mat& frame, Look look);

// Detects every bead in `frame` (see the conventions above). frame/time_s of the result are
// left at 0; the caller sets them.
Detections Locate(const cv::Mat& frame, const LocateOptions& options, LocateWorkspace* workspace = nullptr);

}  // namespace hopper::video
