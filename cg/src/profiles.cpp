// Outlet profiles (phi, v_y, flux across the outlet and their normalised forms), the Janda et
// al. 2012 exponent nu, and the transition height H_Tr. Definitions in cg/profiles.hpp.
#include "cg/profiles.hpp"

#include <gsl/gsl_fit.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "core/error.hpp"
#include "core/numbers.hpp"

namespace hopper::cg {
namespace {



}  // namespace

OutletProfile ExtractOutletProfile(const Fields& f, double centre_x_m, double outlet_width_m, int row) {
  const Grid& g = f.grid;
  if (!(outlet_width_m > 0))
    throw InputError("outlet profile: outlet_width_m = " + ShortNumber(outlet_width_m) + " violates outlet_width_m > 0");
  if (row < 0 || row >= g.ny)
    throw InputError("outlet profile: row = " + std::to_string(row) + " violates 0 <= row < ny = " + std::to_string(g.ny));
  const double radius = 0.5 * outlet_width_m;
  if (centre_x_m - radius < g.x0_m - 1e-12 || centre_x_m + radius > g.x0_m + g.nx * g.dx_m + 1e-12)
    throw InputError("outlet profile: outlet [" + ShortNumber(centre_x_m - radius) + ", " + ShortNumber(centre_x_m + radius) +
                     "] m does not lie inside the grid [" + ShortNumber(g.x0_m) + ", " + ShortNumber(g.x0_m + g.nx * g.dx_m) + "] m");
  OutletProfile p;
  p.centre_x_m = centre_x_m;
  p.radius_m = radius;
  p.y_band_m = g.YCentre_m(row);

  // Flux j = rho v_y and its standard error: se(j) = sqrt((v se_rho)^2 + (rho se_v)^2) (first order,
  // the correlation of rho and v neglected).
  for (int ix = 0; ix < g.nx; ++ix) {
    const double x = g.XCentre_m(ix);
    if (std::fabs(x - centre_x_m) > radius * (1.0 + 1e-9)) continue;  // keep cells exactly at the edge
    const std::size_t c = f.Index(ix, row);
    p.x_m.push_back(x);
    p.phi.push_back(f.packing_fraction[c]);
    p.phi_se.push_back(f.packing_fraction_se[c]);
    p.vy_m_s.push_back(f.vy_m_s[c]);
    p.vy_m_s_se.push_back(f.vy_m_s_se[c]);
    const double rho = f.density_kg_m2[c], v = f.vy_m_s[c];
    p.flux_kg_m_s.push_back(rho * v);
    p.flux_kg_m_s_se.push_back(std::hypot(v * f.density_kg_m2_se[c], rho * f.vy_m_s_se[c]));
  }
  if (p.x_m.empty())
    throw InputError("outlet profile: no cell centre lies within the outlet (width " + ShortNumber(outlet_width_m) +
                     " m, cells of " + ShortNumber(g.dx_m) + " m)");
  NormaliseOutletProfile(&p);
  return p;
}

void CentreValue(const std::vector<double>& x, const std::vector<double>& v, const std::vector<double>& se, double x_c,
                 double* value, double* value_se) {
  *value = *value_se = kNaN;
  std::vector<std::size_t> k;  // the points with a finite value
  for (std::size_t i = 0; i < x.size() && i < v.size(); ++i)
    if (std::isfinite(v[i])) k.push_back(i);
  if (k.empty()) return;
  auto err = [&](std::size_t i) { return i < se.size() ? se[i] : kNaN; };
  if (x_c <= x[k.front()] || k.size() == 1) {
    *value = v[k.front()], *value_se = err(k.front());
    return;
  }
  if (x_c >= x[k.back()]) {
    *value = v[k.back()], *value_se = err(k.back());
    return;
  }
  std::size_t j = 1;
  while (x[k[j]] < x_c) ++j;
  const std::size_t i0 = k[j - 1], i1 = k[j];
  const double t = (x_c - x[i0]) / (x[i1] - x[i0]);
  *value = (1.0 - t) * v[i0] + t * v[i1];
  *value_se = std::sqrt((1.0 - t) * (1.0 - t) * err(i0) * err(i0) + t * t * err(i1) * err(i1));
}

void NormaliseOutletProfile(OutletProfile* profile) {
  OutletProfile& p = *profile;
  CentreValue(p.x_m, p.phi, p.phi_se, p.centre_x_m, &p.phi_c, &p.phi_c_se);
  CentreValue(p.x_m, p.vy_m_s, p.vy_m_s_se, p.centre_x_m, &p.vy_c_m_s, &p.vy_c_m_s_se);
  if (!(p.phi_c > 0))
    throw InputError("outlet profile: packing fraction at the outlet centre is " + ShortNumber(p.phi_c) +
                     " (no grains in the band at y = " + ShortNumber(p.y_band_m) + " m)");
  if (p.vy_c_m_s == 0.0)
    throw InputError("outlet profile: v_y at the outlet centre is 0 (no flow in the band at y = " + ShortNumber(p.y_band_m) +
                     " m)");
  p.x_over_R.clear(), p.phi_over_phi_c.clear(), p.v_over_v_c.clear();
  for (std::size_t k = 0; k < p.x_m.size(); ++k) {
    p.x_over_R.push_back((p.x_m[k] - p.centre_x_m) / p.radius_m);
    p.phi_over_phi_c.push_back(p.phi[k] / p.phi_c);
    p.v_over_v_c.push_back(p.vy_m_s[k] / p.vy_c_m_s);
  }
}

JandaFit FitJanda(const OutletProfile& p, double max_abs_x_over_R) {
  JandaFit fit;
  std::vector<double> xs, ys, ws;
  bool weighted = true;
  double v_sq = 0.0;
  for (std::size_t k = 0; k < p.x_over_R.size(); ++k) {
    const double u = p.x_over_R[k];
    if (std::fabs(u) > max_abs_x_over_R) continue;
    const double s = 1.0 - u * u;
    if (!(s > 0) || !(p.phi[k] > 0)) continue;
    xs.push_back(std::log(s));
    ys.push_back(std::log(p.phi[k]));
    // se(ln phi) = se(phi) / phi.
    const double se = p.phi_se[k] / p.phi[k];
    if (!(se > 0) || !std::isfinite(se)) weighted = false;
    ws.push_back(std::isfinite(se) && se > 0 ? 1.0 / (se * se) : 1.0);
    const double dv = p.v_over_v_c[k] - std::sqrt(s);
    v_sq += dv * dv;
  }
  fit.points = static_cast<int>(xs.size());
  if (fit.points < 3) {
    fit.message = "Janda fit: " + std::to_string(fit.points) + " usable cells within |x/R| <= " +
                  ShortNumber(max_abs_x_over_R) + " (need >= 3; refine the grid)";
    return fit;
  }
  fit.v_rms_deviation = std::sqrt(v_sq / fit.points);
  // ln phi = ln phi_c + (1/nu) ln(1 - (x/R)^2): a straight line, intercept ln phi_c, slope 1/nu.
  double c0 = 0, c1 = 0, cov00 = 0, cov01 = 0, cov11 = 0, sumsq = 0;
  const int status =
      weighted ? gsl_fit_wlinear(xs.data(), 1, ws.data(), 1, ys.data(), 1, xs.size(), &c0, &c1, &cov00, &cov01, &cov11, &sumsq)
               : gsl_fit_linear(xs.data(), 1, ys.data(), 1, xs.size(), &c0, &c1, &cov00, &cov01, &cov11, &sumsq);
  if (status != 0 || !std::isfinite(cov11) || !(c1 > 0)) {
    fit.message = "Janda fit: slope 1/nu = " + ShortNumber(c1) + " is not positive (phi does not fall off towards the edges)";
    return fit;
  }
  const int dof = fit.points - 2;
  double scale = 1.0;
  if (weighted) {
    // gsl_fit_wlinear's covariance assumes the weights are exact; when the scatter exceeds them
    // (chi2/dof > 1, e.g. from the kernel smoothing) the errors are scaled up by sqrt(chi2/dof).
    fit.chi2_per_dof = dof > 0 ? sumsq / dof : kNaN;
    if (dof > 0 && fit.chi2_per_dof > 1.0) scale = std::sqrt(fit.chi2_per_dof);
  } else {
    // gsl_fit_linear already estimates the covariance from the residual scatter.
    fit.chi2_per_dof = kNaN;
  }
  fit.nu = 1.0 / c1;
  fit.nu_se = scale * std::sqrt(cov11) / (c1 * c1);
  fit.phi_c = std::exp(c0);
  fit.phi_c_se = scale * std::sqrt(cov00) * fit.phi_c;
  fit.ok = true;
  return fit;
}

TransitionHeight FindTransitionHeight(const Fields& f, const TransitionGeometry& geo) {
  TransitionHeight h;
  const Grid& g = f.grid;
  if (f.geometry != Geometry::kXY || g.ny < 2) {
    h.message = "transition height: needs an XY grid with at least 2 rows";
    return h;
  }
  if (!(geo.fraction > 0 && geo.fraction < 1))
    throw InputError("transition height: fraction = " + ShortNumber(geo.fraction) + " violates 0 < fraction < 1");
  if (!(geo.left_wall_x_m < geo.centre_x_m && geo.centre_x_m < geo.right_wall_x_m))
    throw InputError("transition height: walls at " + ShortNumber(geo.left_wall_x_m) + " and " + ShortNumber(geo.right_wall_x_m) +
                     " m do not enclose the centre " + ShortNumber(geo.centre_x_m) + " m");
  auto column = [&](double x) {
    return std::clamp(static_cast<int>(std::floor((x - g.x0_m) / g.dx_m)), 0, g.nx - 1);
  };
  const int ic = column(geo.centre_x_m);
  const int il = column(geo.left_wall_x_m + 0.5 * g.dx_m);
  const int ir = column(geo.right_wall_x_m - 0.5 * g.dx_m);
  if (il == ic || ir == ic) {
    h.message = "transition height: the wall columns coincide with the centre column (grid too coarse)";
    return h;
  }
  h.resolution_m = g.dy_m / std::sqrt(12.0);
  // dV(y) = V_C - V_W with V = -v_y (downward speed); V_W = (V_left + V_right)/2.
  // Rows without data are skipped: a non-finite velocity in one of the three cells, or (when
  // any row above the outlet line has a finite error at all) a non-finite error — the
  // coarse-graining gives v = 0 with se = NaN in cells no grain visited, so such rows carry no
  // information about dV. When no row has a finite error (fewer than 2 blocks), every row
  // with finite velocities is used and the height has no standard error.
  struct Row {
    double y, dv, se;
  };
  std::vector<Row> rows;
  bool any_finite_se = false;
  for (int iy = 0; iy < g.ny; ++iy) {
    const double y = g.YCentre_m(iy);
    if (y < geo.outlet_y_m) continue;
    const double vc = -f.vy_m_s[f.Index(ic, iy)];
    const double vw = -0.5 * (f.vy_m_s[f.Index(il, iy)] + f.vy_m_s[f.Index(ir, iy)]);
    const double sc = f.vy_m_s_se[f.Index(ic, iy)];
    const double sw = 0.5 * std::hypot(f.vy_m_s_se[f.Index(il, iy)], f.vy_m_s_se[f.Index(ir, iy)]);
    const double se = std::hypot(sc, sw);
    if (!std::isfinite(vc) || !std::isfinite(vw)) {
      ++h.rows_skipped;
      continue;
    }
    if (std::isfinite(se)) any_finite_se = true;
    rows.push_back({y - geo.outlet_y_m, vc - vw, se});
  }
  const bool have_se = any_finite_se;
  for (const Row& row : rows) {
    if (have_se && !std::isfinite(row.se)) {
      ++h.rows_skipped;
      continue;
    }
    h.y_m.push_back(row.y);
    h.dv_m_s.push_back(row.dv);
    h.dv_m_s_se.push_back(have_se ? row.se : kNaN);
  }
  if (h.y_m.size() < 2) {
    h.message = "transition height: fewer than 2 grid rows with data above the outlet line y = " + ShortNumber(geo.outlet_y_m) +
                " m (" + std::to_string(h.rows_skipped) + " rows without data skipped)";
    return h;
  }
  const std::size_t kmax = std::max_element(h.dv_m_s.begin(), h.dv_m_s.end()) - h.dv_m_s.begin();
  h.max_dv_m_s = h.dv_m_s[kmax];
  if (!(h.max_dv_m_s > 0)) {
    h.message = "transition height: the centre is nowhere faster than the walls (max dV = " + ShortNumber(h.max_dv_m_s) +
                " m/s)";
    return h;
  }
  const double threshold = geo.fraction * h.max_dv_m_s;
  for (std::size_t k = kmax + 1; k < h.y_m.size(); ++k) {
    if (h.dv_m_s[k] >= threshold) continue;
    // Crossing between rows k-1 (>= T) and k (< T): H = y0 + (T - d0) dy / (d1 - d0).
    const double y0 = h.y_m[k - 1], y1 = h.y_m[k], d0 = h.dv_m_s[k - 1], d1 = h.dv_m_s[k];
    const double t = (threshold - d0) / (d1 - d0);
    h.height_m = y0 + t * (y1 - y0);
    if (have_se) {
      // dH/dd0 = -(1 - t) dy/(d1 - d0) ... first order in d0, d1 and the threshold T = fraction * max dV.
      const double slope = (y1 - y0) / (d1 - d0);
      const double dh_dd0 = -slope * (1.0 - t);
      const double dh_dd1 = -slope * t;
      const double dh_dt = slope;
      const double s0 = h.dv_m_s_se[k - 1], s1 = h.dv_m_s_se[k], st = geo.fraction * h.dv_m_s_se[kmax];
      h.height_se_m = std::sqrt(dh_dd0 * dh_dd0 * s0 * s0 + dh_dd1 * dh_dd1 * s1 * s1 + dh_dt * dh_dt * st * st);
    } else {
      h.height_se_m = kNaN;
    }
    h.ok = true;
    return h;
  }
  h.message = "transition height: dV stays above " + ShortNumber(100 * geo.fraction) + " % of its maximum " +
              ShortNumber(h.max_dv_m_s) + " m/s up to the top of the grid";
  return h;
}

}  // namespace hopper::cg
