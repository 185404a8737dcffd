// Internal to exp/video: a back-lit bead model of any radial profile (the opaque disc and the
// glass lens of population.hpp), fitted by Gauss-Newton with all its neighbours in one model
// image.
//
// Model of the optical density N (locate.hpp): each bead is A P(|p - c|^2) + b over its support
// |p - c| < r + 2.5 edge_sigma, P tabulated in q = rho^2 from 0 (no plateau short cut: a lens
// has a bright centre), b a local baseline; the shadows add in N, so the frame's model is the sum
// of the beads'. Misfit (as locate.hpp): sum (N - model - b)^2 / (A^2 sum P^2) over the support.
//
#pragma once

#include <opencv2/core.hpp>

#include <vector>

#include "exp/video/population.hpp"

namespace hopper::video::detail {

// Solves the symmetric 4 x 4 system h delta = g by Cholesky (the Gauss-Newton step of a bead fit:
// x, y, amplitude, background); false when h is not positive definite (a pivot below 1e-9 (1 +
// h_ii)). delta is not checked for finiteness.
bool CholeskySolve4(const double h[4][4], const double g[4], double delta[4]);

class RadialProfile {
 public:
  // Opaque disc absorbing the fraction `absorbed` of the light: P = -ln(1 - a e) / -ln(1 - a).
  static RadialProfile Opaque(double radius_px, double edge_sigma_px, double absorbed);
  // Glass lens (population.hpp), normalised to 1 at its darkest radius.
  static RadialProfile Glass(double radius_px, double edge_sigma_px, double ring, double centre, double fraction);
  static RadialProfile For(const Population& p, double edge_sigma_px, double absorbed);
  // P(q) and dP/dq (linear interpolation of the table; 0 beyond the support).
  double Value(double q) const;
  double ValueSlope(double q, double* slope) const;
  double radius = 0.0, outer = 0.0, outer2 = 0.0;

 private:
  static constexpr double kInvStep = 16.0;  // table steps of 1/16 px^2 in q
  std::vector<double> table_;
};

struct ModelBead {
  double x = 0.0, y = 0.0, amplitude = 0.0, baseline = 0.0;
  double start_x = 0.0, start_y = 0.0;  // the candidate: a fit may not run further than max_move from it
  const RadialProfile* profile = nullptr;
};

// model += sign * A P(|p - c|^2).
void Splat(cv::Mat& model, const ModelBead& bead, double sign);

struct BeadFit {
  bool ok = false;               // false: singular normal equations or ran off (bead unchanged)
  double misfit = 0.0;           // after the steps
};

// `steps` Gauss-Newton steps for (c_x, c_y, A, b) of `bead`, which is in `model` (and stays
// there, updated). Steps capped at 1 px; a fit that would move further than max_move from the
// start keeps the last estimate.
BeadFit FitBead(const cv::Mat& values, cv::Mat& model, ModelBead* bead, int steps, double max_move);

// Misfit of `bead` (in `model`) as it is.
BeadFit Evaluate(const cv::Mat& values, const cv::Mat& model, const ModelBead& bead);

// Fraction of the disc of radius r around (x, y) inside the frame [-0.5, cols - 0.5) x
// [-0.5, rows - 0.5), counted on the pixel grid (pixel centres within r): how much of a bead cut
// by the border is visible (LocateOptions::min_visible).
double VisibleFraction(double x, double y, double r, cv::Size size);

}  // namespace hopper::video::detail
