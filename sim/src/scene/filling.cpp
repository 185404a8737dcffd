// Hopper walls, solver options of a scene, lattice filling and settling with the outlet closed.
// Rules and equations in sim/include/sim/scene/filling.hpp.
#include "sim/scene/filling.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>
#include <thread>
#include <unordered_map>

#include "core/error.hpp"
#include "core/log.hpp"
#include "core/units.hpp"

namespace hopper::sim {

std::vector<Wall> HopperWalls(const Scene& scene, bool outlet_closed, bool lid) {
  const HopperGeometry& g = scene.geometry;
  const double d = scene.grains.diameter_m;
  const double bottom = scene.reinject.below_m - 10 * d;
  std::vector<Wall> walls;
  walls.push_back({0.0, bottom, 0.0, g.height_m});
  walls.push_back({g.width_m, bottom, g.width_m, g.height_m});
  if (outlet_closed) {
    walls.push_back({0.0, g.baffle_height_m, g.width_m, g.baffle_height_m});
  } else {
    if (g.baffle_length_m > 0) {
      walls.push_back({0.0, g.baffle_height_m, g.OutletLeft_m(), g.baffle_height_m});
      walls.push_back({g.OutletRight_m(), g.baffle_height_m, g.width_m, g.baffle_height_m});
    }
  }
  if (lid) walls.push_back({0.0, g.height_m, g.width_m, g.height_m});
  return walls;
}

SolverOptions MakeSolverOptions(const Scene& scene, int threads, bool allow_large_time_step) {
  SolverOptions o;
  o.time_step_s = scene.time.step_s;
  o.gravity_x_m_s2 = 0.0;
  o.gravity_y_m_s2 = -scene.gravity_m_s2;
  o.contact_model = ToString(EffectiveContactModel(ContactModelKind::kHertzMindlin, scene.contact.friction,
                                                   scene.contact.wall_friction));
  o.grain_material = {scene.grains.youngs_modulus_Pa, scene.grains.poisson_ratio};
  o.wall_material = o.grain_material;
  o.restitution = scene.contact.restitution;
  o.friction = scene.contact.friction;
  o.wall_restitution = scene.contact.restitution;
  o.wall_friction = scene.contact.wall_friction;
  if (scene.contact.plate_friction > 0) {
    o.plate.enabled = true;
    o.plate.mu_p = scene.contact.plate_friction;
    o.plate.normal_accel_m_s2 = kGravity_m_s2 * std::cos(DegToRad(scene.inclination_deg));
    o.plate.spring_period_steps = scene.contact.plate_spring_period_steps;
  }
  o.skin_m = scene.neighbour.skin_d * scene.grains.MaxDiameter_m();
  int t = threads > 0 ? threads : scene.threads;
  // Automatic: one thread per 4000 grains, at most every core. Small scenes lose more to the
  // per-step OpenMP barrier than they gain (measured: 274 grains on 2 threads of a loaded
  // machine ran 30x slower than on one).
  if (t <= 0) {
    const std::int64_t n = scene.kind == SceneKind::kHopper ? HopperGrainCount(scene)
                                                            : static_cast<std::int64_t>(scene.explicit_grains.size());
    const std::int64_t cores = std::max(1u, std::thread::hardware_concurrency());
    t = static_cast<int>(std::clamp<std::int64_t>(n / 4000, 1, cores));
  }
  o.threads = t;
  o.impact_speed_m_s = scene.time.impact_speed_m_s;
  o.allow_large_time_step = allow_large_time_step;
  if (scene.kind == SceneKind::kHopper) {
    const double margin = 0.05;
    o.domain = {-margin, scene.geometry.width_m + margin, scene.reinject.below_m - margin, scene.geometry.height_m + margin};
  }
  return o;
}

std::int64_t HopperGrainCount(const Scene& scene) {
  if (scene.fill.grains > 0) return scene.fill.grains;
  const HopperGeometry& g = scene.geometry;
  const double d = scene.grains.diameter_m;
  // Mean disc area for diameters uniform in d(1 ± s): π/4 d² (1 + s²/3).
  const double s = scene.grains.size_spread;
  const double area = kPi / 4 * d * d * (1 + s * s / 3);
  return std::max<std::int64_t>(1, std::llround(scene.fill.packing_fraction * g.width_m * (g.fill_height_m - g.baffle_height_m) / area));
}

namespace {

// Rows of the filling lattice (pitch a = d_max (1 + lattice_gap), rows a √3/2 apart, the first
// at y = H_b + a/2, alternate rows shifted by a/2): how many grains fit below the top of the box,
// and the height the top row of N grains reaches.
struct LatticeRows {
  std::int64_t capacity = 0;  // grains whose site keeps y + a/2 <= H
  double top_for_n_m = 0;     // y + a/2 of the row holding grain N
  std::int64_t per_row = 0;   // sites of the first row (0: narrower than one grain)
};

LatticeRows CountLatticeRows(const Scene& scene, std::int64_t n) {
  const HopperGeometry& g = scene.geometry;
  const double a = scene.grains.MaxDiameter_m() * (1 + scene.fill.lattice_gap);
  const double row_dy = a * std::sqrt(3.0) / 2;
  const auto sites_in_row = [&](int row) {
    const double x0 = a / 2 + (row % 2 ? a / 2 : 0.0);
    const double last = g.width_m - a / 2 + 1e-12;
    return last < x0 ? std::int64_t{0} : static_cast<std::int64_t>(std::floor((last - x0) / a)) + 1;
  };
  LatticeRows rows;
  rows.per_row = sites_in_row(0);
  if (rows.per_row == 0) return rows;
  std::int64_t placed = 0;
  for (int row = 0; placed < n || rows.top_for_n_m == 0; ++row) {
    const double top = g.baffle_height_m + a + row * row_dy;
    const std::int64_t k = sites_in_row(row);
    if (top <= g.height_m) rows.capacity += k;
    if (placed < n && placed + k >= n) rows.top_for_n_m = top;
    placed += k;
    if (placed >= n && top > g.height_m) break;
  }
  return rows;
}

// The refusal of a pile that does not fit, at the key that sets N (fill.grains or
// geometry.fill_height_mm), with how many fit and the height N would need.
[[noreturn]] void ThrowTooManyGrains(const Scene& scene, std::int64_t n, std::int64_t fit, double needed_height_m,
                                     const char* how) {
  const std::string where = scene.fill.grains_where.empty() ? scene.path : scene.fill.grains_where;
  throw InputError(fmt::format(
      "{}: {} grains do not fit in the box: {} holds about {} of them below geometry.height_mm = {:.1f}, and {} grains "
      "need geometry.height_mm >= {:.1f}; {}",
      where, n, how, fit, MToMm(scene.geometry.height_m), n, MToMm(needed_height_m),
      scene.fill.grains > 0 ? "lower fill.grains or raise geometry.height_mm"
                            : "lower geometry.fill_height_mm (or fill.packing_fraction) or raise geometry.height_mm"));
}

}  // namespace

std::vector<LatticeSite> LatticeFill(const Scene& scene) {
  HOPPER_CHECK(scene.kind == SceneKind::kHopper);
  const HopperGeometry& g = scene.geometry;
  const double d_max = scene.grains.MaxDiameter_m();
  const double a = d_max * (1 + scene.fill.lattice_gap);
  const double row_dy = a * std::sqrt(3.0) / 2;
  const double jitter = scene.fill.jitter * d_max;
  const std::int64_t n = HopperGrainCount(scene);
  const LatticeRows rows = CountLatticeRows(scene, n);
  if (rows.per_row == 0)
    throw InputError(fmt::format("{}: geometry.width_mm = {} is too narrow for one grain of diameter {} mm", scene.path,
                                 MToMm(g.width_m), MToMm(d_max)));
  if (rows.capacity < n) ThrowTooManyGrains(scene, n, rows.capacity, rows.top_for_n_m, "the filling lattice");
  std::mt19937_64 rng(scene.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<LatticeSite> sites;
  sites.reserve(static_cast<std::size_t>(n));
  for (int row = 0; static_cast<std::int64_t>(sites.size()) < n; ++row) {
    const double y = g.baffle_height_m + a / 2 + row * row_dy;
    const double x0 = a / 2 + (row % 2 ? a / 2 : 0.0);
    for (double x = x0; x <= g.width_m - a / 2 + 1e-12 && static_cast<std::int64_t>(sites.size()) < n; x += a) {
      // Jitter uniform in a disc of radius `jitter`, so neighbours keep a gap >= a − 2 jitter − d_max > 0.
      const double rho = jitter * std::sqrt(unit(rng)), phi = 2 * kPi * unit(rng);
      const double diameter = scene.grains.diameter_m * (1 + scene.grains.size_spread * (2 * unit(rng) - 1));
      sites.push_back({x + rho * std::cos(phi), y + rho * std::sin(phi), 0.5 * diameter});
    }
  }
  return sites;
}

std::vector<double> FillDiameters(const Scene& scene) {
  const std::int64_t n = HopperGrainCount(scene);
  std::mt19937_64 rng(scene.seed ^ 0x5bd1e995a1b2c3d4ull);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<double> d(static_cast<std::size_t>(n));
  for (double& v : d) v = scene.grains.diameter_m * (1 + scene.grains.size_spread * (2 * unit(rng) - 1));
  return d;
}

namespace {

// The pile of the geometric deposition, with its grains filed in columns of width 2 r_max for
// the searches (a dropped grain only meets grains of its own and the neighbouring columns).
class DepositPile {
 public:
  static constexpr double kContactGap = 1e-4;  // contact distance (r_i + r_j)(1 + kContactGap)

  DepositPile(double width_m, double floor_m, double r_max_m) : width_(width_m), floor_(floor_m), r_max_(r_max_m) {
    cell_ = 2 * r_max_;
    columns_.resize(static_cast<std::size_t>(std::ceil(width_ / cell_)) + 1);
  }

  // Drops a grain of radius r at x; adds it at its resting place, which it returns.
  LatticeSite Drop(double x, double r, std::mt19937_64& rng) {
    double y = std::numeric_limits<double>::infinity();
    std::int64_t exclude = -1;
    for (int fall = 0; fall < 1000; ++fall) {
      std::int64_t hit = -1;
      y = FallTo(x, y, r, exclude, &hit);
      if (hit < 0) break;  // on the floor
      bool fell_off = false;
      if (Roll(hit, r, rng, &x, &y, &fell_off, &exclude) || !fell_off) break;
    }
    Add(x, y, r);
    return {x, y, r};
  }

 private:
  double Reach(double r, std::size_t j) const { return (r + r_[j]) * (1 + kContactGap); }

  template <typename F>
  void ForNear(double x, double half_width, F&& f) const {
    const auto lo = static_cast<std::int64_t>(std::floor((x - half_width) / cell_));
    const auto hi = static_cast<std::int64_t>(std::floor((x + half_width) / cell_));
    for (std::int64_t c = std::max<std::int64_t>(0, lo); c <= std::min<std::int64_t>(hi, columns_.size() - 1); ++c)
      for (std::size_t j : columns_[c]) f(j);
  }

  void Add(double x, double y, double r) {
    const auto c = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(x / cell_)), 0, columns_.size() - 1);
    columns_[c].push_back(x_.size());
    x_.push_back(x), y_.push_back(y), r_.push_back(r);
  }

  // Height where a disc of radius r falling vertically at x from y first touches the floor or a
  // grain (other than `exclude`); *hit = that grain, or −1 for the floor.
  double FallTo(double x, double y_from, double r, std::int64_t exclude, std::int64_t* hit) const {
    double best = floor_ + r;
    *hit = -1;
    ForNear(x, r + r_max_, [&](std::size_t j) {
      if (static_cast<std::int64_t>(j) == exclude) return;
      const double s = Reach(r, j), dx = x_[j] - x;
      if (std::abs(dx) >= s) return;
      const double yc = y_[j] + std::sqrt(s * s - dx * dx);
      if (yc <= y_from + 1e-12 * s && yc > best) best = yc, *hit = static_cast<std::int64_t>(j);
    });
    return best;
  }

  // Rolls a disc of radius r at (*x, *y), touching grain `j`, down around its supports. Returns
  // true when it came to rest (two grains, grain and wall, or floor); false with *fell_off when
  // it passed a support's equator (it falls again from there, *exclude = that support).
  bool Roll(std::int64_t j_in, double r, std::mt19937_64& rng, double* x, double* y, bool* fell_off, std::int64_t* exclude) {
    std::size_t j = static_cast<std::size_t>(j_in);
    for (int step = 0; step < 1000; ++step) {
      const double s = Reach(r, j);
      const double dx0 = *x - x_[j];
      const double dir = dx0 > 1e-12 * s ? 1.0 : dx0 < -1e-12 * s ? -1.0 : (rng() & 1 ? 1.0 : -1.0);
      // φ: angle from the top of grain j towards `dir`, from φ0 up to π/2 (the equator).
      const double phi0 = std::atan2(dir * dx0, *y - y_[j]);
      double best = kPi / 2;
      int kind = 0;  // 0 equator, 1 wall, 2 floor, 3 grain
      std::int64_t other = -1;
      const double wall_x = dir > 0 ? width_ - r : r;
      const double sw = dir * (wall_x - x_[j]) / s;
      if (sw >= std::sin(phi0) && sw <= 1) {
        const double phi = std::asin(std::max(sw, 0.0));
        if (phi >= phi0 && phi < best) best = phi, kind = 1;
      }
      const double cf = (floor_ + r - y_[j]) / s;
      if (cf >= 0 && cf <= std::cos(phi0)) {
        const double phi = std::acos(cf);
        if (phi >= phi0 && phi < best) best = phi, kind = 2;
      }
      ForNear(x_[j], 2 * s + 2 * r_max_, [&](std::size_t k) {
        if (k == j) return;
        const double sk = Reach(r, k);
        const double ex = x_[k] - x_[j], ey = y_[k] - y_[j];
        if (std::abs(ey) >= s + sk) return;
        const double dist = std::hypot(ex, ey);
        if (dist >= s + sk || dist <= std::abs(s - sk) || dist == 0) return;
        // Points at distance s from j and sk from k: along e by a, ± h across.
        const double a = (s * s - sk * sk + dist * dist) / (2 * dist);
        const double h = std::sqrt(std::max(0.0, s * s - a * a));
        for (double side : {-1.0, 1.0}) {
          const double px = x_[j] + (a * ex - side * h * ey) / dist, py = y_[j] + (a * ey + side * h * ex) / dist;
          const double phi = std::atan2(dir * (px - x_[j]), py - y_[j]);
          if (phi < phi0 - 1e-9 || phi >= best) continue;
          // At φ0 itself the grain already touches k: an event only if rolling on moves into k.
          if (phi < phi0 + 1e-9) {
            const double tx = dir * std::cos(phi0), ty = -std::sin(phi0);
            if ((*x - x_[k]) * tx + (*y - y_[k]) * ty >= 0) continue;
          }
          best = phi, kind = 3, other = static_cast<std::int64_t>(k);
        }
      });
      *x = x_[j] + dir * s * std::sin(best);
      *y = y_[j] + s * std::cos(best);
      if (kind == 1 || kind == 2) return true;
      if (kind == 0) {
        *fell_off = true;
        *exclude = static_cast<std::int64_t>(j);
        return false;
      }
      const std::size_t k = static_cast<std::size_t>(other);
      // At rest between its two supports, or wedged under k (touching k below its centre);
      // beyond k it rolls on around k.
      if ((*x - x_[j]) * (*x - x_[k]) < 0 || *y <= y_[k]) return true;
      j = k;
    }
    *fell_off = false;
    return true;  // (never reached in practice) stop where it is: it overlaps nothing
  }

  double width_, floor_, r_max_, cell_;
  std::vector<std::vector<std::size_t>> columns_;
  std::vector<double> x_, y_, r_;
};

}  // namespace

std::vector<LatticeSite> DepositFill(const Scene& scene) {
  HOPPER_CHECK(scene.kind == SceneKind::kHopper);
  const HopperGeometry& g = scene.geometry;
  const std::vector<double> diameters = FillDiameters(scene);
  std::mt19937_64 rng(scene.seed ^ 0x2545f4914f6cdd1dull);
  DepositPile pile(g.width_m, g.baffle_height_m, 0.5 * scene.grains.MaxDiameter_m());
  std::vector<LatticeSite> sites;
  sites.reserve(diameters.size());
  for (double dia : diameters) {
    const double r = 0.5 * dia;
    std::uniform_real_distribution<double> pick_x(r, g.width_m - r);
    const double x = pick_x(rng);
    sites.push_back(pile.Drop(x, r, rng));
    if (sites.back().y_m + r > g.height_m) {
      // The pile so far (sites.size() − 1 grains below the top) scales to the height N need.
      const auto fit = static_cast<std::int64_t>(sites.size()) - 1;
      const auto n = static_cast<std::int64_t>(diameters.size());
      const double needed = g.baffle_height_m + (g.height_m - g.baffle_height_m) * static_cast<double>(n) / std::max<double>(1, fit);
      ThrowTooManyGrains(scene, n, fit, needed, "the deposited pile");
    }
  }
  return sites;
}

double MaxOverlap_m(const Particles& p, const std::vector<Wall>& walls) {
  const std::size_t n = p.size();
  if (n == 0) return 0.0;
  double r_max = 0;
  for (double r : p.radius_m) r_max = std::max(r_max, r);
  const double cell = 2 * r_max;
  std::unordered_map<std::int64_t, std::vector<std::size_t>> cells;
  const auto key = [](std::int64_t cx, std::int64_t cy) { return cx * 4000037 + cy; };
  for (std::size_t i = 0; i < n; ++i)
    cells[key(std::llround(std::floor(p.x_m[i] / cell)), std::llround(std::floor(p.y_m[i] / cell)))].push_back(i);
  double worst = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const std::int64_t cx = std::llround(std::floor(p.x_m[i] / cell)), cy = std::llround(std::floor(p.y_m[i] / cell));
    for (std::int64_t dx = -1; dx <= 1; ++dx)
      for (std::int64_t dy = -1; dy <= 1; ++dy) {
        const auto it = cells.find(key(cx + dx, cy + dy));
        if (it == cells.end()) continue;
        for (std::size_t j : it->second) {
          if (j <= i) continue;
          const double dist = std::hypot(p.x_m[i] - p.x_m[j], p.y_m[i] - p.y_m[j]);
          worst = std::max(worst, p.radius_m[i] + p.radius_m[j] - dist);
        }
      }
    for (const Wall& w : walls) {
      double qx, qy;
      ClosestPointOnWall(w, p.x_m[i], p.y_m[i], &qx, &qy);
      worst = std::max(worst, p.radius_m[i] - std::hypot(p.x_m[i] - qx, p.y_m[i] - qy));
    }
  }
  return worst;
}

namespace {

// Settles the pile in the solver (outlet closed): chunks of 2 ms until the rms speed is below
// settle_speed_m_s after at least t_min_s of settling, or settle_max_s of settling passed.
void Settle(const Scene& scene, Solver& solver, double t_min_s, FillReport* report) {
  const std::int64_t chunk = std::max<std::int64_t>(100, std::llround(2e-3 / solver.options().time_step_s));
  const double start_s = solver.time_s();
  const std::size_t n = solver.particles().size();
  for (;;) {
    const StepStatus status = solver.Run(chunk);
    if (!status.ok()) throw NumericalError(fmt::format("while filling with the outlet closed: {}", status.message));
    const Particles& p = solver.particles();
    double v2 = 0;
    for (std::size_t i = 0; i < n; ++i) v2 += p.vx_m_s[i] * p.vx_m_s[i] + p.vy_m_s[i] * p.vy_m_s[i];
    report->rms_speed_m_s = std::sqrt(v2 / static_cast<double>(n));
    const double settled_for = solver.time_s() - start_s;
    LogDebug("filling: settling for {:.4f} s, rms speed {:.3g} m/s (settled below {} m/s after >= {:.4f} s)", settled_for,
             report->rms_speed_m_s, scene.fill.settle_speed_m_s, t_min_s);
    if (settled_for >= t_min_s && report->rms_speed_m_s < scene.fill.settle_speed_m_s) {
      report->settled = true;
      break;
    }
    if (settled_for >= scene.fill.settle_max_s) break;
  }
}

// Creates one batch of the pour: up to `want` of the next diameters at random positions in the
// band [band_lo, band_hi] overlapping no grain of `p` (random sequential addition, at most 100
// tries per grain), moving down at pour_speed_m_s. Returns how many were created.
std::size_t AddPourBatch(const Scene& scene, const std::vector<double>& diameters, std::size_t next, std::size_t want,
                         double band_lo, double band_hi, std::mt19937_64& rng, Particles* p) {
  const double W = scene.geometry.width_m;
  std::vector<std::size_t> near;  // grains reaching into the band (before the batch) and the batch
  for (std::size_t i = 0; i < p->size(); ++i)
    if (p->y_m[i] + p->radius_m[i] > band_lo) near.push_back(i);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::size_t made = 0;
  for (std::int64_t tries = 0; made < want && next + made < diameters.size() && tries < 100 * static_cast<std::int64_t>(want); ++tries) {
    const double r = 0.5 * diameters[next + made];
    const double x = r + (W - 2 * r) * unit(rng), y = band_lo + r + (band_hi - band_lo - 2 * r) * unit(rng);
    bool free = true;
    for (std::size_t j : near) {
      const double dx = p->x_m[j] - x, dy = p->y_m[j] - y, reach = p->radius_m[j] + r;
      if (dx * dx + dy * dy < reach * reach) {
        free = false;
        break;
      }
    }
    if (!free) continue;
    p->Add(x, y, r, scene.grains.density_kg_m3, 0.0, -scene.fill.pour_speed_m_s);
    near.push_back(p->size() - 1);
    ++made;
  }
  return made;
}

// "pour": batches into the insertion band until all N are created, each batch given the time
// to fall through the band, then settling. Returns the settled grains.
Particles Pour(const Scene& scene, const SolverOptions& options, FillReport* report) {
  const HopperGeometry& g = scene.geometry;
  const double d = scene.grains.diameter_m;
  const std::vector<double> diameters = FillDiameters(scene);
  const double band_hi = g.height_m - 0.01 * d;
  const double band_lo = std::max(g.fill_height_m, g.height_m - scene.fill.pour_band_d * d);
  const double mean_area = kPi / 4 * d * d * (1 + scene.grains.size_spread * scene.grains.size_spread / 3);
  const auto per_batch = static_cast<std::size_t>(
      std::max<double>(1.0, std::floor(scene.fill.pour_fraction * g.width_m * (band_hi - band_lo) / mean_area)));
  // Free-fall time through the band for a grain created at its top: the batch has left it then
  // (grains slowed by collisions and pile grains reaching into the band are avoided by the next batch).
  const double v0 = scene.fill.pour_speed_m_s, gs = std::max(scene.gravity_m_s2, 1e-9);
  const auto fall_time = [&](double h) { return (-v0 + std::sqrt(v0 * v0 + 2 * gs * h)) / gs; };
  const std::int64_t batch_steps = std::max<std::int64_t>(1, std::llround(fall_time(band_hi - band_lo) / options.time_step_s));
  std::mt19937_64 rng(scene.seed ^ 0x2545f4914f6cdd1dull);
  World world;
  std::size_t next = 0;
  int empty_batches = 0;
  while (next < diameters.size()) {
    const std::size_t made = AddPourBatch(scene, diameters, next, per_batch, band_lo, band_hi, rng, &world.particles);
    next += made;
    ++report->pour_batches;
    empty_batches = made == 0 ? empty_batches + 1 : 0;
    if (empty_batches >= 5)
      throw InputError(fmt::format(
          "{}: the poured pile fills the insertion band (y > {:.1f} mm) with {} of {} grains created; raise "
          "geometry.height_mm or fill.pour_band_d, lower geometry.fill_height_mm (or fill.grains), or use fill.method = \"deposit\"",
          scene.fill.grains_where.empty() ? scene.path : scene.fill.grains_where, MToMm(band_lo), next, diameters.size()));
    world.walls = HopperWalls(scene, /*outlet_closed=*/true, /*lid=*/true);
    Solver solver(std::move(world), options);
    const StepStatus status = solver.Run(batch_steps);
    if (!status.ok()) throw NumericalError(fmt::format("while pouring with the outlet closed: {}", status.message));
    report->pour_time_s += solver.time_s();
    report->settle_steps += solver.step();
    world = World{};
    world.particles = solver.particles();
    LogDebug("filling: batch {} of {} grains poured ({} of {}), t = {:.4f} s", report->pour_batches, made, next,
             diameters.size(), report->pour_time_s);
  }
  // The last batch still falls from the band to the pile: settle at least that free-fall time.
  world.walls = HopperWalls(scene, /*outlet_closed=*/true, /*lid=*/true);
  Solver solver(std::move(world), options);
  report->settle_min_s = fall_time(band_lo - g.baffle_height_m);
  Settle(scene, solver, report->settle_min_s, report);
  report->settle_time_s = report->pour_time_s + solver.time_s();
  report->settle_steps += solver.step();
  return solver.particles();
}

}  // namespace

World FillHopper(const Scene& scene, const SolverOptions& options, FillReport* report, bool skip_settling) {
  HOPPER_CHECK(report != nullptr);
  const auto wall_start = std::chrono::steady_clock::now();
  *report = FillReport{};
  report->method = skip_settling ? FillMethod::kLattice : scene.fill.method;
  World world;
  if (report->method == FillMethod::kPour) {
    world.particles = Pour(scene, options, report);
  } else {
    const std::vector<LatticeSite> sites = report->method == FillMethod::kDeposit ? DepositFill(scene) : LatticeFill(scene);
    for (const LatticeSite& s : sites) world.particles.Add(s.x_m, s.y_m, s.radius_m, scene.grains.density_kg_m3);
    if (!skip_settling) {
      world.walls = HopperWalls(scene, /*outlet_closed=*/true);
      Solver solver(std::move(world), options);
      double t_min;
      if (scene.gravity_m_s2 <= 0) {
        // No gravity: nothing falls or loads the contacts, the pile stays as placed; it is
        // settled as soon as its rms speed is below the threshold.
        t_min = 0;
      } else if (report->method == FillMethod::kLattice) {
        // The top row falls through every lattice gap: allow at least twice that free-fall time
        // before accepting a small rms speed as "settled" (at t = 0 every grain is at rest).
        double lattice_top = scene.geometry.baffle_height_m;
        for (const LatticeSite& s : sites) lattice_top = std::max(lattice_top, s.y_m);
        const double total_gap = (lattice_top - scene.geometry.baffle_height_m) * scene.fill.lattice_gap;
        t_min = 2 * std::sqrt(2 * total_gap / scene.gravity_m_s2);
      } else {
        // The deposit touches everywhere: two free-fall times over one diameter to load the contacts.
        t_min = 2 * std::sqrt(2 * scene.grains.diameter_m / scene.gravity_m_s2);
      }
      Settle(scene, solver, t_min, report);
      report->settle_min_s = t_min;
      report->settle_time_s = solver.time_s();
      report->settle_steps = solver.step();
      world = World{};
      world.particles = solver.particles();
    }
  }
  report->grains = static_cast<std::int64_t>(world.particles.size());
  const double d = scene.grains.diameter_m;
  if (!skip_settling && !report->settled) {
    if (report->rms_speed_m_s >= scene.fill.settle_speed_m_s)
      LogWarning("{}: the pile did not settle within fill.settle_max_s = {} s (rms speed {:.3g} m/s >= fill.settle_speed_m_s "
                 "= {} m/s); opening anyway",
                 scene.path, scene.fill.settle_max_s, report->rms_speed_m_s, scene.fill.settle_speed_m_s);
    else
      LogWarning("{}: fill.settle_max_s = {} s ended the settling before its minimum time of {:.3g} s (the time for the "
                 "top of the pile to fall into place and load the contacts); the rms speed {:.3g} m/s is below "
                 "fill.settle_speed_m_s = {} m/s, but the pile may not be loaded yet; opening anyway (raise settle_max_s)",
                 scene.path, scene.fill.settle_max_s, report->settle_min_s, report->rms_speed_m_s, scene.fill.settle_speed_m_s);
  }
  const bool lid = scene.reinject.mode == ReinjectMode::kPeriodic;
  world.walls = HopperWalls(scene, /*outlet_closed=*/false, lid);
  // Overlaps against the closed floor too (the state the settling ended in).
  std::vector<Wall> check_walls = world.walls;
  if (!skip_settling) check_walls = HopperWalls(scene, true, lid || report->method == FillMethod::kPour);
  report->max_overlap_m = MaxOverlap_m(world.particles, check_walls);
  report->max_overlap_d = report->max_overlap_m / d;
  double top = 0;
  for (std::size_t i = 0; i < world.particles.size(); ++i) top = std::max(top, world.particles.y_m[i] + world.particles.radius_m[i]);
  report->pile_height_m = top;
  report->wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  if (report->max_overlap_d > 0.01)
    throw NumericalError(fmt::format("{}: largest overlap after filling is {:.3g} d (> 0.01 d); lower the time step or fill.lattice_gap",
                                     scene.path, report->max_overlap_d));
  return world;
}

}  // namespace hopper::sim
