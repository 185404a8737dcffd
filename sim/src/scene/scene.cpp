// Scene parsing: the one place where a scene TOML is read, validated and converted to SI.
// Every key is documented in docs/scene.md (unit, default, rule); messages are
// "file:line: table.key = value violates rule" (core/config.hpp).
#include "sim/scene/scene.hpp"

#include <fmt/format.h>

#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/csv_read.hpp"
#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/h5md.hpp"
#include "core/units.hpp"
#include "sim/contact/model_registry.hpp"
#include "sim/material.hpp"

namespace hopper::sim {

const char* ToString(SceneKind kind) { return kind == SceneKind::kHopper ? "hopper" : "grains"; }
const char* ToString(FillMethod method) {
  return method == FillMethod::kPour ? "pour" : method == FillMethod::kDeposit ? "deposit" : "lattice";
}
const char* ToString(ReinjectMode mode) { return mode == ReinjectMode::kPeriodic ? "periodic" : "pile_surface"; }

void ResolveTimeStep(Scene* scene) {
  const GrainMaterial& g = scene->grains;
  const HertzMindlinParams p = FromMaterial(g.youngs_modulus_Pa, g.poisson_ratio, scene->contact.restitution, scene->contact.friction);
  double d_min_m = g.MinDiameter_m();
  if (scene->kind == SceneKind::kGrains && !scene->explicit_grains.empty()) {
    d_min_m = scene->explicit_grains[0].diameter_m;
    for (const ExplicitGrain& e : scene->explicit_grains) d_min_m = std::min(d_min_m, e.diameter_m);
  }
  const double r_min_m = 0.5 * d_min_m;
  const double m_min_kg = SphereMass_kg(d_min_m, g.density_kg_m3);
  const double v = scene->time.impact_speed_m_s;
  // The engine's rule (material.hpp), for the law the run evaluates; walls are of the grain
  // material, so the grain–wall bound is the same law at R* = r, m* = m.
  const bool tangential = EffectiveContactModel(ContactModelKind::kHertzMindlin, scene->contact.friction,
                                                scene->contact.wall_friction) != ContactModelKind::kHertzFrictionless;
  scene->time.stable_bound_s = StableTimeStep_s(p, &p, r_min_m, m_min_kg, v, tangential);
  if (scene->time.step_auto)
    scene->time.step_s = StableTimeStep_s(p, &p, r_min_m, m_min_kg, v, tangential, scene->time.auto_steps_per_contact);
}

namespace {

// Reads explicit grains from CSV with header x_mm,y_mm[,vx_m_s,vy_m_s,omega_rad_s],diameter_mm
// (the project's CSV reader, core/csv_read.hpp: '#' comments, quoted cells, file:line errors).
std::vector<ExplicitGrain> ReadGrainsCsv(const std::string& path, double default_diameter_m) {
  if (!std::filesystem::exists(path)) throw InputError(fmt::format("{}: cannot open grains file (does it exist?)", path));
  const CsvInput table = ReadCsvInput(path);
  const std::vector<std::string> known = {"x_mm", "y_mm", "vx_m_s", "vy_m_s", "omega_rad_s", "diameter_mm"};
  std::vector<int> column(known.size(), -1);
  for (std::size_t c = 0; c < table.columns.size(); ++c) {
    const auto k = std::find(known.begin(), known.end(), table.columns[c]);
    if (k == known.end())
      throw InputError(fmt::format("{}:{}: unknown column \"{}\"; expected x_mm, y_mm, vx_m_s, vy_m_s, omega_rad_s, diameter_mm",
                                   path, table.header_line, table.columns[c]));
    column[k - known.begin()] = static_cast<int>(c);
  }
  if (column[0] < 0 || column[1] < 0)
    throw InputError(fmt::format("{}:{}: columns x_mm and y_mm are required", path, table.header_line));
  std::vector<ExplicitGrain> grains;
  for (int row = 0; row < static_cast<int>(table.rows.size()); ++row) {
    double v[6] = {0, 0, 0, 0, 0, default_diameter_m * 1e3};
    for (std::size_t k = 0; k < known.size(); ++k)
      if (column[k] >= 0) v[k] = table.Number(row, column[k]);
    if (!(v[5] > 0))
      throw InputError(fmt::format("{}:{}: column \"diameter_mm\": {} violates diameter_mm > 0", path, table.lines[row], v[5]));
    grains.push_back({MmToM(v[0]), MmToM(v[1]), v[2], v[3], v[4], MmToM(v[5])});
  }
  return grains;
}

// Reads explicit grains from one frame of an H5MD trajectory (the layout `hopper sim` writes,
// h5md_writer.hpp): /particles/all/position/value (t, N, 2) in m (required),
// /particles/all/velocity/value (t, N, 2) in m/s, /particles/all/angular_velocity/value (t, N)
// in rad/s and /particles/all/radius (N) in m (each optional: 0, 0 and grains.diameter_mm / 2).
// `frame` counts from 0; negative counts from the end (−1 = the last frame).
std::vector<ExplicitGrain> ReadGrainsH5(const std::string& path, std::int64_t frame, double default_diameter_m,
                                        const std::string& frame_where) {
  if (!std::filesystem::exists(path)) throw InputError(fmt::format("{}: cannot open grains file (does it exist?)", path));
  const H5File file = H5File::OpenRead(path);
  const hid_t f = file.id();
  const std::string pos_path = h5md::kPositionValue;
  if (!H5Exists(f, pos_path))
    throw InputError(fmt::format("{}: dataset {} is missing (expected an H5MD trajectory as written by hopper sim: positions "
                                 "(frames, N, 2) in m)",
                                 path, pos_path));
  h5md::CheckUnit(f, path, pos_path, h5md::kLengthUnits);
  std::vector<hsize_t> dims;
  const std::vector<double> pos = H5ReadDoubles(f, pos_path, &dims);
  if (dims.size() != 3 || dims[2] != 2 || dims[0] < 1 || dims[1] < 1)
    throw InputError(fmt::format("{}: dataset {} has shape ({}); expected (frames >= 1, N >= 1, 2)", path, pos_path,
                                 fmt::join(dims, ", ")));
  const auto frames = static_cast<std::int64_t>(dims[0]);
  const std::size_t n = dims[1];
  const std::int64_t k = frame < 0 ? frames + frame : frame;
  if (k < 0 || k >= frames)
    throw InputError(fmt::format("{}: scene.grains_frame = {} but {} has {} frames (0 .. {}, or -1 .. -{} from the end)",
                                 frame_where, frame, path, frames, frames - 1, frames));
  const auto frame_of = [&](const std::string& dataset, std::size_t components, const std::vector<std::string>& units,
                            std::vector<double>* out) {
    if (!H5Exists(f, dataset)) return false;
    h5md::CheckUnit(f, path, dataset, units);
    std::vector<hsize_t> d;
    const std::vector<double> all = H5ReadDoubles(f, dataset, &d);
    const bool shape_ok = components == 1 ? (d.size() == 2) : (d.size() == 3 && d[2] == components);
    if (!shape_ok || d[0] != dims[0] || d[1] != n)
      throw InputError(fmt::format("{}: dataset {} has shape ({}); expected ({}, {}{}) like {}", path, dataset, fmt::join(d, ", "),
                                   frames, n, components == 1 ? "" : ", " + std::to_string(components), pos_path));
    out->assign(all.begin() + static_cast<std::ptrdiff_t>(k * n * components),
                all.begin() + static_cast<std::ptrdiff_t>((k + 1) * n * components));
    return true;
  };
  std::vector<double> vel, spin, radius;
  const bool has_vel = frame_of(h5md::kVelocityValue, 2, h5md::kVelocityUnits, &vel);
  const bool has_spin = frame_of(h5md::kSpinValue, 1, h5md::kSpinUnits, &spin);
  const std::string radius_path = h5md::kRadius;
  const bool has_radius = H5Exists(f, radius_path);
  if (has_radius) {
    h5md::CheckUnit(f, path, radius_path, h5md::kLengthUnits);
    std::vector<hsize_t> d;
    radius = H5ReadDoubles(f, radius_path, &d);
    if (d.size() != 1 || d[0] != n)
      throw InputError(fmt::format("{}: dataset {} has shape ({}); expected ({}) like {}", path, radius_path, fmt::join(d, ", "), n,
                                   pos_path));
  }
  const auto finite = [&](const std::string& dataset, std::size_t row, const char* what, double v) {
    if (!std::isfinite(v))
      throw InputError(fmt::format("{}: dataset {}, frame {}, row {}: {} = {} is not a finite number", path, dataset, k, row, what, v));
  };
  std::vector<ExplicitGrain> grains(n);
  for (std::size_t i = 0; i < n; ++i) {
    ExplicitGrain& g = grains[i];
    g.x_m = pos[(static_cast<std::size_t>(k) * n + i) * 2];
    g.y_m = pos[(static_cast<std::size_t>(k) * n + i) * 2 + 1];
    finite(pos_path, i, "x_m", g.x_m);
    finite(pos_path, i, "y_m", g.y_m);
    if (has_vel) {
      g.vx_m_s = vel[2 * i], g.vy_m_s = vel[2 * i + 1];
      finite(h5md::kVelocityValue, i, "vx_m_s", g.vx_m_s);
      finite(h5md::kVelocityValue, i, "vy_m_s", g.vy_m_s);
    }
    if (has_spin) {
      g.omega_rad_s = spin[i];
      finite(h5md::kSpinValue, i, "omega_rad_s", g.omega_rad_s);
    }
    g.diameter_m = has_radius ? 2.0 * radius[i] : default_diameter_m;
    if (!(g.diameter_m > 0) || !std::isfinite(g.diameter_m))
      throw InputError(fmt::format("{}: dataset {}, row {}: radius = {} violates radius > 0", path, radius_path, i, radius[i]));
  }
  return grains;
}

bool IsHdf5Name(const std::filesystem::path& p) {
  const std::string e = p.extension().string();
  return e == ".h5" || e == ".hdf5" || e == ".h5md";
}

constexpr double kMaxBoxSize_m = 100.0;  // largest outlet, baffle and height of a hopper

// [scene]: name and kind. A scene must name its kind: an empty file, or one whose [scene] table
// lacks `kind`, is refused instead of running the defaults (a paper-sized hopper, hours).
void ParseMeta(const ConfigFile& file, const ConfigTable& meta, Scene* s) {
  if (file.text().find_first_not_of(" \t\r\n") == std::string::npos)
    throw InputError(fmt::format("{}:1: the scene file is empty; a scene names at least [scene] kind = \"hopper\" or "
                                 "\"grains\" (docs/scene.md, examples in data_samples/scenes/)",
                                 file.path()));
  if (!meta.Has("kind"))
    throw InputError(fmt::format("{}: missing required key scene.kind (\"hopper\" or \"grains\"); every scene names its "
                                 "kind in its [scene] table (docs/scene.md)",
                                 meta.Where("kind")));
  s->name = meta.String("name", std::filesystem::path(file.path()).stem().string());
  const std::string kind = meta.Choice("kind", "hopper", {"hopper", "grains"});
  s->kind = kind == "hopper" ? SceneKind::kHopper : SceneKind::kGrains;
}

// [grains]: the material of the grains.
void ParseGrains(const ConfigTable& grains, Scene* s) {
  s->grains.diameter_m = MmToM(grains.Double("diameter_mm", 2.0));
  grains.Check("diameter_mm", s->grains.diameter_m > 0 && s->grains.diameter_m < 1.0, "0 < diameter_mm < 1000");
  s->grains.size_spread = grains.Double("size_spread", 0.0);
  grains.Check("size_spread", s->grains.size_spread >= 0 && s->grains.size_spread <= 0.5, "0 <= size_spread <= 0.5");
  s->grains.density_kg_m3 = grains.Double("density_kg_m3", 7800.0);
  grains.Check("density_kg_m3", s->grains.density_kg_m3 > 0, "density_kg_m3 > 0");
  s->grains.youngs_modulus_Pa = grains.Double("youngs_modulus_Pa", 1.0e9);
  grains.Check("youngs_modulus_Pa", s->grains.youngs_modulus_Pa > 0, "youngs_modulus_Pa > 0");
  s->grains.poisson_ratio = grains.Double("poisson_ratio", 0.3);
  grains.Check("poisson_ratio", s->grains.poisson_ratio > -1 && s->grains.poisson_ratio < 0.5, "-1 < poisson_ratio < 0.5");
}

// [contact]: friction, restitution, plate friction.
void ParseContact(const ConfigTable& contact, Scene* s) {
  s->contact.friction = contact.Double("friction", 0.5);
  contact.Check("friction", s->contact.friction >= 0 && s->contact.friction <= 10, "0 <= friction <= 10");
  s->contact.wall_friction = contact.Double("wall_friction", s->contact.friction);
  contact.Check("wall_friction", s->contact.wall_friction >= 0 && s->contact.wall_friction <= 10, "0 <= wall_friction <= 10");
  s->contact.restitution = contact.Double("restitution", 0.9);
  // Below 1e-6 the rebound is nil in practice, and the Hertz damping for e cannot be solved
  // reliably (below ~1e-16 the e(beta) root is not bracketed at double precision).
  contact.Check("restitution", s->contact.restitution >= 1e-6 && s->contact.restitution <= 1, "1e-6 <= restitution <= 1");
  s->contact.plate_friction = contact.Double("plate_friction", 0.0);
  contact.Check("plate_friction", s->contact.plate_friction >= 0 && s->contact.plate_friction <= 10, "0 <= plate_friction <= 10");
  // The engine regularises plate friction with an anchor spring (docs/model.md "Plate
  // friction"), not with a velocity scale: the old key would be silently ignored, so it is an error.
  if (contact.Has("plate_friction_velocity_m_s"))
    throw InputError(fmt::format(
        "{}: {} = {} is no longer a scene key: the engine regularises plate friction with an anchor spring, not a "
        "velocity; remove it, or set contact.plate_spring_period_steps (the spring period in time steps, default 50, >= 10)",
        contact.Where("plate_friction_velocity_m_s"), contact.Name("plate_friction_velocity_m_s"),
        contact.ValueText("plate_friction_velocity_m_s")));
  s->contact.plate_spring_period_steps = contact.Double("plate_spring_period_steps", 50.0);
  contact.Check("plate_spring_period_steps", s->contact.plate_spring_period_steps >= 10 && s->contact.plate_spring_period_steps <= 1e6,
                "10 <= plate_spring_period_steps <= 1e6 (below 10 steps per period the anchor spring is unstable)");
}

// [gravity]: inclination or an explicit in-plane g*.
void ParseGravity(const ConfigTable& gravity, Scene* s) {
  if (gravity.Has("gravity_m_s2") && gravity.Has("inclination_deg"))
    gravity.Check("gravity_m_s2", false, "give either gravity_m_s2 or inclination_deg, not both");
  s->inclination_deg = gravity.Double("inclination_deg", 15.0);
  gravity.Check("inclination_deg", s->inclination_deg >= 0 && s->inclination_deg <= 90, "0 <= inclination_deg <= 90");
  s->gravity_m_s2 = gravity.Has("gravity_m_s2") ? gravity.Double("gravity_m_s2") : InPlaneGravity_m_s2(s->inclination_deg);
  gravity.Check("gravity_m_s2", s->gravity_m_s2 >= 0 && s->gravity_m_s2 <= 100, "0 <= gravity_m_s2 <= 100");
  if (gravity.Has("gravity_m_s2")) s->inclination_deg = std::asin(std::min(1.0, s->gravity_m_s2 / kGravity_m_s2)) * 180.0 / kPi;
}

// [time]: step, duration, sampling.
void ParseTime(const ConfigTable& time, Scene* s) {
  const std::optional<double> step = time.DoubleOrWord("step_s", "auto", std::nullopt);
  s->time.step_auto = !step.has_value();
  s->time.step_where = time.Where("step_s");
  if (step) {
    s->time.step_s = *step;
    time.Check("step_s", s->time.step_s > 0 && s->time.step_s < 1e-2, "0 < step_s < 0.01 (or \"auto\")");
  }
  s->time.auto_steps_per_contact = time.Double("auto_steps_per_contact", 50.0);
  time.Check("auto_steps_per_contact", s->time.auto_steps_per_contact >= kStepsPerContact,
             fmt::format("auto_steps_per_contact >= {} (the engine's bound)", kStepsPerContact));
  s->time.impact_speed_m_s = time.Double("impact_speed_m_s", 1.0);
  time.Check("impact_speed_m_s", s->time.impact_speed_m_s > 0 && s->time.impact_speed_m_s <= 100, "0 < impact_speed_m_s <= 100");
  s->time.duration_s = time.Double("duration_s", s->kind == SceneKind::kHopper ? 5.0 : 0.01);
  time.Check("duration_s", s->time.duration_s > 0 && s->time.duration_s <= kMaxDuration_s, "0 < duration_s <= 10000");
  s->time.warmup_min_s = time.Double("warmup_min_s", std::min(0.5, 0.2 * s->time.duration_s));
  time.Check("warmup_min_s", s->time.warmup_min_s >= 0 && s->time.warmup_min_s < s->time.duration_s, "0 <= warmup_min_s < duration_s");
  s->time.sample_interval_s = time.Double("sample_interval_s", std::min(0.01, s->time.duration_s));
  time.Check("sample_interval_s", s->time.sample_interval_s > 0 && s->time.sample_interval_s <= s->time.duration_s,
             "0 < sample_interval_s <= duration_s");
  s->time.trajectory_interval_s = time.Double("trajectory_interval_s", 0.0);
  time.Check("trajectory_interval_s", s->time.trajectory_interval_s >= 0 && std::isfinite(s->time.trajectory_interval_s),
             "trajectory_interval_s >= 0, finite (0 = no trajectory)");
}

// [run] and [neighbour]: seed, threads, checkpoints, the neighbour-list skin.
void ParseRun(const ConfigTable& run, const ConfigTable& neighbour, Scene* s) {
  const std::int64_t seed = run.Int("seed", 1);
  run.Check("seed", seed >= 0, "seed >= 0");
  s->seed = static_cast<std::uint64_t>(seed);
  const std::int64_t threads = run.Int("threads", 0);
  run.Check("threads", threads >= 0 && threads <= 1024, "0 <= threads <= 1024 (0 = all cores)");
  s->threads = static_cast<int>(threads);
  s->checkpoint_interval_s = run.Double("checkpoint_interval_s", 600.0);
  run.Check("checkpoint_interval_s", s->checkpoint_interval_s >= 0 && std::isfinite(s->checkpoint_interval_s),
            "checkpoint_interval_s >= 0, finite (wall seconds; 0 = none)");
  s->neighbour.skin_d = neighbour.Double("skin_d", 0.2);
  neighbour.Check("skin_d", s->neighbour.skin_d > 0 && s->neighbour.skin_d <= 2, "0 < skin_d <= 2");
}

// [geometry] of a hopper: two of D, W_B, W; heights.
void ParseGeometry(const ConfigTable& g, Scene* s) {
  const double d = s->grains.diameter_m;
  const bool has_d = g.Has("outlet_mm"), has_w = g.Has("width_mm");
  const bool has_wb_mm = g.Has("baffle_length_mm"), has_wb_d = g.Has("baffle_length_d");
  if (has_wb_mm && has_wb_d) g.Check("baffle_length_d", false, "give baffle_length_mm or baffle_length_d, not both");
  const bool has_wb = has_wb_mm || has_wb_d;
  if (has_d && has_w && has_wb) g.Check("width_mm", false, "give two of outlet_mm, baffle_length_mm (or _d), width_mm (W = D + 2 W_B)");
  double outlet_m = MmToM(g.Double("outlet_mm", 18.0));
  double baffle_m = has_wb_d ? g.Double("baffle_length_d") * d : MmToM(g.Double("baffle_length_mm", 15.0 * MToMm(d)));
  if (has_w) {
    const double width_m = MmToM(g.Double("width_mm"));
    if (has_wb && !has_d) {
      outlet_m = width_m - 2 * baffle_m;
      g.Check("width_mm", outlet_m > 0, "width_mm > 2 baffle length (the outlet D = W - 2 W_B must be positive)");
    } else {
      baffle_m = 0.5 * (width_m - outlet_m);
      g.Check("width_mm", baffle_m >= 0, "width_mm >= outlet_mm");
    }
  }
  g.Check("outlet_mm", outlet_m > 0, "outlet_mm > 0");
  g.Check("outlet_mm", outlet_m > s->grains.MaxDiameter_m(), "outlet_mm > largest grain diameter");
  g.Check(has_wb_d ? "baffle_length_d" : "baffle_length_mm", baffle_m >= 0, "baffle length >= 0");
  // Bounded sizes (a box of at most 100 m), so that infinities and absurd sizes stop here.
  g.Check("outlet_mm", outlet_m <= kMaxBoxSize_m, "outlet_mm <= 1e5");
  g.Check(has_wb_d ? "baffle_length_d" : "baffle_length_mm", baffle_m <= kMaxBoxSize_m, "baffle length <= 1e5 mm");
  s->geometry.outlet_m = outlet_m;
  s->geometry.baffle_length_m = baffle_m;
  s->geometry.width_m = outlet_m + 2 * baffle_m;
  s->geometry.height_m = MmToM(g.Double("height_mm", 450.0));
  s->geometry.baffle_height_m = MmToM(g.Double("baffle_height_mm", 25.0));
  g.Check("baffle_height_mm", s->geometry.baffle_height_m > 2 * s->grains.MaxDiameter_m(), "baffle_height_mm > 2 d (room to fall out)");
  s->geometry.fill_height_m = MmToM(g.Double("fill_height_mm", 400.0));
  g.Check("fill_height_mm", s->geometry.fill_height_m > s->geometry.baffle_height_m + 2 * d, "fill_height_mm > baffle_height_mm + 2 d");
  g.Check("height_mm", s->geometry.height_m > s->geometry.fill_height_m + 2 * d, "height_mm > fill_height_mm + 2 d");
  g.Check("height_mm", s->geometry.height_m <= kMaxBoxSize_m, "height_mm <= 1e5");
  s->fill.grains_where =
      fmt::format("{}: {} = {}", g.Where("fill_height_mm"), g.Name("fill_height_mm"), g.ValueText("fill_height_mm"));
}

// [fill] of a hopper: how the pile is built (after the geometry, whose heights it checks against).
void ParseFill(const ConfigTable& fill, Scene* s) {
  const double d = s->grains.diameter_m;
  const std::string method = fill.Choice("method", "deposit", {"pour", "deposit", "lattice"});
  s->fill.method = method == "pour" ? FillMethod::kPour : method == "deposit" ? FillMethod::kDeposit : FillMethod::kLattice;
  s->fill.pour_speed_m_s = fill.Double("pour_speed_m_s", 1.0);
  fill.Check("pour_speed_m_s", s->fill.pour_speed_m_s >= 0 && s->fill.pour_speed_m_s <= 2, "0 <= pour_speed_m_s <= 2");
  s->fill.pour_band_d = fill.Double("pour_band_d", 25.0);
  fill.Check("pour_band_d", s->fill.pour_band_d >= 2 && s->fill.pour_band_d <= 1000, "2 <= pour_band_d <= 1000");
  s->fill.pour_fraction = fill.Double("pour_fraction", 0.35);
  fill.Check("pour_fraction", s->fill.pour_fraction > 0 && s->fill.pour_fraction <= 0.5,
             "0 < pour_fraction <= 0.5 (random placement without overlap fills at most about half the band)");
  if (s->fill.method == FillMethod::kPour) {
    // The insertion band [max(H_p, H - pour_band_d d), H] must hold a grain above the target pile.
    const double band_lo = std::max(s->geometry.fill_height_m, s->geometry.height_m - s->fill.pour_band_d * d);
    fill.Check("method", s->geometry.height_m - band_lo >= 3 * s->grains.MaxDiameter_m(),
               "method = \"pour\" needs an insertion band of at least 3 d between max(fill_height_mm, height_mm - "
               "pour_band_d d) and height_mm; raise geometry.height_mm or pour_band_d, or use \"deposit\"");
    // Without gravity and without a pouring speed a poured grain never leaves the band.
    fill.Check("pour_speed_m_s", s->fill.pour_speed_m_s > 0 || s->gravity_m_s2 > 0,
               "pour_speed_m_s > 0 when gravity.gravity_m_s2 = 0 (method = \"pour\": the grains must move down to the pile)");
  }
  s->fill.lattice_gap = fill.Double("lattice_gap", 0.05);
  fill.Check("lattice_gap", s->fill.lattice_gap >= 0.01 && s->fill.lattice_gap <= 1.0, "0.01 <= lattice_gap <= 1");
  s->fill.jitter = fill.Double("jitter", 0.02);
  fill.Check("jitter", s->fill.jitter >= 0 && s->fill.jitter < 0.5 * s->fill.lattice_gap, "0 <= jitter < lattice_gap / 2 (no overlap)");
  s->fill.packing_fraction = fill.Double("packing_fraction", 0.82);
  fill.Check("packing_fraction", s->fill.packing_fraction > 0.1 && s->fill.packing_fraction < 0.907,
             "0.1 < packing_fraction < 0.907 (hexagonal close packing)");
  s->fill.settle_max_s = fill.Double("settle_max_s", 1.0);
  fill.Check("settle_max_s", s->fill.settle_max_s > 0 && s->fill.settle_max_s <= kMaxDuration_s, "0 < settle_max_s <= 10000");
  s->fill.settle_speed_m_s = fill.Double("settle_speed_m_s", 0.01);
  fill.Check("settle_speed_m_s", s->fill.settle_speed_m_s > 0 && std::isfinite(s->fill.settle_speed_m_s), "settle_speed_m_s > 0, finite");
  s->fill.grains = fill.Int("grains", 0);
  fill.Check("grains", s->fill.grains >= 0 && s->fill.grains <= 100000000, "0 <= grains <= 1e8 (0 = from fill_height_mm)");
  if (s->fill.grains > 0) s->fill.grains_where = fmt::format("{}: {} = {}", fill.Where("grains"), fill.Name("grains"), s->fill.grains);
}

// "file:line: key = value" of the key that set the baffle length (for messages).
std::string BaffleWhere(const ConfigTable& g) {
  for (const char* key : {"baffle_length_d", "baffle_length_mm", "width_mm"})
    if (g.Has(key)) return fmt::format("{}: {} = {}", g.Where(key), g.Name(key), g.ValueText(key));
  return g.Where("baffle_length_mm");
}

// [reinject] of a hopper. pile_surface needs a pile: with W_B = 0 the outlet spans the whole
// width, nothing holds the grains up, and a grain placed "on the pile" falls straight out.
void ParseReinject(const ConfigTable& re, const ConfigTable& geometry, Scene* s) {
  const double d = s->grains.diameter_m;
  s->reinject.mode = re.Choice("mode", "periodic", {"periodic", "pile_surface"}) == "periodic" ? ReinjectMode::kPeriodic
                                                                                             : ReinjectMode::kPileSurface;
  if (s->reinject.mode == ReinjectMode::kPileSurface && s->geometry.baffle_length_m <= 0)
    throw InputError(fmt::format(
        "{}: reinject.mode = \"pile_surface\" with a baffle length of 0 ({}): the outlet spans the whole width W = D, no "
        "pile stands on the outlet line, and a grain put on the \"pile surface\" falls straight out again; use "
        "reinject.mode = \"periodic\" (re-entry at the top of the box) or give the baffles a length > 0",
        re.Where("mode"), BaffleWhere(geometry)));
  s->reinject.below_m = MmToM(re.Double("below_mm", 0.0));
  re.Check("below_mm", s->reinject.below_m < s->geometry.baffle_height_m - d, "below_mm < baffle_height_mm - d");
  s->reinject.speed_m_s = re.Double("speed_m_s", 0.05);
  re.Check("speed_m_s", s->reinject.speed_m_s >= 0 && s->reinject.speed_m_s <= 1, "0 <= speed_m_s <= 1");
  s->reinject.interval_s = re.Double("interval_s", 1e-3);
  re.Check("interval_s", s->reinject.interval_s > 0 && std::isfinite(s->reinject.interval_s), "interval_s > 0, finite");
}

// [fields] of a hopper (present = enabled).
void ParseFields(const ConfigTable& f, Scene* s) {
  const double d = s->grains.diameter_m;
  FieldsParams& fp = s->fields;
  fp.enabled = true;
  fp.interval_s = f.Double("interval_s", 0.01);
  f.Check("interval_s", fp.interval_s > 0 && fp.interval_s <= s->time.duration_s, "0 < interval_s <= time.duration_s");
  fp.start_s = f.Double("start_s", s->time.warmup_min_s);
  f.Check("start_s", fp.start_s >= 0 && std::isfinite(fp.start_s), "start_s >= 0, finite (time after the outlet opened)");
  fp.cell_m = MmToM(f.Double("cell_mm", 2.0));
  f.Check("cell_mm", fp.cell_m > 0 && fp.cell_m <= s->geometry.width_m, "0 < cell_mm <= width of the hopper");
  cg::ParseKernelType(f.Choice("kernel", "lucy", {"lucy", "gauss"}), &fp.kernel);
  fp.width_m = MmToM(f.Double("width_mm", 2.0 * MToMm(d)));
  f.Check("width_mm", fp.width_m > 0 && fp.width_m <= s->geometry.width_m, "0 < width_mm <= width of the hopper");
  const std::int64_t block = f.Int("block_snapshots", 10);
  f.Check("block_snapshots", block >= 1 && block <= 1000000, "1 <= block_snapshots <= 1e6");
  fp.block_snapshots = static_cast<int>(block);
  fp.contacts = f.Bool("contacts", true);
  fp.outlet_band_m = MmToM(f.Double("outlet_band_mm", MToMm(d)));
  f.Check("outlet_band_mm", fp.outlet_band_m > 0 && fp.outlet_band_m < s->geometry.fill_height_m - s->geometry.baffle_height_m,
          "0 < outlet_band_mm < fill_height_mm - baffle_height_mm");
  fp.outlet_cell_m = MmToM(f.Double("outlet_cell_mm", 0.25 * MToMm(d)));
  f.Check("outlet_cell_mm", fp.outlet_cell_m > 0 && fp.outlet_cell_m <= 0.5 * s->geometry.outlet_m, "0 < outlet_cell_mm <= outlet_mm / 2");
  fp.outlet_width_m = MmToM(f.Double("outlet_width_mm", MToMm(d)));
  f.Check("outlet_width_mm", fp.outlet_width_m > 0 && fp.outlet_width_m <= s->geometry.outlet_m,
          "0 < outlet_width_mm <= outlet_mm (keep it well below R = outlet_mm / 2)");
  fp.transition_cell_m = MmToM(f.Double("transition_cell_mm", 5.0));
  f.Check("transition_cell_mm",
          fp.transition_cell_m > 0 && 3 * fp.transition_cell_m <= s->geometry.width_m &&
              2 * fp.transition_cell_m <= s->geometry.height_m - s->geometry.baffle_height_m,
          "0 < transition_cell_mm, at least 3 columns across the width and 2 rows above the outlet line");
  fp.transition_fraction = f.Double("transition_fraction", 0.05);
  f.Check("transition_fraction", fp.transition_fraction > 0 && fp.transition_fraction < 1, "0 < transition_fraction < 1");
}

// [order] and [clogging] of a hopper.
void ParseOrderAndClogging(const ConfigTable& order, const ConfigTable& clog, Scene* s) {
  s->order.interval_s = order.Double("interval_s", s->time.sample_interval_s);
  order.Check("interval_s", s->order.interval_s >= 0 && s->order.interval_s <= s->time.duration_s,
              "0 <= interval_s <= time.duration_s (0 = no ψ6 samples)");
  s->order.neighbour_factor = order.Double("neighbour_factor", 1.2);
  order.Check("neighbour_factor", s->order.neighbour_factor > 1 && s->order.neighbour_factor <= 2, "1 < neighbour_factor <= 2");
  s->order.ordered_above = order.Double("ordered_above", 0.8);
  order.Check("ordered_above", s->order.ordered_above > 0 && s->order.ordered_above < 1, "0 < ordered_above < 1");
  s->clog.no_flow_s = clog.Double("no_flow_s", 1.0);
  clog.Check("no_flow_s", s->clog.no_flow_s > 0 && std::isfinite(s->clog.no_flow_s), "no_flow_s > 0, finite");
  s->clog.stop_on_clog = clog.Bool("stop_on_clog", true);
}

// A grains scene: [[grain]] tables, scene.grains_file, [[wall]] segments.
void ParseExplicit(const ConfigFile& file, const ConfigTable& root, const ConfigTable& meta, Scene* s) {
  const double d = s->grains.diameter_m;
  for (const ConfigTable& t : root.TableArray("grain")) {
    ExplicitGrain grain;
    grain.x_m = MmToM(t.Double("x_mm"));
    grain.y_m = MmToM(t.Double("y_mm"));
    grain.vx_m_s = t.Double("vx_m_s", 0.0);
    grain.vy_m_s = t.Double("vy_m_s", 0.0);
    grain.omega_rad_s = t.Double("omega_rad_s", 0.0);
    grain.diameter_m = MmToM(t.Double("diameter_mm", MToMm(d)));
    t.Check("diameter_mm", grain.diameter_m > 0 && std::isfinite(grain.diameter_m), "diameter_mm > 0, finite");
    for (const char* key : {"x_mm", "y_mm", "vx_m_s", "vy_m_s", "omega_rad_s"})
      if (t.Has(key)) t.Check(key, std::isfinite(t.Double(key)), fmt::format("{} finite", key));
    s->explicit_grains.push_back(grain);
  }
  if (meta.Has("grains_file")) {
    std::filesystem::path p = meta.String("grains_file");
    if (p.is_relative()) p = std::filesystem::path(file.path()).parent_path() / p;
    const std::int64_t frame = meta.Int("grains_frame", -1);
    const std::vector<ExplicitGrain> read =
        IsHdf5Name(p) ? ReadGrainsH5(p.string(), frame, d, meta.Where("grains_frame")) : ReadGrainsCsv(p.string(), d);
    if (meta.Has("grains_frame") && !IsHdf5Name(p))
      meta.Check("grains_frame", false, "grains_frame applies to an HDF5 grains_file (.h5, .hdf5, .h5md) only");
    for (const ExplicitGrain& g : read) s->explicit_grains.push_back(g);
  }
  if (s->explicit_grains.empty()) root.Check("grain", false, "a grains scene needs at least one [[grain]] or scene.grains_file");
  for (const ConfigTable& t : root.TableArray("wall")) {
    const std::vector<double> from = t.DoubleArray("from_mm"), to = t.DoubleArray("to_mm");
    t.Check("from_mm", from.size() == 2, "from_mm = [x, y]");
    t.Check("to_mm", to.size() == 2, "to_mm = [x, y]");
    t.Check("from_mm", std::isfinite(from[0]) && std::isfinite(from[1]), "finite coordinates");
    t.Check("to_mm", std::isfinite(to[0]) && std::isfinite(to[1]), "finite coordinates");
    t.Check("to_mm", std::hypot(to[0] - from[0], to[1] - from[1]) > 0, "to_mm != from_mm (a segment of positive length)");
    s->walls.push_back({MmToM(from[0]), MmToM(from[1]), MmToM(to[0]), MmToM(to[1])});
  }
}

// The whole scene, table by table in the order their rules depend on each other.
Scene Parse(const ConfigFile& file) {
  Scene s;
  s.path = file.path();
  s.text = file.text();
  const ConfigTable root = file.Root();
  const ConfigTable meta = root.Table("scene");
  ParseMeta(file, meta, &s);
  ParseGrains(root.Table("grains"), &s);
  ParseContact(root.Table("contact"), &s);
  ParseGravity(root.Table("gravity"), &s);
  ParseTime(root.Table("time"), &s);
  ParseRun(root.Table("run"), root.Table("neighbour"), &s);
  if (s.kind == SceneKind::kHopper) {
    const ConfigTable geometry = root.Table("geometry");
    ParseGeometry(geometry, &s);
    ParseFill(root.Table("fill"), &s);
    ParseReinject(root.Table("reinject"), geometry, &s);
    if (root.HasTable("fields")) ParseFields(root.Table("fields"), &s);
    ParseOrderAndClogging(root.Table("order"), root.Table("clogging"), &s);
  } else {
    ParseExplicit(file, root, meta, &s);
  }
  ResolveTimeStep(&s);
  file.RejectUnknownKeys();
  return s;
}

}  // namespace

Scene LoadScene(const std::string& path) { return Parse(ConfigFile::Load(path)); }
Scene ParseScene(const std::string& text, const std::string& name) { return Parse(ConfigFile::FromString(text, name)); }
Scene ParseScene(const ConfigFile& file) { return Parse(file); }

}  // namespace hopper::sim
