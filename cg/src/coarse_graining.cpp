// Coarse-graining of grains and contacts onto a grid, with time averaging and block standard
// errors. Formulas and conventions are documented in cg/coarse_graining.hpp and
// docs/coarse_graining.md; this file only evaluates them.
#include "cg/coarse_graining.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "cg/kernel.hpp"
#include "core/error.hpp"
#include "core/units.hpp"
#include "core/numbers.hpp"

namespace hopper::cg {
namespace {

// Quantities accumulated per cell and snapshot, in the order of the [quantity][cell] arrays.
enum Quantity : int {
  kRho = 0,   // sum m W
  kPhi,       // sum pi r^2 W
  kPx,        // sum m vx W
  kPy,        // sum m vy W
  kKxx,       // kinetic stress (after the snapshot's rho V V is subtracted)
  kKxy,
  kKyy,
  kCxx,       // contact stress f (x) b, line integral
  kCxy,
  kCyx,
  kCyy,
  kFw,        // sum |f| W at the contact point
  kW,         // sum W at the contact point
  kQuantities
};

// Pairs (numerator, denominator) of the ratio fields, for the delta-method standard errors.
constexpr int kRatioPairs = 3;
constexpr int kRatioNum[kRatioPairs] = {kPx, kPy, kFw};
constexpr int kRatioDen[kRatioPairs] = {kRho, kRho, kW};

// Gauss-Legendre nodes and weights on [0, 1], 3 points (exact for polynomials of degree 5).
constexpr double kGlNodes[3] = {0.5 - 0.3872983346207417, 0.5, 0.5 + 0.3872983346207417};
constexpr double kGlWeights[3] = {5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0};
// Quadrature sub-intervals along a branch are no longer than this fraction of the cutoff, so
// that the kernel is close to a low-degree polynomial on each.
constexpr double kSubIntervalOfCutoff = 0.25;


// Calls fn(cell, weight) for every cell within the kernel's reach of the point (x, y); `weight`
// is the kernel value there (2D kernel for XY, 1D kernel / band height for X).
template <typename Fn>
void ForEachCell(const Options& o, const Kernel& k, double x, double y, Fn&& fn) {
  const Grid& g = o.grid;
  const double c = k.cutoff_m();
  // Points beyond the grid's reach are skipped before any index is formed (no int overflow for
  // a grain that has escaped far away).
  if (x + c < g.x0_m || x - c > g.x0_m + g.nx * g.dx_m) return;
  if (o.geometry == Geometry::kXY && (y + c < g.y0_m || y - c > g.y0_m + g.ny * g.dy_m)) return;
  const int ix0 = std::max(0, static_cast<int>(std::floor((x - c - g.x0_m) / g.dx_m - 0.5)));
  const int ix1 = std::min(g.nx - 1, static_cast<int>(std::ceil((x + c - g.x0_m) / g.dx_m - 0.5)));
  if (ix0 > ix1) return;
  if (o.geometry == Geometry::kX) {
    if (!(y >= g.y0_m && y < g.y0_m + g.dy_m)) return;
    const double inv_band = 1.0 / g.dy_m;
    for (int ix = ix0; ix <= ix1; ++ix) {
      const double w = k.W1(g.XCentre_m(ix) - x);
      if (w > 0.0) fn(static_cast<std::size_t>(ix), w * inv_band);
    }
    return;
  }
  const int iy0 = std::max(0, static_cast<int>(std::floor((y - c - g.y0_m) / g.dy_m - 0.5)));
  const int iy1 = std::min(g.ny - 1, static_cast<int>(std::ceil((y + c - g.y0_m) / g.dy_m - 0.5)));
  for (int iy = iy0; iy <= iy1; ++iy) {
    const double dy = g.YCentre_m(iy) - y;
    const std::size_t row = static_cast<std::size_t>(iy) * g.nx;
    for (int ix = ix0; ix <= ix1; ++ix) {
      const double w = k.W2(g.XCentre_m(ix) - x, dy);
      if (w > 0.0) fn(row + ix, w);
    }
  }
}


}  // namespace

bool ParseKernelType(std::string_view text, KernelType* kernel) {
  if (text == "lucy") {
    *kernel = KernelType::kLucy;
    return true;
  }
  if (text == "gauss") {
    *kernel = KernelType::kGauss;
    return true;
  }
  return false;
}

const char* ToString(KernelType kernel) { return kernel == KernelType::kLucy ? "lucy" : "gauss"; }

bool ParseGeometry(std::string_view text, Geometry* geometry) {
  if (text == "xy") {
    *geometry = Geometry::kXY;
    return true;
  }
  if (text == "x") {
    *geometry = Geometry::kX;
    return true;
  }
  return false;
}

const char* ToString(Geometry geometry) { return geometry == Geometry::kXY ? "xy" : "x"; }

bool Options::Validate(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(grid.nx >= 1)) return fail("cg.grid.nx = " + std::to_string(grid.nx) + " violates nx >= 1");
  if (!(grid.ny >= 1)) return fail("cg.grid.ny = " + std::to_string(grid.ny) + " violates ny >= 1");
  if (!(grid.dx_m > 0 && std::isfinite(grid.dx_m))) return fail("cg.grid.dx_m = " + ShortNumber(grid.dx_m) + " violates dx_m > 0");
  if (!(grid.dy_m > 0 && std::isfinite(grid.dy_m))) return fail("cg.grid.dy_m = " + ShortNumber(grid.dy_m) + " violates dy_m > 0");
  if (!std::isfinite(grid.x0_m)) return fail("cg.grid.x0_m = " + ShortNumber(grid.x0_m) + " is not finite");
  if (!std::isfinite(grid.y0_m)) return fail("cg.grid.y0_m = " + ShortNumber(grid.y0_m) + " is not finite");
  if (geometry == Geometry::kX && grid.ny != 1)
    return fail("cg.grid.ny = " + std::to_string(grid.ny) + " violates ny == 1 for geometry \"x\" (one band)");
  if (!(width_m > 0 && std::isfinite(width_m))) return fail("cg.width_m = " + ShortNumber(width_m) + " violates width_m > 0");
  if (!(block_snapshots >= 1))
    return fail("cg.block_snapshots = " + std::to_string(block_snapshots) + " violates block_snapshots >= 1");
  if (grid.cells() > (std::size_t{1} << 26))
    return fail("cg.grid has " + std::to_string(grid.cells()) + " cells, more than the limit 2^26");
  return true;
}

TimeAveragedFields::TimeAveragedFields(const Options& options) : options_(options) {
  std::string why;
  if (!options_.Validate(&why)) throw InputError(why);
  const std::size_t n = options_.grid.cells() * kQuantities;
  total_.assign(n, 0.0);
  block_.assign(n, 0.0);
  sum_b_.assign(n, 0.0);
  sum_bb_.assign(n, 0.0);
  sum_cross_.assign(options_.grid.cells() * kRatioPairs, 0.0);
  scratch_.assign(n, 0.0);
}

void TimeAveragedFields::Add(const Particles& p, const Contacts* contacts) {
  const std::size_t cells = options_.grid.cells();
  const Kernel kernel(options_.kernel, options_.width_m);
  std::fill(scratch_.begin(), scratch_.end(), 0.0);
  double* s = scratch_.data();

  if (p.n > 0) {
    HOPPER_CHECK(p.x_m && p.y_m && p.vx_m_s && p.vy_m_s && p.radius_m && p.mass_kg) << "null particle array";
  }
  for (std::size_t i = 0; i < p.n; ++i) {
    const double x = p.x_m[i], y = p.y_m[i], vx = p.vx_m_s[i], vy = p.vy_m_s[i];
    const double m = p.mass_kg[i], r = p.radius_m[i];
    if (!(std::isfinite(x) && std::isfinite(y) && std::isfinite(vx) && std::isfinite(vy)))
      throw NumericalError("cg: grain " + std::to_string(i) + " has a non-finite position or velocity (x = " + ShortNumber(x) +
                           ", y = " + ShortNumber(y) + ", vx = " + ShortNumber(vx) + ", vy = " + ShortNumber(vy) + ")");
    if (!(m > 0 && std::isfinite(m)) || !(r > 0 && std::isfinite(r)))
      throw InputError("cg: grain " + std::to_string(i) + ": mass_kg = " + ShortNumber(m) + ", radius_m = " + ShortNumber(r) +
                       " violates mass_kg > 0 and radius_m > 0");
    const double area = kPi * r * r;
    ForEachCell(options_, kernel, x, y, [&](std::size_t c, double w) {
      const double mw = m * w;
      s[kRho * cells + c] += mw;
      s[kPhi * cells + c] += area * w;
      s[kPx * cells + c] += mw * vx;
      s[kPy * cells + c] += mw * vy;
      s[kKxx * cells + c] += mw * vx * vx;
      s[kKxy * cells + c] += mw * vx * vy;
      s[kKyy * cells + c] += mw * vy * vy;
    });
  }
  // Kinetic stress about the snapshot's own mean velocity: sum m v v W - rho V V = ... - p p / rho.
  for (std::size_t c = 0; c < cells; ++c) {
    const double rho = s[kRho * cells + c];
    if (rho <= 0.0) continue;
    const double px = s[kPx * cells + c], py = s[kPy * cells + c];
    s[kKxx * cells + c] -= px * px / rho;
    s[kKxy * cells + c] -= px * py / rho;
    s[kKyy * cells + c] -= py * py / rho;
  }

  if (contacts && contacts->n > 0) {
    const Contacts& k = *contacts;
    HOPPER_CHECK(k.x_m && k.y_m && k.xi_m && k.yi_m && k.fx_N && k.fy_N && k.bx_m && k.by_m) << "null contact array";
    for (std::size_t j = 0; j < k.n; ++j) {
      const double fx = k.fx_N[j], fy = k.fy_N[j], bx = k.bx_m[j], by = k.by_m[j];
      const double xi = k.xi_m[j], yi = k.yi_m[j];
      if (!(std::isfinite(fx) && std::isfinite(fy) && std::isfinite(bx) && std::isfinite(by) && std::isfinite(xi) &&
            std::isfinite(yi) && std::isfinite(k.x_m[j]) && std::isfinite(k.y_m[j])))
        throw NumericalError("cg: contact " + std::to_string(j) + " has a non-finite force, branch or position (fx = " +
                             ShortNumber(fx) + ", fy = " + ShortNumber(fy) + ")");
      // Line integral int_0^1 W(r - r_i + s b) ds: the line from r_i to r_i - b, by composite
      // 3-point Gauss-Legendre; the weights sum to 1, so the stress integrates to f (x) b exactly.
      const double length = std::hypot(bx, by);
      const int pieces = std::max(1, static_cast<int>(std::ceil(length / (kSubIntervalOfCutoff * kernel.cutoff_m()))));
      const double sxx = fx * bx, sxy = fx * by, syx = fy * bx, syy = fy * by;
      for (int piece = 0; piece < pieces; ++piece) {
        for (int q = 0; q < 3; ++q) {
          const double t = (piece + kGlNodes[q]) / pieces;
          const double wq = kGlWeights[q] / pieces;
          ForEachCell(options_, kernel, xi - t * bx, yi - t * by, [&](std::size_t c, double w) {
            const double ww = wq * w;
            s[kCxx * cells + c] += sxx * ww;
            s[kCxy * cells + c] += sxy * ww;
            s[kCyx * cells + c] += syx * ww;
            s[kCyy * cells + c] += syy * ww;
          });
        }
      }
      const double fmag = std::hypot(fx, fy);
      ForEachCell(options_, kernel, k.x_m[j], k.y_m[j], [&](std::size_t c, double w) {
        s[kFw * cells + c] += fmag * w;
        s[kW * cells + c] += w;
      });
    }
  }

  const std::size_t n = scratch_.size();
  for (std::size_t i = 0; i < n; ++i) {
    total_[i] += s[i];
    block_[i] += s[i];
  }
  ++snapshots_;
  if (++in_block_ == options_.block_snapshots) CloseBlock();
}

void TimeAveragedFields::CloseBlock() {
  const std::size_t cells = options_.grid.cells();
  const double inv = 1.0 / in_block_;
  for (std::size_t i = 0; i < block_.size(); ++i) {
    const double b = block_[i] * inv;
    sum_b_[i] += b;
    sum_bb_[i] += b * b;
  }
  for (int r = 0; r < kRatioPairs; ++r) {
    for (std::size_t c = 0; c < cells; ++c) {
      sum_cross_[r * cells + c] += block_[kRatioNum[r] * cells + c] * inv * block_[kRatioDen[r] * cells + c] * inv;
    }
  }
  std::fill(block_.begin(), block_.end(), 0.0);
  in_block_ = 0;
  ++blocks_;
}

Fields TimeAveragedFields::Result() const {
  const std::size_t cells = options_.grid.cells();
  Fields f;
  f.grid = options_.grid;
  f.geometry = options_.geometry;
  f.kernel = options_.kernel;
  f.width_m = options_.width_m;
  f.snapshots = snapshots_;
  f.blocks = blocks_;
  const double inv_n = snapshots_ > 0 ? 1.0 / snapshots_ : 0.0;
  const int nb = blocks_;

  auto mean = [&](int q, std::size_t c) { return total_[q * cells + c] * inv_n; };
  auto plain_se = [&](int q, std::size_t c) {
    if (nb < 2) return kNaN;
    const double sb = sum_b_[q * cells + c], sbb = sum_bb_[q * cells + c];
    const double var = std::max(0.0, (sbb - sb * sb / nb) / (nb - 1));
    return std::sqrt(var / nb);
  };
  // Delta method for a = <num>/<den>: d_k = num_k - a den_k over blocks, se = sd(d)/(sqrt(nb) <den>).
  auto ratio = [&](int pair, std::size_t c, double* value, double* se) {
    const int qn = kRatioNum[pair], qd = kRatioDen[pair];
    const double den = mean(qd, c);
    if (!(den > 0.0)) {
      *value = 0.0;
      *se = kNaN;
      return;
    }
    const double a = mean(qn, c) / den;
    *value = a;
    if (nb < 2) {
      *se = kNaN;
      return;
    }
    const double sn = sum_b_[qn * cells + c], sd = sum_b_[qd * cells + c];
    const double snn = sum_bb_[qn * cells + c], sdd = sum_bb_[qd * cells + c];
    const double snd = sum_cross_[pair * cells + c];
    const double sum_d = sn - a * sd;
    const double sum_dd = snn - 2.0 * a * snd + a * a * sdd;
    const double var = std::max(0.0, (sum_dd - sum_d * sum_d / nb) / (nb - 1));
    const double den_blocks = sd / nb;
    *se = den_blocks > 0.0 ? std::sqrt(var / nb) / den_blocks : kNaN;
  };

  auto fill_plain = [&](int q, std::vector<double>* v, std::vector<double>* se) {
    v->resize(cells);
    se->resize(cells);
    for (std::size_t c = 0; c < cells; ++c) {
      (*v)[c] = mean(q, c);
      (*se)[c] = plain_se(q, c);
    }
  };
  auto fill_ratio = [&](int pair, std::vector<double>* v, std::vector<double>* se) {
    v->resize(cells);
    se->resize(cells);
    for (std::size_t c = 0; c < cells; ++c) ratio(pair, c, &(*v)[c], &(*se)[c]);
  };
  fill_plain(kRho, &f.density_kg_m2, &f.density_kg_m2_se);
  fill_plain(kPhi, &f.packing_fraction, &f.packing_fraction_se);
  fill_ratio(0, &f.vx_m_s, &f.vx_m_s_se);
  fill_ratio(1, &f.vy_m_s, &f.vy_m_s_se);
  fill_plain(kKxx, &f.kinetic_stress_xx_N_m, &f.kinetic_stress_xx_N_m_se);
  fill_plain(kKxy, &f.kinetic_stress_xy_N_m, &f.kinetic_stress_xy_N_m_se);
  fill_plain(kKyy, &f.kinetic_stress_yy_N_m, &f.kinetic_stress_yy_N_m_se);
  fill_plain(kCxx, &f.contact_stress_xx_N_m, &f.contact_stress_xx_N_m_se);
  fill_plain(kCxy, &f.contact_stress_xy_N_m, &f.contact_stress_xy_N_m_se);
  fill_plain(kCyx, &f.contact_stress_yx_N_m, &f.contact_stress_yx_N_m_se);
  fill_plain(kCyy, &f.contact_stress_yy_N_m, &f.contact_stress_yy_N_m_se);
  fill_ratio(2, &f.contact_force_N, &f.contact_force_N_se);
  return f;
}

Fields CoarseGrain(const Options& options, const Particles& particles, const Contacts* contacts) {
  TimeAveragedFields avg(options);
  avg.Add(particles, contacts);
  return avg.Result();
}

}  // namespace hopper::cg
