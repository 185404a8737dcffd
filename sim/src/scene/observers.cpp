// Flow counter with clog detection, re-injection and trajectory recording (see observers.hpp).
#include "sim/scene/observers.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>

#include "core/crossing_line.hpp"
#include "core/error.hpp"
#include "core/log.hpp"

namespace hopper::sim {
namespace {

std::int64_t EverySteps(double interval_s, double dt_s) {
  return std::max<std::int64_t>(1, std::llround(interval_s / dt_s));
}

}  // namespace

Arch FindArch(const Scene& scene, const Particles& p) {
  const HopperGeometry& g = scene.geometry;
  const double d = scene.grains.diameter_m;
  const double tol = 0.01 * d;
  const double y_max = g.baffle_height_m + 3 * g.outlet_m + 2 * d;
  const double x_lo = g.OutletLeft_m() - 3 * g.outlet_m, x_hi = g.OutletRight_m() + 3 * g.outlet_m;
  std::vector<std::size_t> band;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p.y_m[i] >= g.baffle_height_m && p.y_m[i] <= y_max && p.x_m[i] >= x_lo && p.x_m[i] <= x_hi) band.push_back(i);
  const std::size_t m = band.size();
  const Wall left{0.0, g.baffle_height_m, g.OutletLeft_m(), g.baffle_height_m};
  const Wall right{g.OutletRight_m(), g.baffle_height_m, g.width_m, g.baffle_height_m};
  const auto touches = [&](const Wall& w, std::size_t i) {
    double qx, qy;
    ClosestPointOnWall(w, p.x_m[i], p.y_m[i], &qx, &qy);
    return std::hypot(p.x_m[i] - qx, p.y_m[i] - qy) <= p.radius_m[i] + tol;
  };
  // Breadth-first search from every grain on the left baffle; the first right-baffle grain
  // reached closes the shortest chain.
  std::vector<int> parent(m, -2);
  std::deque<std::size_t> queue;
  for (std::size_t a = 0; a < m; ++a)
    if (touches(left, band[a]) && p.x_m[band[a]] >= g.OutletLeft_m() - d) parent[a] = -1, queue.push_back(a);
  Arch arch;
  while (!queue.empty()) {
    const std::size_t a = queue.front();
    queue.pop_front();
    const std::size_t i = band[a];
    if (touches(right, i) && p.x_m[i] <= g.OutletRight_m() + d) {
      for (int k = static_cast<int>(a); k >= 0; k = parent[k]) {
        const std::size_t j = band[k];
        arch.ids.push_back(p.id[j]);
        arch.x_m.push_back(p.x_m[j]);
        arch.y_m.push_back(p.y_m[j]);
        arch.height_m = std::max(arch.height_m, p.y_m[j] - g.baffle_height_m);
      }
      std::reverse(arch.ids.begin(), arch.ids.end());
      std::reverse(arch.x_m.begin(), arch.x_m.end());
      std::reverse(arch.y_m.begin(), arch.y_m.end());
      arch.span_m = std::abs(arch.x_m.back() - arch.x_m.front());
      arch.found = true;
      return arch;
    }
    for (std::size_t b = 0; b < m; ++b) {
      if (parent[b] != -2) continue;
      const std::size_t j = band[b];
      if (std::hypot(p.x_m[i] - p.x_m[j], p.y_m[i] - p.y_m[j]) <= p.radius_m[i] + p.radius_m[j] + tol) {
        parent[b] = static_cast<int>(a);
        queue.push_back(b);
      }
    }
  }
  return arch;
}

FlowCounter::FlowCounter(const Scene& scene, double dt_s)
    : scene_(scene), check_every_(EverySteps(1e-5, dt_s)), sample_every_(EverySteps(scene.time.sample_interval_s, dt_s)) {}

void FlowCounter::OnStart(Solver& solver) {
  const Particles& p = solver.particles();
  std::uint32_t max_id = 0;
  for (std::uint32_t id : p.id) max_id = std::max(max_id, id);
  previous_y_.assign(p.size() ? max_id + 1 : 0, std::numeric_limits<double>::quiet_NaN());
  near_ids_.clear();
  const double line = scene_.geometry.baffle_height_m, jump = scene_.grains.diameter_m;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (std::abs(p.y_m[i] - line) < jump) {
      previous_y_[p.id[i]] = p.y_m[i];
      near_ids_.push_back(p.id[i]);
    }
  start_time_s_ = last_down_s_ = solver.time_s();
  Sample(solver);
}

void FlowCounter::Sample(Solver& solver) {
  samples_.push_back({solver.time_s(), net_, solver.KineticEnergy_J(), solver.max_overlap_m()});
}

void FlowCounter::AfterStep(Solver& solver) {
  const std::int64_t step = solver.step();
  // Counting goes on after a clog (stop_on_clog = false): an arch that breaks (a re-injected
  // grain landing on it) lets grains pass again, and the run must see that.
  if (step % check_every_ == 0) {
    const Particles& p = solver.particles();
    const double line = scene_.geometry.baffle_height_m;
    const CrossingLine crossing{line};  // the whole width, downstream below (core/crossing_line.hpp)
    const double jump = scene_.grains.diameter_m;
    const double t = solver.time_s();
    next_near_ids_.clear();
    next_near_y_.clear();
    for (std::size_t i = 0; i < p.size(); ++i) {
      const double y = p.y_m[i];
      if (!(std::abs(y - line) < jump)) continue;
      const std::uint32_t id = p.id[i];
      const double prev = previous_y_[id];  // NaN: the grain was farther than d from the line
      // A move longer than d is a re-injection, not a crossing.
      const int sign = std::abs(y - prev) < jump ? crossing.Crossing(0.0, prev, 0.0, y) : 0;
      if (sign != 0) {
        crossings_.push_back({t, sign});
        net_ += sign;
        if (sign > 0) {
          last_down_s_ = t;
          if (clogged_) {
            clogged_ = false;
            ++clogs_broken_;
            LogInfo("{}: the arch of the clog at t = {:.4f} s broke: a grain passed the outlet at t = {:.4f} s", scene_.path,
                    clog_time_s_, t);
          }
        }
      }
      next_near_ids_.push_back(id);
      next_near_y_.push_back(y);
    }
    for (std::uint32_t id : near_ids_) previous_y_[id] = std::numeric_limits<double>::quiet_NaN();
    for (std::size_t k = 0; k < next_near_ids_.size(); ++k) previous_y_[next_near_ids_[k]] = next_near_y_[k];
    near_ids_.swap(next_near_ids_);
    max_overlap_m_ = std::max(max_overlap_m_, solver.max_overlap_m());
    if (!clogged_ && t - last_down_s_ >= scene_.clog.no_flow_s) {
      const HopperGeometry& g = scene_.geometry;
      bool grains_above = false;
      for (std::size_t i = 0; i < p.size() && !grains_above; ++i)
        grains_above = p.y_m[i] >= line && p.y_m[i] < line + 3 * g.outlet_m && p.x_m[i] >= g.OutletLeft_m() &&
                       p.x_m[i] <= g.OutletRight_m();
      if (grains_above) {
        clogged_ = true;
        clog_time_s_ = last_down_s_;
        clog_detected_s_ = t;
        arch_ = FindArch(scene_, p);
        LogInfo("{}: clogged: no grain passed the outlet since t = {:.4f} s ({} s); arch of {} grains", scene_.path,
                clog_time_s_, scene_.clog.no_flow_s, arch_.ids.size());
        if (scene_.clog.stop_on_clog) solver.RequestStop(fmt::format("clogged at t = {:.4f} s", clog_time_s_));
      }
    }
  }
  if (step % sample_every_ == 0) Sample(solver);
}

Reinjector::Reinjector(const Scene& scene, double dt_s)
    : scene_(scene), every_(EverySteps(scene.reinject.interval_s, dt_s)), rng_(scene.seed ^ 0x9e3779b97f4a7c15ull) {}

double Reinjector::ColumnTop(const Particles& p, double x, double r, bool pile_only, std::size_t skip) const {
  double top = -std::numeric_limits<double>::infinity();
  for (std::size_t j = 0; j < p.size(); ++j) {
    if (j == skip || (pile_only && !in_pile_[j])) continue;
    const double reach = r + p.radius_m[j];
    const double dx = p.x_m[j] - x;
    if (std::abs(dx) >= reach) continue;
    top = std::max(top, p.y_m[j] + std::sqrt(reach * reach - dx * dx));
  }
  return top;
}

bool Reinjector::OverlapsAny(const Particles& p, std::size_t skip, double x, double y, double r) const {
  for (std::size_t j = 0; j < p.size(); ++j) {
    if (j == skip) continue;
    const double reach = r + p.radius_m[j];
    const double dx = p.x_m[j] - x, dy = p.y_m[j] - y;
    if (dx * dx + dy * dy < reach * reach) return true;
  }
  return false;
}

void Reinjector::ReenterPeriodic(Solver& solver) {
  const HopperGeometry& g = scene_.geometry;
  const double line = scene_.reinject.below_m;
  const std::size_t n = solver.particles().size();
  for (std::size_t i = 0; i < n; ++i) {
    const Particles& p = solver.particles();
    if (p.y_m[i] >= line) continue;
    const double r = p.radius_m[i];
    const double x = p.x_m[i], y_spot = p.y_m[i] + (g.height_m - r - line);
    // The spot, or just below the grains it would overlap (same x), down to the outlet line.
    double y = y_spot;
    bool free = false;
    for (int k = 0; k < kMaxShifts && y > g.baffle_height_m + r; ++k) {
      double below = std::numeric_limits<double>::infinity();
      for (std::size_t j = 0; j < n; ++j) {
        if (j == i) continue;
        const double reach = r + p.radius_m[j], dx = p.x_m[j] - x, dy = p.y_m[j] - y;
        if (dx * dx + dy * dy < reach * reach)
          below = std::min(below, p.y_m[j] - std::sqrt(reach * reach - dx * dx) * (1 + 1e-9));
      }
      if (!std::isfinite(below)) {
        free = true;
        break;
      }
      y = below;
    }
    if (!free || y <= g.baffle_height_m + r) {
      ++failed_attempts_;
      if (failures_++ == 0)
        LogWarning("{}: no free re-entry spot in the column x = {:.2f} mm below y = {:.2f} mm for grain {}; the grain keeps "
                   "falling below the outlet and is tried again at the next pass (reinjection_failures in results.json "
                   "counts these deferrals)",
                   scene_.path, x * 1e3, y_spot * 1e3, p.id[i]);
      continue;
    }
    if (y < y_spot) ++shifted_;
    solver.MoveGrain(i, x, y, p.vx_m_s[i], p.vy_m_s[i]);
    ++reinjected_;
  }
}

void Reinjector::AfterStep(Solver& solver) {
  if (solver.step() % every_ != 0) return;
  if (scene_.reinject.mode == ReinjectMode::kPeriodic) {
    ReenterPeriodic(solver);
    return;
  }
  const HopperGeometry& g = scene_.geometry;
  const double gap = kGap_d * scene_.grains.diameter_m;
  const std::size_t n = solver.particles().size();
  bool any = false;
  for (std::size_t i = 0; i < n && !any; ++i) any = solver.particles().y_m[i] < scene_.reinject.below_m;
  if (!any) return;
  // The pile: every grain except the re-injected ones still in free fall since their placement.
  // A grain in free fall has exactly vx = 0 and vy = −v0 − g* (t − t_placed) (the integrator is
  // exact for a constant force); the first contact changes that, and the grain counts as landed
  // from then on. Contacts at the pass alone would not do: grains of a draining surface touch
  // nothing most of the time (dt_study: 0.7 contacts per grain), and the jet grains move fast.
  // Every placement is still checked against all grains, airborne ones included.
  const Particles& p0 = solver.particles();
  const double v0 = scene_.reinject.speed_m_s, g_star = scene_.gravity_m_s2, t = solver.time_s();
  in_pile_.assign(n, 1);
  for (std::size_t j = 0; j < n; ++j) {
    const std::uint32_t id = p0.id[j];
    if (id >= placed_at_s_.size()) placed_at_s_.resize(id + 1, -1.0);
    if (placed_at_s_[id] < 0) continue;
    const double vy_free = -v0 - g_star * (t - placed_at_s_[id]);
    const double tol = 1e-3 * std::abs(vy_free) + 1e-6;
    if (std::abs(p0.vx_m_s[j]) > tol || std::abs(p0.vy_m_s[j] - vy_free) > tol || p0.omega_rad_s[j] != 0) {
      placed_at_s_[id] = -1.0;
    } else {
      in_pile_[j] = 0;
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    const Particles& p = solver.particles();
    if (p.y_m[i] >= scene_.reinject.below_m) continue;
    in_pile_[i] = 0;  // about to move: not part of the pile
    const double r = p.radius_m[i];
    std::uniform_real_distribution<double> pick_x(r, g.width_m - r);
    bool placed = false;
    for (int attempt = 0; attempt < kAttempts && !placed; ++attempt) {
      const double x = pick_x(rng_);
      const double floor = g.baffle_height_m + r;
      double y = std::max(ColumnTop(p, x, r, true, i), floor) + gap;
      // A grain in the air just above the surface there: on top of it if that is at most one
      // diameter higher (it lands within a few ms; never higher, or grains would stack on
      // grains in the air again and build the rain).
      if (OverlapsAny(p, i, x, y, r)) {
        const double above_all = std::max(ColumnTop(p, x, r, false, i), floor) + gap;
        if (above_all <= y + scene_.grains.diameter_m) y = above_all;
      }
      if (y > g.height_m - r || OverlapsAny(p, i, x, y, r)) {
        ++failed_attempts_;
        continue;
      }
      solver.MoveGrain(i, x, y, 0.0, -scene_.reinject.speed_m_s);
      placed_at_s_[p.id[i]] = t;
      placed = true;
    }
    if (placed) {
      ++reinjected_;
    } else if (failures_++ == 0) {
      LogWarning("{}: no free spot on the pile surface below the top of the box (y < {} mm) for grain {} after {} tries "
                 "(the pile reaches the top, or grains still falling onto the surface cover it); the grain waits below the "
                 "outlet and is tried again (reinjection_failures in results.json counts these deferrals)",
                 scene_.path, g.height_m * 1e3, p.id[i], kAttempts);
    }
  }
}

std::vector<double> Psi6Magnitudes(const Particles& p, double neighbour_factor) {
  const std::size_t n = p.size();
  std::vector<double> out(n, std::numeric_limits<double>::quiet_NaN());
  if (n == 0) return out;
  double r_max = 0, x_lo = p.x_m[0], x_hi = p.x_m[0], y_lo = p.y_m[0], y_hi = p.y_m[0];
  for (std::size_t i = 0; i < n; ++i) {
    r_max = std::max(r_max, p.radius_m[i]);
    x_lo = std::min(x_lo, p.x_m[i]), x_hi = std::max(x_hi, p.x_m[i]);
    y_lo = std::min(y_lo, p.y_m[i]), y_hi = std::max(y_hi, p.y_m[i]);
  }
  // Cells of side ≥ the largest neighbour distance: neighbours are in the 3 × 3 cells around.
  const double cell = neighbour_factor * 2 * r_max;
  const auto nx = static_cast<std::int64_t>((x_hi - x_lo) / cell) + 1, ny = static_cast<std::int64_t>((y_hi - y_lo) / cell) + 1;
  std::vector<std::int64_t> head(static_cast<std::size_t>(nx * ny), -1), next(n, -1);
  const auto cx = [&](std::size_t i) { return std::min<std::int64_t>(nx - 1, static_cast<std::int64_t>((p.x_m[i] - x_lo) / cell)); };
  const auto cy = [&](std::size_t i) { return std::min<std::int64_t>(ny - 1, static_cast<std::int64_t>((p.y_m[i] - y_lo) / cell)); };
  for (std::size_t i = 0; i < n; ++i) {
    const std::int64_t c = cy(i) * nx + cx(i);
    next[i] = head[c];
    head[c] = static_cast<std::int64_t>(i);
  }
  for (std::size_t i = 0; i < n; ++i) {
    double re = 0, im = 0;
    int count = 0;
    const std::int64_t ix = cx(i), iy = cy(i);
    for (std::int64_t y = std::max<std::int64_t>(0, iy - 1); y <= std::min(ny - 1, iy + 1); ++y)
      for (std::int64_t x = std::max<std::int64_t>(0, ix - 1); x <= std::min(nx - 1, ix + 1); ++x)
        for (std::int64_t j = head[y * nx + x]; j >= 0; j = next[j]) {
          if (static_cast<std::size_t>(j) == i) continue;
          const double dx = p.x_m[j] - p.x_m[i], dy = p.y_m[j] - p.y_m[i];
          const double reach = neighbour_factor * (p.radius_m[i] + p.radius_m[j]);
          if (dx * dx + dy * dy >= reach * reach) continue;
          const double theta = std::atan2(dy, dx);
          re += std::cos(6 * theta), im += std::sin(6 * theta);
          ++count;
        }
    if (count >= 2) out[i] = std::hypot(re, im) / count;
  }
  return out;
}

HexOrder MeasureHexOrder(const Particles& p, const OrderParams& rule, double y_min_m) {
  const std::vector<double> psi = Psi6Magnitudes(p, rule.neighbour_factor);
  HexOrder h;
  std::int64_t ordered = 0;
  double sum = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.y_m[i] < y_min_m || std::isnan(psi[i])) continue;
    ++h.grains;
    sum += psi[i];
    ordered += psi[i] > rule.ordered_above;
  }
  if (h.grains > 0) {
    h.ordered_fraction = static_cast<double>(ordered) / static_cast<double>(h.grains);
    h.mean_psi6 = sum / static_cast<double>(h.grains);
  }
  return h;
}

OrderSummary SummariseOrder(const std::vector<OrderSample>& samples, double from_s) {
  OrderSummary s;
  s.steady_se = std::numeric_limits<double>::quiet_NaN();
  if (samples.empty()) return s;
  s.at_opening = samples.front().order.ordered_fraction;
  std::vector<double> v;
  for (const OrderSample& o : samples)
    if (o.time_s >= from_s) v.push_back(o.order.ordered_fraction);
  s.steady_samples = static_cast<std::int64_t>(v.size());
  if (v.empty()) return s;
  double sum = 0;
  for (double x : v) sum += x;
  s.steady_mean = sum / static_cast<double>(v.size());
  constexpr std::size_t kBlocks = 10;
  if (v.size() < kBlocks) return s;
  std::vector<double> means(kBlocks, 0.0);
  for (std::size_t b = 0; b < kBlocks; ++b) {
    const std::size_t lo = b * v.size() / kBlocks, hi = (b + 1) * v.size() / kBlocks;
    for (std::size_t k = lo; k < hi; ++k) means[b] += v[k];
    means[b] /= static_cast<double>(hi - lo);
  }
  double m = 0, var = 0;
  for (double x : means) m += x;
  m /= kBlocks;
  for (double x : means) var += (x - m) * (x - m);
  s.steady_se = std::sqrt(var / (kBlocks - 1) / kBlocks);
  return s;
}

void AddOrderJson(const Scene& scene, const std::vector<OrderSample>& samples, double steady_from_s, double wall_s,
                  nlohmann::json* j) {
  using nlohmann::json;
  if (samples.empty()) {
    (*j)["ordered_fraction_at_opening"] = nullptr;
    return;
  }
  const OrderSummary s = SummariseOrder(samples, steady_from_s);
  (*j)["ordered_fraction_at_opening"] = s.at_opening;
  json o;
  o["neighbour_factor"] = scene.order.neighbour_factor;
  o["ordered_above"] = scene.order.ordered_above;
  o["interval_s"] = scene.order.interval_s;
  o["ordered_fraction_at_opening"] = s.at_opening;
  o["mean_psi6_at_opening"] = samples.front().order.mean_psi6;
  o["grains_at_opening"] = samples.front().order.grains;
  o["steady_from_s"] = steady_from_s;
  o["ordered_fraction_steady_mean"] = s.steady_samples > 0 ? json(s.steady_mean) : json(nullptr);
  o["ordered_fraction_steady_se"] = std::isfinite(s.steady_se) ? json(s.steady_se) : json(nullptr);
  o["steady_samples"] = s.steady_samples;
  o["ordered_fraction_final"] = samples.back().order.ordered_fraction;
  o["wall_s"] = wall_s;
  (*j)["order"] = o;
}

void WriteOrderH5(hid_t file, const std::vector<OrderSample>& samples, double steady_from_s) {
  if (samples.empty()) return;
  const std::size_t n = samples.size();
  std::vector<double> t(n), f(n), m(n);
  std::vector<std::int64_t> c(n);
  for (std::size_t i = 0; i < n; ++i)
    t[i] = samples[i].time_s, f[i] = samples[i].order.ordered_fraction, m[i] = samples[i].order.mean_psi6,
    c[i] = samples[i].order.grains;
  H5WriteDoubles(file, "/order/time_s", t, {n}, "s");
  H5WriteDoubles(file, "/order/ordered_fraction", f, {n}, "1");
  H5WriteDoubles(file, "/order/mean_psi6", m, {n}, "1");
  H5WriteInts(file, "/order/grains", c, {n});
  const OrderSummary s = SummariseOrder(samples, steady_from_s);
  H5WriteDoubles(file, "/results/ordered_fraction_at_opening", {s.at_opening}, {1}, "1");
  H5WriteDoubles(file, "/results/ordered_fraction_steady_mean", {s.steady_samples > 0 ? s.steady_mean : std::nan("")}, {1}, "1");
  H5WriteDoubles(file, "/results/ordered_fraction_steady_se", {s.steady_se}, {1}, "1");
}

OrderSampler::OrderSampler(const Scene& scene, double dt_s)
    : rule_(scene.order), y_min_m_(scene.geometry.baffle_height_m), every_(EverySteps(scene.order.interval_s, dt_s)) {}

void OrderSampler::OnStart(Solver& solver) { Sample(solver); }

void OrderSampler::AfterStep(Solver& solver) {
  if (solver.step() % every_ == 0) Sample(solver);
}

void OrderSampler::Sample(Solver& solver) {
  const auto start = std::chrono::steady_clock::now();
  samples_.push_back({solver.time_s(), MeasureHexOrder(solver.particles(), rule_, y_min_m_)});
  wall_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

TrajectoryRecorder::TrajectoryRecorder(H5mdWriter* writer, double interval_s, double dt_s)
    : writer_(writer), every_(EverySteps(interval_s, dt_s)) {}

void TrajectoryRecorder::OnStart(Solver& solver) { Write(solver); }

void TrajectoryRecorder::AfterStep(Solver& solver) {
  if (solver.step() % every_ == 0) Write(solver);
}

void TrajectoryRecorder::Write(Solver& solver) {
  const Particles& p = solver.particles();
  const std::size_t n = p.size();
  x_.assign(n, 0.0), y_.assign(n, 0.0), vx_.assign(n, 0.0), vy_.assign(n, 0.0), omega_.assign(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t id = p.id[i];
    HOPPER_CHECK(id < n) << "grain ids must be 0..N-1, got " << id;
    x_[id] = p.x_m[i], y_[id] = p.y_m[i], vx_[id] = p.vx_m_s[i], vy_[id] = p.vy_m_s[i], omega_[id] = p.omega_rad_s[i];
  }
  writer_->WriteFrame(solver.step(), solver.time_s(), x_, y_, vx_, vy_, omega_);
}

}  // namespace hopper::sim
