// Field sampling of a hopper run with cg/ and the outputs of the fields (see fields.hpp).
#include "sim/scene/fields.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "cg/profile_io.hpp"
#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/units.hpp"
#include "sim/scene/flow_stats.hpp"

namespace hopper::sim {
namespace {

// Square cells of `cell` across [0, W], centred between the side walls; rows from y0 up to y1.
cg::Grid SquareGrid(double width_m, double y0_m, double y1_m, double cell_m) {
  cg::Grid g;
  g.nx = std::max(1, static_cast<int>(std::floor(width_m / cell_m + 1e-9)));
  g.ny = std::max(1, static_cast<int>(std::ceil((y1_m - y0_m) / cell_m - 1e-9)));
  g.dx_m = g.dy_m = cell_m;
  g.x0_m = 0.5 * (width_m - g.nx * cell_m);
  g.y0_m = y0_m;
  return g;
}

// The options of one of the run's field grids: its grid, geometry and kernel width, with the
// kernel and block length every grid of [fields] shares; InputError naming `what` when invalid.
cg::Options FieldGridOptions(const FieldsParams& f, const cg::Grid& grid, cg::Geometry geometry, double width_m,
                             const char* what) {
  cg::Options o;
  o.grid = grid;
  o.geometry = geometry;
  o.kernel = f.kernel;
  o.width_m = width_m;
  o.block_snapshots = f.block_snapshots;
  std::string why;
  if (!o.Validate(&why)) throw InputError(fmt::format("[fields] {}: {}", what, why));
  return o;
}

}  // namespace

cg::Options GridOptions(const Scene& scene) {
  const FieldsParams& f = scene.fields;
  return FieldGridOptions(f, SquareGrid(scene.geometry.width_m, 0.0, scene.geometry.height_m, f.cell_m), cg::Geometry::kXY,
                          f.width_m, "grid (cell_mm, width_mm)");
}

cg::Options BandOptions(const Scene& scene) {
  const FieldsParams& f = scene.fields;
  cg::Grid band = SquareGrid(scene.geometry.width_m, scene.geometry.baffle_height_m,
                             scene.geometry.baffle_height_m + f.outlet_cell_m, f.outlet_cell_m);
  band.ny = 1;
  band.dy_m = f.outlet_band_m;
  return FieldGridOptions(f, band, cg::Geometry::kX, f.outlet_width_m,
                          "outlet band (outlet_band_mm, outlet_cell_mm, outlet_width_mm)");
}

cg::Options TransitionOptions(const Scene& scene) {
  const FieldsParams& f = scene.fields;
  const HopperGeometry& g = scene.geometry;
  cg::Grid grid = SquareGrid(g.width_m, g.baffle_height_m, g.height_m, f.transition_cell_m);
  // Whole cells only, below the top of the box.
  grid.ny = std::max(1, static_cast<int>(std::floor((g.height_m - g.baffle_height_m) / f.transition_cell_m + 1e-9)));
  return FieldGridOptions(f, grid, cg::Geometry::kXY, f.transition_cell_m, "transition grid (transition_cell_mm)");
}

FieldSampler::FieldSampler(const Scene& scene, double dt_s)
    : scene_(scene), every_(std::max<std::int64_t>(1, std::llround(scene.fields.interval_s / dt_s))) {
  // First snapshot: the first multiple of every_ at or after start_s.
  const std::int64_t start = static_cast<std::int64_t>(std::ceil(scene.fields.start_s / dt_s - 1e-9));
  first_step_ = ((start + every_ - 1) / every_) * every_;
  grid_ = std::make_unique<cg::TimeAveragedFields>(GridOptions(scene));
  band_ = std::make_unique<cg::TimeAveragedFields>(BandOptions(scene));
  transition_ = std::make_unique<cg::TimeAveragedFields>(TransitionOptions(scene));
}

void FieldSampler::AfterStep(Solver& solver) {
  const std::int64_t step = solver.step();
  if (step >= first_step_ && step % every_ == 0) Sample(solver);
  // Contacts are recorded during the force evaluation of the next step: ask one step ahead.
  const std::int64_t next = step + 1;
  if (scene_.fields.contacts && next >= first_step_ && next % every_ == 0) {
    requested_at_ = solver.contacts_step();
    requested_ = true;
    solver.RequestContacts();
  }
}

void FieldSampler::Sample(Solver& solver) {
  const Particles& p = solver.particles();
  const std::size_t n = p.size();
  cg::Particles view;
  view.x_m = p.x_m.data();
  view.y_m = p.y_m.data();
  view.vx_m_s = p.vx_m_s.data();
  view.vy_m_s = p.vy_m_s.data();
  view.radius_m = p.radius_m.data();
  view.mass_kg = p.mass_kg.data();
  view.n = n;

  cg::Contacts contacts;
  const bool with_contacts = scene_.fields.contacts && requested_ && solver.contacts_step() != requested_at_;
  requested_ = false;
  if (with_contacts) {
    const std::vector<ContactRecord>& rec = solver.contacts();
    const std::size_t m = rec.size();
    cx_.resize(m), cy_.resize(m), cxi_.resize(m), cyi_.resize(m), cfx_.resize(m), cfy_.resize(m), cbx_.resize(m), cby_.resize(m);
    for (std::size_t k = 0; k < m; ++k) {
      const ContactRecord& c = rec[k];
      HOPPER_CHECK(c.i < n) << "contact record names grain index " << c.i << " of " << n;
      const double xi = p.x_m[c.i], yi = p.y_m[c.i];
      cx_[k] = c.x_m, cy_[k] = c.y_m, cxi_[k] = xi, cyi_[k] = yi, cfx_[k] = c.fx_N, cfy_[k] = c.fy_N;
      if (c.is_wall()) {
        cbx_[k] = xi - c.x_m, cby_[k] = yi - c.y_m;
      } else {
        const auto j = static_cast<std::size_t>(c.j);
        HOPPER_CHECK(j < n) << "contact record names grain index " << j << " of " << n;
        cbx_[k] = xi - p.x_m[j], cby_[k] = yi - p.y_m[j];
      }
    }
    contacts = {cx_.data(), cy_.data(), cxi_.data(), cyi_.data(), cfx_.data(), cfy_.data(), cbx_.data(), cby_.data(), m};
  }
  grid_->Add(view, with_contacts ? &contacts : nullptr);
  band_->Add(view, nullptr);
  transition_->Add(view, nullptr);

  // Number flux through the band, −Σ m_i v_y,i / (h m̄): the integral of the profile's mass flux.
  const double y0 = scene_.geometry.baffle_height_m, h = scene_.fields.outlet_band_m;
  double mass = 0, momentum = 0;
  for (std::size_t i = 0; i < n; ++i) {
    mass += p.mass_kg[i];
    if (p.y_m[i] >= y0 && p.y_m[i] < y0 + h) momentum += p.mass_kg[i] * p.vy_m_s[i];
  }
  mean_mass_kg_ = n ? mass / static_cast<double>(n) : 0.0;
  band_flux_.push_back(mean_mass_kg_ > 0 ? -momentum / (h * mean_mass_kg_) : 0.0);
  if (snapshots_ == 0) first_s_ = solver.time_s();
  last_s_ = solver.time_s();
  ++snapshots_;
}

FieldsResult FieldSampler::Result() const {
  FieldsResult r;
  r.enabled = true;
  r.snapshots = snapshots_;
  r.first_s = first_s_;
  r.last_s = last_s_;
  r.every_steps = every_;
  r.grid = grid_->Result();
  r.band = band_->Result();
  r.transition = transition_->Result();
  const HopperGeometry& g = scene_.geometry;
  const double centre = 0.5 * g.width_m;
  if (snapshots_ == 0) {
    r.profile_message = "no snapshot was taken (the run ended before fields.start_s)";
  } else {
    try {
      r.profile = cg::ExtractOutletProfile(r.band, centre, g.outlet_m, 0);
      r.profile_ok = true;
      r.janda = cg::FitJanda(r.profile, 0.9);
    } catch (const InputError& e) {
      r.profile_message = e.what();
    }
    cg::TransitionGeometry tg;
    tg.centre_x_m = centre;
    tg.left_wall_x_m = 0.0;
    tg.right_wall_x_m = g.width_m;
    tg.outlet_y_m = g.baffle_height_m;
    tg.fraction = scene_.fields.transition_fraction;
    // Rows of the pile only: dense rows have a mean packing fraction of at least half that of
    // the densest row. Above the pile dV vanishes because there are no grains (and the
    // velocities have no standard error), so a "transition" there is the end of the pile, not of
    // the funnel; FindTransitionHeight sees the pile rows only.
    const cg::Fields& t = r.transition;
    std::vector<double> row_phi(t.grid.ny, 0.0);
    double phi_max = 0;
    for (int iy = 0; iy < t.grid.ny; ++iy) {
      for (int ix = 0; ix < t.grid.nx; ++ix) row_phi[iy] += t.packing_fraction[t.Index(ix, iy)] / t.grid.nx;
      phi_max = std::max(phi_max, row_phi[iy]);
    }
    int top = -1;
    for (int iy = 0; iy < t.grid.ny; ++iy)
      if (row_phi[iy] >= 0.5 * phi_max) top = iy;
    const double top_h = top >= 0 ? t.grid.YCentre_m(top) - g.baffle_height_m : 0.0;
    cg::Fields pile = t;
    pile.grid.ny = std::max(1, top + 1);
    for (std::vector<double>* v : {&pile.vy_m_s, &pile.vy_m_s_se, &pile.vx_m_s, &pile.vx_m_s_se, &pile.packing_fraction,
                                   &pile.packing_fraction_se, &pile.density_kg_m2, &pile.density_kg_m2_se})
      v->resize(pile.grid.cells());
    r.transition_height = cg::FindTransitionHeight(pile, tg);
    const bool at_top = r.transition_height.ok && r.transition_height.height_m > top_h - 0.5 * t.grid.dy_m;
    if (at_top || (!r.transition_height.ok && r.transition_height.max_dv_m_s > 0)) {
      r.transition_height.ok = false;
      r.transition_height.message = fmt::format(
          "dV does not fall below {} of its maximum within the pile (top row with at least half the largest packing "
          "fraction: {:.1f} mm above the outlet line): the pile is too low for a mass-flow region, H_Tr not measured",
          scene_.fields.transition_fraction, MToMm(top_h));
    }
  }
  // Q from the profile: −Σ j dx / m̄ over the whole band.
  double q = 0;
  for (int ix = 0; ix < r.band.grid.nx; ++ix) {
    const std::size_t k = r.band.Index(ix, 0);
    q -= r.band.density_kg_m2[k] * r.band.vy_m_s[k] * r.band.grid.dx_m;
  }
  r.q_profile_per_s = mean_mass_kg_ > 0 ? q / mean_mass_kg_ : 0.0;
  r.q_profile_se_per_s = band_flux_.size() >= 64 ? BlockingStandardError(band_flux_).standard_error : std::nan("");
  return r;
}

void WriteFieldsH5(hid_t file, const FieldsResult& f) {
  if (!f.enabled) return;
  cg::WriteFields(file, "/fields", f.grid);
  cg::WriteFields(file, "/outlet_fields", f.band);
  cg::WriteFields(file, "/transition_fields", f.transition);
  if (f.profile_ok) cg::WriteOutletProfile(file, "/outlet_profile", f.profile, &f.janda);
  if (f.snapshots > 0) cg::WriteTransitionHeight(file, "/transition_height", f.transition_height);
  const auto scalar = [&](const std::string& name, double v, const std::string& unit) {
    H5WriteDoubles(file, "/results/" + name, {v}, {1}, unit);
  };
  scalar("fields_first_s", f.first_s, "s");
  scalar("fields_last_s", f.last_s, "s");
  scalar("Q_profile_grains_per_s", f.q_profile_per_s, "1/s");
  scalar("Q_profile_se_grains_per_s", f.q_profile_se_per_s, "1/s");
  H5WriteInts(file, "/results/fields_snapshots", {f.snapshots}, {1});
}

nlohmann::json FieldsToJson(const Scene& scene, const FieldsResult& f) {
  using nlohmann::json;
  const auto number = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  const FieldsParams& p = scene.fields;
  json j;
  j["snapshots"] = f.snapshots;
  j["interval_s"] = static_cast<double>(f.every_steps) * scene.time.step_s;
  j["first_s"] = f.first_s;
  j["last_s"] = f.last_s;
  j["started_before_steady"] = f.started_before_steady;
  j["kernel"] = cg::ToString(p.kernel);
  j["cell_mm"] = MToMm(p.cell_m);
  j["width_mm"] = MToMm(p.width_m);
  j["contacts"] = p.contacts;
  j["block_snapshots"] = p.block_snapshots;
  j["blocks"] = f.grid.blocks;
  j["outlet_band_mm"] = MToMm(p.outlet_band_m);
  j["Q_profile_grains_per_s"] = f.q_profile_per_s;
  j["Q_profile_se_grains_per_s"] = number(f.q_profile_se_per_s);
  j["outlet_profile"] = f.profile_ok ? cg::ToJson(f.profile) : json(nullptr);
  j["janda"] = f.profile_ok ? cg::ToJson(f.janda) : json(nullptr);
  if (!f.profile_ok) j["outlet_profile_message"] = f.profile_message;
  j["transition_height"] = f.snapshots > 0 ? cg::ToJson(f.transition_height) : json(nullptr);
  j["transition_cell_mm"] = MToMm(p.transition_cell_m);
  return j;
}

}  // namespace hopper::sim
