// Hopper walls, solver options of a scene, lattice filling and settling with the outlet closed.
// Rules and equations in sim/include/sim/scene/filling.hpp.
#include "sim/scene/filling.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <thread>
#include <unordered_map>

#include "core/error.hpp"
#include "core/log.hpp"
#include "core/units.hpp"

namespace hopper::sim {

std::vector<Wall> HopperWalls(const Scene& scene, bool outlet_closed) {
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
  return walls;
}

SolverOptions MakeSolverOptions(const Scene& scene, int threads, bool allow_large_time_step) {
  SolverOptions o;
  o.time_step_s = scene.time.step_s;
  o.gravity_x_m_s2 = 0.0;
  o.gravity_y_m_s2 = -scene.gravity_m_s2;
  const bool frictionless = scene.contact.friction == 0.0 && scene.contact.wall_friction == 0.0;
  o.contact_model = frictionless ? "hertz_frictionless" : "hertz_mindlin";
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

std::vector<LatticeSite> LatticeFill(const Scene& scene) {
  HOPPER_CHECK(scene.kind == SceneKind::kHopper);
  const HopperGeometry& g = scene.geometry;
  const double d_max = scene.grains.MaxDiameter_m();
  const double a = d_max * (1 + scene.fill.lattice_gap);
  const double row_dy = a * std::sqrt(3.0) / 2;
  const double jitter = scene.fill.jitter * d_max;
  const std::int64_t n = HopperGrainCount(scene);
  std::mt19937_64 rng(scene.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<LatticeSite> sites;
  sites.reserve(static_cast<std::size_t>(n));
  for (int row = 0; static_cast<std::int64_t>(sites.size()) < n; ++row) {
    const double y = g.baffle_height_m + a / 2 + row * row_dy;
    const double x0 = a / 2 + (row % 2 ? a / 2 : 0.0);
    const std::size_t before = sites.size();
    for (double x = x0; x <= g.width_m - a / 2 + 1e-12 && static_cast<std::int64_t>(sites.size()) < n; x += a) {
      // Jitter uniform in a disc of radius `jitter`, so neighbours keep a gap >= a − 2 jitter − d_max > 0.
      const double rho = jitter * std::sqrt(unit(rng)), phi = 2 * kPi * unit(rng);
      const double diameter = scene.grains.diameter_m * (1 + scene.grains.size_spread * (2 * unit(rng) - 1));
      sites.push_back({x + rho * std::cos(phi), y + rho * std::sin(phi), 0.5 * diameter});
    }
    if (sites.size() == before)
      throw InputError(fmt::format("{}: geometry.width_mm = {} is too narrow for one grain of diameter {} mm", scene.path,
                                   MToMm(g.width_m), MToMm(d_max)));
    if (y + a / 2 > g.height_m)
      throw InputError(fmt::format(
          "{}: {} grains need a filling lattice up to y = {:.1f} mm, above geometry.height_mm = {:.1f}; lower "
          "geometry.fill_height_mm (or fill.grains, fill.lattice_gap) or raise geometry.height_mm",
          scene.path, n, MToMm(y + a / 2), MToMm(g.height_m)));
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

World FillHopper(const Scene& scene, const SolverOptions& options, FillReport* report, bool skip_settling) {
  HOPPER_CHECK(report != nullptr);
  const auto wall_start = std::chrono::steady_clock::now();
  const std::vector<LatticeSite> sites = LatticeFill(scene);
  World world;
  for (const LatticeSite& s : sites) world.particles.Add(s.x_m, s.y_m, s.radius_m, scene.grains.density_kg_m3);
  *report = FillReport{};
  report->grains = static_cast<std::int64_t>(sites.size());
  const double d = scene.grains.diameter_m;
  if (!skip_settling) {
    world.walls = HopperWalls(scene, /*outlet_closed=*/true);
    Solver solver(std::move(world), options);
    // The top row falls through every lattice gap: allow at least twice that free-fall time
    // before accepting a small rms speed as "settled" (at t = 0 every grain is at rest).
    double lattice_top = scene.geometry.baffle_height_m;
    for (const LatticeSite& s : sites) lattice_top = std::max(lattice_top, s.y_m);
    const double total_gap = (lattice_top - scene.geometry.baffle_height_m) * scene.fill.lattice_gap;
    const double t_min = 2 * std::sqrt(2 * total_gap / std::max(scene.gravity_m_s2, 1e-9));
    const std::int64_t chunk = std::max<std::int64_t>(100, std::llround(2e-3 / options.time_step_s));
    const std::size_t n = sites.size();
    for (;;) {
      const StepStatus status = solver.Run(chunk);
      if (!status.ok()) throw NumericalError(fmt::format("while filling with the outlet closed: {}", status.message));
      const Particles& p = solver.particles();
      double v2 = 0;
      for (std::size_t i = 0; i < n; ++i) v2 += p.vx_m_s[i] * p.vx_m_s[i] + p.vy_m_s[i] * p.vy_m_s[i];
      report->rms_speed_m_s = std::sqrt(v2 / static_cast<double>(n));
      report->settle_time_s = solver.time_s();
      report->settle_steps = solver.step();
      LogDebug("filling: t = {:.4f} s, rms speed {:.3g} m/s (settled below {} m/s after t >= {:.4f} s)", solver.time_s(),
               report->rms_speed_m_s, scene.fill.settle_speed_m_s, t_min);
      if (solver.time_s() >= t_min && report->rms_speed_m_s < scene.fill.settle_speed_m_s) {
        report->settled = true;
        break;
      }
      if (solver.time_s() >= scene.fill.settle_max_s) break;
    }
    if (!report->settled)
      LogWarning("{}: the pile did not settle within fill.settle_max_s = {} s (rms speed {:.3g} m/s > {} m/s); opening anyway",
                 scene.path, scene.fill.settle_max_s, report->rms_speed_m_s, scene.fill.settle_speed_m_s);
    world = World{};
    world.particles = solver.particles();
  }
  world.walls = HopperWalls(scene, /*outlet_closed=*/false);
  // Overlaps against the closed floor too (the state the settling ended in).
  std::vector<Wall> check_walls = world.walls;
  if (!skip_settling) check_walls = HopperWalls(scene, true);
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
