// Outlet profiles and the transition height, computed from coarse-grained Fields (docs/coarse_graining.md).
//
// Outlet profiles (Janda, Zuriguel & Maza, PRL 108 (2012) 248001): across the outlet of width
// D = 2R centred at x_c, from fields in a band just above the outlet line (Geometry::kX, or
// one row of an XY grid):
//   phi(x), v_y(x) and the mass flux j(x) = rho(x) v_y(x) [kg/(m s)] (negative downwards);
//   phi_c, v_c = values at x_c (linear interpolation between cell centres);
//   normalised forms phi/phi_c and v/v_c against x/R, which collapse for different outlets.
// Janda's forms: v/v_c = sqrt(1 - (x/R)^2), phi/phi_c = (1 - (x/R)^2)^(1/nu).
// nu is estimated by weighted linear least squares (GSL gsl_fit_wlinear) of
// ln phi = ln phi_c + (1/nu) ln(1 - (x/R)^2) on the cells with |x/R| <= max_abs_x_over_R,
// weights 1/se(ln phi)^2 = (phi/se(phi))^2 (unweighted gsl_fit_linear when errors are missing);
// phi_c is fitted too, so the noise of the centre cell does not bias nu. se(nu) = se(1/nu) nu^2,
// scaled by sqrt(chi2/dof) when that exceeds 1.
//
// Transition height H_Tr (mass flow far up, funnel flow near the outlet): on an XY grid of
// square cells (5 mm in the source study), downward speeds V = -v_y in the column whose centre
// is nearest x_c (V_C) and the two columns next to the side walls (V_W, their mean);
// dV(y) = V_C - V_W. Scanning upward from the row of largest dV (above the outlet line),
// H_Tr is the height above the outlet line where dV first falls below `fraction` (5 %) of the
// largest dV, interpolated linearly between the two rows that bracket the crossing.
// Its standard error propagates the standard errors of V through that interpolation (first
// order); the grid resolution dy / sqrt(12) is reported separately.
// Rows without data are ignored (counted in `rows_skipped`): a row is skipped when one of its
// three velocities (centre, two wall columns) is not finite, or — when at least one row above
// the outlet line has finite errors — when its dV error is NaN (the coarse-graining's mark of
// cells that no grain visited, e.g. above the pile). The crossing is then interpolated between
// the nearest rows with data. Only when no row has a finite error (fewer than 2 blocks) are
// all rows with finite velocities used, and height_se_m is NaN.
//
//   hopper::cg::OutletProfile p = hopper::cg::ExtractOutletProfile(band_fields, 0.039, 0.018);
//   hopper::cg::JandaFit j = hopper::cg::FitJanda(p, 0.9);
//   hopper::cg::TransitionHeight h = hopper::cg::FindTransitionHeight(grid_fields, {0.039, 0.0, 0.078, 0.025});
#pragma once

#include <string>
#include <vector>

#include "cg/coarse_graining.hpp"

namespace hopper::cg {

struct OutletProfile {
  double centre_x_m = 0.0, radius_m = 0.0;
  double y_band_m = 0.0;  // centre of the band (or row) used
  std::vector<double> x_m, phi, phi_se, vy_m_s, vy_m_s_se, flux_kg_m_s, flux_kg_m_s_se;
  double phi_c = 0.0, phi_c_se = 0.0, vy_c_m_s = 0.0, vy_c_m_s_se = 0.0;
  std::vector<double> x_over_R, phi_over_phi_c, v_over_v_c;  // normalised forms
};

// Uses row `row` of `fields` (0 for the X geometry). Cells are kept when |x - x_c| <= R.
// InputError when the outlet does not lie inside the grid, or phi_c / v_c is zero.
OutletProfile ExtractOutletProfile(const Fields& fields, double centre_x_m, double outlet_width_m, int row = 0);

// The centre values and normalised forms of a profile whose points (x_m, phi, vy_m_s with their
// standard errors), centre_x_m and radius_m are set: phi_c, v_c by CentreValue over the points,
// then x/R, phi/phi_c, v/v_c. The one definition used by ExtractOutletProfile and by the video's
// profile from tracks (exp/video/outlet_profile.hpp). InputError when phi_c <= 0 or v_c = 0.
void NormaliseOutletProfile(OutletProfile* profile);

// Value at x_c of a profile sampled at increasing x: linear interpolation between the two points
// with finite values that bracket x_c (the end point when x_c lies outside), its standard error
// with the same weights (the two points independent). NaN when no value is finite.
void CentreValue(const std::vector<double>& x, const std::vector<double>& v, const std::vector<double>& se, double x_c,
                 double* value, double* value_se);

struct JandaFit {
  bool ok = false;
  std::string message;   // why not ok
  double nu = 0.0, nu_se = 0.0;
  double phi_c = 0.0, phi_c_se = 0.0;  // fitted centre value
  double chi2_per_dof = 0.0;       // of the ln phi fit (NaN when unweighted)
  int points = 0;
  double v_rms_deviation = 0.0;    // rms of v/v_c - sqrt(1 - (x/R)^2) over the same cells
};
JandaFit FitJanda(const OutletProfile& profile, double max_abs_x_over_R = 0.9);

struct TransitionGeometry {
  double centre_x_m = 0.0;      // outlet centre
  double left_wall_x_m = 0.0;   // x of the left side wall
  double right_wall_x_m = 0.0;  // x of the right side wall
  double outlet_y_m = 0.0;      // height of the outlet line (baffles)
  double fraction = 0.05;       // threshold as a fraction of the largest dV
};

struct TransitionHeight {
  bool ok = false;
  std::string message;
  double height_m = 0.0;       // above the outlet line
  double height_se_m = 0.0;    // propagated from the velocity standard errors (NaN if none)
  double resolution_m = 0.0;   // dy / sqrt(12)
  double max_dv_m_s = 0.0;
  int rows_skipped = 0;        // rows above the outlet line without data (see above)
  std::vector<double> y_m, dv_m_s, dv_m_s_se;  // the dV(y) profile above the outlet line (rows with data)
};
TransitionHeight FindTransitionHeight(const Fields& fields, const TransitionGeometry& geometry);

}  // namespace hopper::cg
