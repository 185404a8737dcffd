// Step 2 of hopper report, continued: outlet profiles, field maps, transition height,
// calibration diagnostics and load-cell traces (file layout: report_figures.cpp).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "cg/profiles.hpp"
#include "report/figure_builder.hpp"
#include "report/report.hpp"
#include "core/numbers.hpp"

namespace hopper::report {

using nlohmann::json;

namespace {

std::string RunLabel(const json& run) {
  return fmt::format("{} (D = {} mm, W_B = {} mm)", run.value("name", std::string("run")),
                     FormatNumber(JsonNumberAt(run, "D_mm"), 3), FormatNumber(JsonNumberAt(run, "W_B_mm"), 3));
}

const std::vector<double>* Col(const ProfileArrays& p, const char* name) {
  const auto it = p.columns.find(name);
  return it == p.columns.end() ? nullptr : &it->second;
}

double At(const std::vector<double>* v, std::size_t i) { return v && i < v->size() ? (*v)[i] : NAN; }

}  // namespace

namespace {

// One profile as a data block: raw columns (x in mm, v_y, φ, number flux J in grains/(mm s)) and
// the normalised forms against x/R; J_c by cg::CentreValue at x/R = 0 (the definition of the
// other centre values, cg/profiles.hpp), the same for the simulation and the video.
Block ProfileBlock(const ProfileArrays& p, const std::string& what, const std::vector<double>& number_flux,
                   const std::vector<double>& number_flux_se, double v_c, double phi_c) {
  Block blk{what,
            {"x_mm", "vy_m_s", "vy_se_m_s", "phi", "phi_se", "number_flux_grains_per_mm_s", "number_flux_se_grains_per_mm_s",
             "x_over_R", "v_over_v_c", "phi_over_phi_c", "flux_over_flux_c", "v_over_v_c_se", "phi_over_phi_c_se",
             "flux_over_flux_c_se"}};
  const auto* x = Col(p, "x_m");
  const auto* xr = Col(p, "x_over_R");
  double j_c = NAN, j_c_se = NAN;
  if (xr) cg::CentreValue(*xr, number_flux, number_flux_se, 0.0, &j_c, &j_c_se);
  for (std::size_t i = 0; i < x->size(); ++i) {
    const double j = i < number_flux.size() ? number_flux[i] : NAN, j_se = i < number_flux_se.size() ? number_flux_se[i] : NAN;
    blk.rows.push_back({(*x)[i] * 1e3, At(Col(p, "vy_m_s"), i), At(Col(p, "vy_m_s_se"), i), At(Col(p, "packing_fraction"), i),
                        At(Col(p, "packing_fraction_se"), i), j, j_se, At(xr, i), At(Col(p, "v_over_v_c"), i),
                        At(Col(p, "phi_over_phi_c"), i), j / j_c, At(Col(p, "vy_m_s_se"), i) / std::abs(v_c),
                        At(Col(p, "packing_fraction_se"), i) / phi_c, j_se / std::abs(j_c)});
  }
  return blk;
}

struct ProfilePanels {
  std::string vy, phi, flux, vy_n, phi_n, flux_n;
  void Add(int i, const std::string& style, const std::string& title) {
    auto one = [&](const char* cols) { return fmt::format("dat index {} using {} with yerrorbars {} title '{}', ", i, cols, style, Gp(title)); };
    vy += one("1:2:3"), phi += one("1:4:5"), flux += one("1:6:7"), vy_n += one("8:9:12"), phi_n += one("8:10:13"), flux_n += one("8:11:14");
  }
};

}  // namespace

// Outlet profiles v_y, φ, number flux (raw, top row) and normalised by their centre values
// against x/R with Janda's forms (bottom row): every simulation with an /outlet_profile and every
// tracked video with one, on the same axes.
Figure OutletProfiles(const ReportData& data, const std::string& dir, const std::string& gp) {
  const json& r = data.json;
  Builder b("outlet_profiles", "Outlet profiles of v_y, φ and flux, simulation and video", 1100, 760);
  ProfilePanels panels;
  std::string caption = "Error bars ± one standard error. ";
  const char* sim_colours[] = {"#c0392b", "#e67e22", "#7f1d1d", "#d4ac0d"};    // warm: simulations
  const char* video_colours[] = {"#1f4e9a", "#138d75", "#5dade2", "#2c3e50"};  // cold: videos
  double nu_plot = NAN;
  std::string nu_from;
  int sims = 0;
  if (r.contains("sim"))
    for (std::size_t k = 0; k < data.sim_profiles.size(); ++k) {
      const ProfileArrays& p = data.sim_profiles[k];
      const auto* x = Col(p, "x_m");
      if (!x || x->empty()) continue;
      const json& run = r["sim"]["runs"][k];
      // Number flux J = j / m̄ (the mass flux over the mean grain mass), in grains/(mm s).
      const double m = JsonNumberAt(run, "mean_grain_mass_kg");
      std::vector<double> j, j_se;
      for (std::size_t i = 0; i < x->size(); ++i) {
        j.push_back(At(Col(p, "flux_kg_m_s"), i) / m * 1e-3);
        j_se.push_back(At(Col(p, "flux_kg_m_s_se"), i) / m * 1e-3);
      }
      const json& op = run["fields"].value("outlet_profile", json::object());
      const std::string t = "sim " + run.value("name", std::string());
      const int i = b.Add(ProfileBlock(p, "simulation " + RunLabel(run) + ": outlet profile", j, j_se, JsonNumberAt(op, "vy_c_m_s"), JsonNumberAt(op, "phi_c")));
      panels.Add(i, fmt::format("pt 7 ps 0.5 lc rgb '{}'", sim_colours[sims++ % 4]), t);
      const json janda = run["fields"].value("janda", json::object());
      if (std::isnan(nu_plot) && janda.value("ok", false)) nu_plot = JsonNumberAt(janda, "nu"), nu_from = t;
      caption += fmt::format("{}: /outlet_profile of {}/results.h5", t, Shown(r, run.value("dir", std::string())));
      caption += std::isfinite(m) ? fmt::format(", J = j / m̄ with m̄ = {} mg", FormatNumber(m * 1e6, 3)) : ", no mean grain mass in results.json (no J)";
      caption += janda.value("ok", false) ? fmt::format(", Janda ν = {}. ", FormatPm(JsonNumberAt(janda, "nu"), JsonNumberAt(janda, "nu_se")))
                                          : fmt::format(" (no Janda ν: {}). ", janda.value("message", std::string("not fitted")));
    }
  // The clips with a profile; when one was rendered from a simulation trajectory (the like-for-like
  // comparison, as in the fields figure) only that one is drawn and the others are named.
  int videos = 0;
  bool from_trajectory = false;
  if (r.contains("video"))
    for (std::size_t k = 0; k < data.video_profiles.size(); ++k)
      if (Col(data.video_profiles[k], "x_m") && r["video"]["clips"][k].value("name", std::string()).find("trajectory") != std::string::npos)
        from_trajectory = true;
  std::string not_drawn;
  if (r.contains("video"))
    for (std::size_t k = 0; k < data.video_profiles.size(); ++k) {
      const ProfileArrays& p = data.video_profiles[k];
      const auto* x = Col(p, "x_m");
      const json& clip = r["video"]["clips"][k];
      const std::string name = clip.value("name", std::string());
      if (!x || x->empty()) continue;
      const json& op = clip["outlet_profile"];
      if (from_trajectory && name.find("trajectory") == std::string::npos) {
        not_drawn += std::string(not_drawn.empty() ? "" : ", ") + Shown(r, op.value("csv", clip.value("file", std::string())));
        continue;
      }
      if (JsonNumberAt(op, "ok") != 1) {
        caption += fmt::format("Video {}: no profile drawn ({}). ", name, op.value("message", std::string("not made")));
        continue;
      }
      std::vector<double> j, j_se;
      for (std::size_t i = 0; i < x->size(); ++i) {
        j.push_back(At(Col(p, "number_flux_per_m_s"), i) * 1e-3);
        j_se.push_back(At(Col(p, "number_flux_per_m_s_se"), i) * 1e-3);
      }
      const int i = b.Add(ProfileBlock(p, "video " + name + ": outlet profile from tracks", j, j_se, JsonNumberAt(op, "vy_c_m_s"), JsonNumberAt(op, "phi_c")));
      panels.Add(i, fmt::format("pt 6 ps 0.7 lc rgb '{}'", video_colours[videos++ % 4]), "video " + name);
      const std::string shown = Shown(r, op.value("csv", clip.value("file", std::string())));
      caption += fmt::format("Video {}: /outlet_profile of {}{} (tracked beads in a {} mm band above the outlet line, bins of {} mm)",
                             name, Shown(r, clip.value("file", std::string())), op.contains("csv") ? " and " + shown : std::string(),
                             FormatNumber(JsonNumberAt(op, "band_m") * 1e3, 3), FormatNumber(JsonNumberAt(op, "bin_m") * 1e3, 3));
      caption += JsonNumberAt(op, "janda_ok") == 1 ? fmt::format(", Janda ν = {}. ", FormatPm(JsonNumberAt(op, "janda_nu"), JsonNumberAt(op, "janda_nu_se")))
                                         : fmt::format(" (no Janda ν: {}). ", op.value("janda_message", std::string("not fitted")));
    }
  if (b.empty()) return b.Missing("no simulation with an outlet profile (a [fields] table in the scene, docs/scene.md) and no tracked video with one (an [outlet] in track.toml)");
  if (videos == 0) caption += "No tracked video with an outlet profile (hopper track with an [outlet] writes one). ";
  if (!not_drawn.empty())
    caption += "Drawn: the clip rendered from a simulation trajectory; the profiles of the other clips are in " + not_drawn + ". ";
  // Janda's self-similar forms: v/v_c = sqrt(1 - (x/R)^2), φ/φ_c = (1 - (x/R)^2)^(1/ν).
  Block janda{"Janda et al. (2012) forms; nu of " + (nu_from.empty() ? std::string("none") : nu_from),
              {"x_over_R", "sqrt_1_minus_x2", "phi_form", "flux_form"}};
  for (int k = 0; k <= 100; ++k) {
    const double x = -1 + 2.0 * k / 100, s = std::max(0.0, 1 - x * x);
    const double pf = std::isfinite(nu_plot) && nu_plot > 0 ? std::pow(s, 1 / nu_plot) : NAN;
    janda.rows.push_back({x, std::sqrt(s), pf, std::sqrt(s) * pf});
  }
  const int ij = b.Add(janda);
  panels.vy_n += fmt::format("dat index {} using 1:2 with lines lc rgb '#555555' title '√(1−(x/R)^2)', ", ij);
  if (std::isfinite(nu_plot)) {
    panels.phi_n += fmt::format("dat index {} using 1:3 with lines lc rgb '#555555' title '(1−(x/R)^2)^{{1/ν}}, ν = {}', ", ij,
                                FormatNumber(nu_plot, 3));
    panels.flux_n += fmt::format("dat index {} using 1:4 with lines lc rgb '#555555' title 'product of both', ", ij);
  }
  auto trim = [](std::string s) { return s.substr(0, s.size() - 2); };
  b.Script("set multiplot layout 2,3 margins 0.07,0.98,0.08,0.97 spacing 0.07,0.1\nset key top center font ',9' samplen 1 spacing 0.9");
  b.Script("set xlabel 'x (mm)'\nset ylabel 'v_y (m/s)'\nset offsets 0, 0, graph 0.45, graph 0.05\nplot " + trim(panels.vy));
  b.Script("set ylabel 'φ'\nset offsets 0, 0, graph 0.05, graph 0.45\nset key bottom center\nplot " + trim(panels.phi));
  b.Script("set ylabel 'number flux J (grains/(mm s))'\nset offsets 0, 0, graph 0.45, graph 0.05\nset key top center\nplot " + trim(panels.flux));
  b.Script("set offsets 0, 0, 0, 0\nset key bottom center\nset xlabel 'x / R'\nset xrange [-1.05:1.05]\nset yrange [0:1.6]\nset ylabel 'v_y / v_c'\nplot " +
           trim(panels.vy_n));
  b.Script("set ylabel 'φ / φ_c'\nplot " + trim(panels.phi_n));
  b.Script("set ylabel 'J / J_c'\nplot " + trim(panels.flux_n));
  b.Script("unset multiplot");
  b.fig().caption = caption +
                    "Top: raw profiles across the outlet (v_y and J negative downwards); bottom: normalised by the centre values "
                    "(interpolated at the outlet centre, cg::NormaliseOutletProfile for both) against x/R, with Janda's "
                    "self-similar forms. Filled points: simulation; open circles: video.";
  return b.Render(dir, gp);
}

namespace {

// A field map as image pixels: x, y, value (blank line after each row of cells).
Block MapBlock(const FieldMap& m, bool velocity, const std::string& what) {
  Block blk{what, {"x_mm", "y_mm", velocity ? "vy_m_s" : "packing_fraction"}};
  blk.scanlines = true;
  blk.row_length = static_cast<int>(m.x_mm.size());
  const std::vector<double>& v = velocity ? m.vy_m_s : m.packing_fraction;
  for (std::size_t j = 0; j < m.y_mm.size(); ++j)
    for (std::size_t i = 0; i < m.x_mm.size(); ++i) blk.rows.push_back({m.x_mm[i], m.y_mm[j], v[j * m.x_mm.size() + i]});
  return blk;
}

}  // namespace

// Velocity and packing maps: the first simulation with /fields beside a tracked video with
// /fields (the one rendered from a simulation trajectory when there is one).
Figure FieldMaps(const ReportData& data, const std::string& dir, const std::string& gp) {
  const json& r = data.json;
  Builder b("fields", "Velocity and packing maps, simulation and video", 1100, 560);
  int sim = -1, vid = -1;
  for (std::size_t k = 0; k < data.sim_fields.size(); ++k)
    if (!data.sim_fields[k].vy_m_s.empty() && sim < 0) sim = static_cast<int>(k);
  for (std::size_t k = 0; k < data.video_fields.size(); ++k) {
    if (data.video_fields[k].vy_m_s.empty()) continue;
    const std::string name = r["video"]["clips"][k].value("name", std::string());
    if (vid < 0 || name.find("trajectory") != std::string::npos) vid = static_cast<int>(k);
  }
  if (sim < 0 && vid < 0) return b.Missing("no /fields in any results.h5 or tracks.h5");
  std::string caption;
  std::vector<std::pair<int, std::string>> columns;  // (index of vy block, title)
  if (sim >= 0) {
    const json& run = r["sim"]["runs"][sim];
    const int iv = b.Add(MapBlock(data.sim_fields[sim], true, "simulation v_y map, " + RunLabel(run)));
    b.Add(MapBlock(data.sim_fields[sim], false, "simulation packing map, " + RunLabel(run)));
    columns.push_back({iv, "simulation"});
    caption += fmt::format("Simulation: /fields of {}/results.h5. ", Shown(r, run.value("dir", std::string())));
  } else {
    caption += "Simulation maps missing (no /fields in any results.h5). ";
  }
  if (vid >= 0) {
    const json& clip = r["video"]["clips"][vid];
    const int iv = b.Add(MapBlock(data.video_fields[vid], true, "video v_y map, " + clip.value("name", std::string())));
    b.Add(MapBlock(data.video_fields[vid], false, "video packing map, " + clip.value("name", std::string())));
    columns.push_back({iv, "video"});
    caption += fmt::format("Video: /fields of {}. ", Shown(r, clip.value("file", std::string())));
  } else {
    caption += "Video maps missing (no tracks.h5 with /fields). ";
  }
  // One extent and one colour scale for the maps of a quantity, so that they compare at a glance.
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300, v0 = 1e300, v1 = -1e300;
  for (const FieldMap* m : {sim >= 0 ? &data.sim_fields[sim] : nullptr, vid >= 0 ? &data.video_fields[vid] : nullptr}) {
    if (!m) continue;
    const double hx = m->x_mm.size() > 1 ? (m->x_mm[1] - m->x_mm[0]) / 2 : 0.5, hy = m->y_mm.size() > 1 ? (m->y_mm[1] - m->y_mm[0]) / 2 : 0.5;
    x0 = std::min(x0, m->x_mm.front() - hx), x1 = std::max(x1, m->x_mm.back() + hx);
    y0 = std::min(y0, m->y_mm.front() - hy), y1 = std::max(y1, m->y_mm.back() + hy);
    for (double v : m->vy_m_s)
      if (std::isfinite(v)) v0 = std::min(v0, v), v1 = std::max(v1, v);
  }
  const int n = static_cast<int>(columns.size());
  b.Script(fmt::format("set multiplot layout 1,{} margins 0.05,0.95,0.1,0.92 spacing 0.06,0.1", 2 * n));
  b.Script(fmt::format("set size ratio -1\nset xrange [{}:{}]\nset yrange [{}:{}]\nset xtics 10\nset xlabel 'x (mm)'\n"
                       "set ylabel 'y (mm)'\nunset key\nunset grid\nset title font ',10'",
                       x0, x1, y0, y1));
  b.Script(fmt::format("set cbrange [{}:{}]", v0 < v1 ? v0 : -1, v0 < v1 ? std::max(v1, 0.0) : 0));
  b.Script("set palette defined (0 '#08306b', 0.5 '#6baed6', 1 '#ffffff')");
  for (const auto& [iv, title] : columns)
    b.Script(fmt::format("set title '{}: v_y (m/s)'\nplot dat index {} using 1:2:3 with image pixels", Gp(title), iv));
  b.Script("set palette defined (0 '#ffffff', 0.4 '#fee391', 0.7 '#fe9929', 1 '#662506')\nset cbrange [0:0.95]");
  for (const auto& [iv, title] : columns)
    b.Script(fmt::format("set title '{}: φ'\nplot dat index {} using 1:2:3 with image pixels", Gp(title), iv + 1));
  b.Script("unset multiplot");
  b.fig().caption = caption + "Both coarse-grained by cg/ (the same code); left the vertical velocity v_y, right the packing fraction φ, on one extent and one colour scale per quantity.";
  return b.Render(dir, gp);
}

// ΔV(h) of each simulation and H_Tr ± σ against W_B.
Figure TransitionHeight(const ReportData& data, const std::string& dir, const std::string& gp) {
  const json& r = data.json;
  Builder b("h_tr_vs_wb", "Transition height H_Tr against W_B", 1000, 450);
  std::string left, right, caption;
  Block pts{"simulation: W_B, H_Tr and its standard error", {"W_B_mm", "H_Tr_mm", "H_Tr_se_mm"}};
  if (r.contains("sim"))
    for (std::size_t k = 0; k < r["sim"]["runs"].size(); ++k) {
      const json& run = r["sim"]["runs"][k];
      const json th = run.contains("fields") ? run["fields"].value("transition_height", json()) : json();
      if (th.is_object() && th.value("ok", false) && std::isfinite(JsonNumberAt(th, "H_Tr_mm")))
        pts.rows.push_back({JsonNumberAt(run, "W_B_mm"), JsonNumberAt(th, "H_Tr_mm"), JsonNumberAt(th, "H_Tr_se_mm")});
      const ProfileArrays& t = data.sim_transition[k];
      const auto* y = Col(t, "y_m");
      if (!y || y->empty()) continue;
      Block dv{"simulation " + RunLabel(run) + ": dV(h) = V_C - V_W", {"h_mm", "dV_m_s", "dV_se_m_s"}};
      for (std::size_t i = 0; i < y->size(); ++i) dv.rows.push_back({(*y)[i] * 1e3, At(Col(t, "dv_m_s"), i), At(Col(t, "dv_m_s_se"), i)});
      const int i = b.Add(dv);
      left += fmt::format("dat index {} using 1:2:3 with yerrorlines pt 7 ps 0.5 title 'sim {}', ", i, run.value("name", std::string()));
      caption += fmt::format("{}: /transition_height of {}/results.h5. ", run.value("name", std::string()), Shown(r, run.value("dir", std::string())));
    }
  const int ip = b.Add(pts);
  if (ip >= 0) right = fmt::format("dat index {} using 1:2:3 with yerrorbars pt 7 lc rgb '#c0392b' title 'simulation'", ip);
  if (b.empty()) return b.Missing("no simulation with a transition height (a [fields] table in the scene)");
  if (r.contains("sim"))
    for (const json& run : r["sim"]["runs"]) {
      const json th = run.contains("fields") ? run["fields"].value("transition_height", json()) : json();
      if (th.is_object() && !th.value("ok", false))
        caption += fmt::format("H_Tr of {} not measured: {}. ", run.value("name", std::string()), th.value("message", std::string()));
    }
  b.Script(fmt::format("set multiplot layout 1,{} margins 0.08,0.98,0.13,0.93 spacing 0.1,0.1", right.empty() || left.empty() ? 1 : 2));
  if (!left.empty())
    b.Script("set xlabel 'height above the outlet h (mm)'\nset ylabel 'ΔV = V_C − V_W (m/s)'\nset key top right\nplot " +
             left.substr(0, left.size() - 2));
  b.Script("set xlabel 'W_B (mm)'\nset ylabel 'H_{Tr} (mm)'\nset key top left\nset autoscale\nset offsets graph 0.2, graph 0.2, graph 0.2, graph 0.2");
  if (!right.empty()) b.Script("plot " + right);
  b.Script("unset multiplot");
  if (!left.empty()) caption += std::string(right.empty() ? "" : "Left: ") + "ΔV, the centre minus the wall downward speed, against the height above the outlet. ";
  if (!right.empty()) caption += std::string(left.empty() ? "" : "Right: ") + "H_Tr (where ΔV falls below 5 % of its maximum) ± σ against W_B.";
  b.fig().caption = caption;
  return b.Render(dir, gp);
}

namespace {

// The parameter values of a calibration run: "theta" as an object {name: value} or an array in
// the order of `names`, or the names as keys of the run itself.
bool Theta(const json& run, const std::vector<std::string>& names, double* a, double* c) {
  const json t = run.contains("theta") ? run["theta"] : run;
  auto value = [&](std::size_t i) {
    if (t.is_array() && i < t.size() && t[i].is_number()) return t[i].get<double>();
    return t.is_object() ? JsonNumberAt(t, names[i].c_str()) : NAN;
  };
  *a = value(0);
  *c = value(1);
  return std::isfinite(*a) && std::isfinite(*c);
}

// The 95 % ellipse of the calibrated parameters from their σ and correlation (calibration.json
// "parameters", "correlation"): chi2(2 dof, 0.95) = 5.991; 101 points, the first at angle 0.
Block PosteriorEllipse(const json& c, const std::vector<std::string>& names) {
  Block ellipse{"95 % ellipse of the calibrated parameters (sigma, correlation)", {names[0], names[1]}};
  const double m0 = JsonNumberAt(c["parameters"][0], "value"), m1 = JsonNumberAt(c["parameters"][1], "value");
  const double s0 = JsonNumberAt(c["parameters"][0], "sigma"), s1 = JsonNumberAt(c["parameters"][1], "sigma");
  double rho = 0;
  if (c.contains("correlation")) {
    const json& cm = c["correlation"].is_object() ? c["correlation"].value("matrix", json()) : c["correlation"];
    if (cm.is_array() && cm.size() >= 2 && cm[0].is_array() && cm[0].size() >= 2 && cm[0][1].is_number()) rho = cm[0][1].get<double>();
  }
  if (std::isfinite(m0 * m1 * s0 * s1)) {
    const double k = std::sqrt(5.991);
    for (int i = 0; i <= 100; ++i) {
      const double t = 2 * M_PI * i / 100;
      const double u = std::cos(t), v = rho * std::cos(t) + std::sqrt(std::max(0.0, 1 - rho * rho)) * std::sin(t);
      ellipse.rows.push_back({m0 + k * s0 * u, m1 + k * s1 * v});
    }
  }
  return ellipse;
}

std::vector<double> Numbers(const json& a) {
  std::vector<double> v;
  if (a.is_array())
    for (const json& x : a) v.push_back(x.is_number() ? x.get<double>() : NAN);
  return v;
}

bool Uniform(const std::vector<double>& v) {
  for (std::size_t i = 2; i < v.size(); ++i)
    if (std::abs((v[i] - v[i - 1]) - (v[1] - v[0])) > 1e-6 * std::abs(v[1] - v[0])) return false;
  return v.size() >= 2 && v[1] > v[0];
}

}  // namespace

// DEM design points (coloured by iteration), posterior samples with the 95 % ellipse of the
// calibrated parameters, and the convergence history, from calibration.json (+ calibration.h5).
Figure CalibrationDiagnostics(const ReportData& data, const std::string& dir, const std::string& gp) {
  const json& r = data.json;
  Builder b("calibration", "Calibration diagnostics", 1100, 450);
  if (!r.contains("calibration")) return b.Missing("calibration part missing (no calibration.json of hopper calibrate)");
  const json& c = r["calibration"];
  std::vector<std::string> names;
  for (const json& p : c.value("parameters", json::array())) names.push_back(p.value("name", std::string()));
  if (names.size() < 2) return b.Missing("calibration.json has fewer than two parameters");
  Block design{"DEM design points: " + names[0] + ", " + names[1] + ", iteration, W_B_mm", {names[0], names[1], "iteration", "W_B_mm"}};
  for (const json& run : c.value("runs", json::array())) {
    double a, t;
    if (Theta(run, names, &a, &t)) design.rows.push_back({a, t, JsonNumberAt(run, "iteration"), JsonNumberAt(run, "W_B_mm")});
  }
  Block samples{"posterior samples (calibration.h5 /posterior/samples, thinned)", {names[0], names[1]}};
  for (const auto& x : data.posterior_samples) samples.rows.push_back(x);
  for (const json& x : c.value("posterior", json::object()).value("samples", json::array()))
    if (x.is_array() && x.size() >= 2 && x[0].is_number() && x[1].is_number()) samples.rows.push_back({x[0].get<double>(), x[1].get<double>()});
  Block ellipse = PosteriorEllipse(c, names);
  // Convergence: the best point θ* of each iteration with its Laplace σ, and the log posterior.
  Block history{"convergence history: iteration, theta* with sigma, log posterior",
                {"iteration", names[0], names[0] + "_sigma", names[1], names[1] + "_sigma", "log_posterior"}};
  for (const json& h : c.value("history", json::array())) {
    const json ts = h.value("theta_star", json::array()), sl = h.value("sigma_laplace", json::array());
    auto at = [](const json& a, std::size_t i) { return a.is_array() && i < a.size() && a[i].is_number() ? a[i].get<double>() : NAN; };
    history.rows.push_back({JsonNumberAt(h, "iteration"), at(ts, 0), at(sl, 0), at(ts, 1), at(sl, 1), JsonNumberAt(h, "log_posterior")});
  }
  const int id = b.Add(design), is = b.Add(samples), ie = b.Add(ellipse), ih = b.Add(history);
  if (b.empty()) return b.Missing("calibration.json has no design runs, posterior samples, σ or history to plot");
  std::string left;
  if (is >= 0) left += fmt::format("dat index {} using 1:2 with points pt 7 ps 0.2 lc rgb '#aaaaaa' title 'posterior samples', ", is);
  if (id >= 0) left += fmt::format("dat index {} using 1:2:3 with points pt 7 ps 1.2 lc palette title 'DEM runs (colour: iteration)', ", id);
  if (ie >= 0) left += fmt::format("dat index {} using 1:2 with lines lw 2 lc rgb '#c0392b' title '95 % ellipse', ", ie);
  b.Script(fmt::format("set multiplot layout 1,2 margins 0.08,0.92,0.25,0.95 spacing 0.14,0.1\nset xlabel '{}'\nset ylabel '{}'",
                       Gp(names[0]), Gp(names[1])));
  b.Script("set key below font ',9'\nset palette defined (0 '#2166ac', 1 '#92c5de', 2 '#f4a582', 3 '#b2182b')\nunset cblabel");
  // Iterations are whole numbers; -1 marks the confirmation runs at θ* (calibration.json runs[].role).
  double it_lo = 0, it_hi = 1;
  for (const auto& row : design.rows)
    if (std::isfinite(row[2])) it_lo = std::min(it_lo, row[2]), it_hi = std::max(it_hi, row[2]);
  b.Script(fmt::format("set cbrange [{}:{}]\nset cbtics 1\n{}", it_lo - 0.5, it_hi + 0.5, it_lo < 0 ? "set cbtics add ('confirmation' -1)" : ""));
  // The right panel's θ* axis spans the design, not the (possibly huge) Laplace σ of an
  // unidentified parameter: error bars leave the frame where σ exceeds it.
  double y_lo = INFINITY, y_hi = -INFINITY;
  for (const auto& row : design.rows) y_lo = std::min({y_lo, row[0], row[1]}), y_hi = std::max({y_hi, row[0], row[1]});
  for (const auto& row : history.rows)
    for (double v : {row[1], row[3]})
      if (std::isfinite(v)) y_lo = std::min(y_lo, v), y_hi = std::max(y_hi, v);
  const std::string theta_range =
      std::isfinite(y_lo) && y_hi > y_lo ? fmt::format("set yrange [{}:{}]\n", y_lo - 0.15 * (y_hi - y_lo), y_hi + 0.15 * (y_hi - y_lo)) : "";
  if (!left.empty()) b.Script("plot " + left.substr(0, left.size() - 2));
  if (ih >= 0)
    b.Script(theta_range + fmt::format("set xlabel 'iteration'\nset ylabel 'θ* ± σ (Laplace)'\nset y2label 'log posterior'\nset y2tics\nset ytics nomirror\n"
                         "unset colorbox\nset key below\nset xtics 1\nset offsets 0.3, 0.3, 0, 0\n"
                         "plot dat index {0} using 1:2:3 with yerrorlines pt 7 lc rgb '#1f4e9a' title '{1}', "
                         "dat index {0} using 1:4:5 with yerrorlines pt 5 lc rgb '#e67e22' title '{2}', "
                         "dat index {0} using 1:6 axes x1y2 with linespoints pt 2 dt 2 lc rgb '#555555' title 'log posterior'",
                         ih, Gp(names[0]), Gp(names[1])));
  b.Script("unset multiplot");
  b.fig().caption = fmt::format("From {}{}: left the DEM runs in parameter space (colour: iteration), the posterior "
                                "samples of the surrogate and the 95 % ellipse of the calibrated parameters (σ and correlation); "
                                "right the best point θ* of each iteration with its Laplace σ (bars leave the frame where σ exceeds "
                                "the design's range) and the log posterior. Iteration −1: the confirmation runs at θ*.",
                                Shown(r, c.value("file", std::string())), data.posterior_samples.empty() ? "" : " and calibration.h5");
  return b.Render(dir, gp);
}

// The misfit surface of the calibration (calibration.json "misfit_surface": chi2[j][i] of the
// surrogate against the lab at (x[i], y[j])): Δχ² = χ² − χ²_min as a colour map with the
// contours Δχ² = 2.30 and 6.18 (68.3 % and 95.4 % for two parameters), the DEM design points,
// θ* and the 95 % ellipse of the calibrated parameters. gnuplot writes the contour lines it
// draws to calibration_misfit_contours.dat.
Figure CalibrationMisfit(const ReportData& data, const std::string& dir, const std::string& gp) {
  const json& r = data.json;
  Builder b("calibration_misfit", "Calibration misfit surface", 900, 620);
  if (!r.contains("calibration")) return b.Missing("calibration part missing (no calibration.json of hopper calibrate)");
  const json& c = r["calibration"];
  if (!c.contains("misfit_surface") || !c["misfit_surface"].is_object())
    return b.Missing("calibration.json has no \"misfit_surface\" (written by a hopper calibrate that maps χ² over the parameter grid)");
  const json& m = c["misfit_surface"];
  const std::vector<double> x = Numbers(m.value("x", json())), y = Numbers(m.value("y", json()));
  const json& chi2 = m.value("chi2", json());
  std::vector<std::string> names;
  for (const json& p : m.value("parameters", json::array())) names.push_back(p.is_string() ? p.get<std::string>() : "?");
  bool shape = names.size() == 2 && x.size() >= 2 && y.size() >= 2 && chi2.is_array() && chi2.size() == y.size();
  for (std::size_t j = 0; shape && j < y.size(); ++j) shape = chi2[j].is_array() && chi2[j].size() == x.size();
  if (!shape)
    return b.Missing(fmt::format("calibration.json misfit_surface is not a grid: needs parameters [2 names], x [nx >= 2], y [ny >= 2] "
                                 "and chi2 [ny][nx] (got {} names, {} x, {} y, {} chi2 rows)",
                                 names.size(), x.size(), y.size(), chi2.is_array() ? chi2.size() : 0));
  double chi2_min = JsonNumberAt(m, "chi2_min");
  if (!std::isfinite(chi2_min)) {
    chi2_min = INFINITY;
    for (const json& row : chi2)
      for (double v : Numbers(row)) chi2_min = std::min(chi2_min, v);
  }
  Block grid{"misfit surface: " + names[0] + ", " + names[1] + ", chi2, dchi2 = chi2 - chi2_min (one scan per y)",
             {names[0], names[1], "chi2", "dchi2"}};
  grid.scanlines = true;
  grid.row_length = static_cast<int>(x.size());
  double dmax = 0;
  for (std::size_t j = 0; j < y.size(); ++j) {
    const std::vector<double> row = Numbers(chi2[j]);
    for (std::size_t i = 0; i < x.size(); ++i) {
      grid.rows.push_back({x[i], y[j], row[i], row[i] - chi2_min});
      if (std::isfinite(row[i])) dmax = std::max(dmax, row[i] - chi2_min);
    }
  }
  Block design{"DEM design points: " + names[0] + ", " + names[1] + ", iteration, chi2 of the run (NaN: none)",
               {names[0], names[1], "iteration", "chi2"}};
  for (const json& run : c.value("runs", json::array())) {
    double a, t;
    if (Theta(run, names, &a, &t)) design.rows.push_back({a, t, JsonNumberAt(run, "iteration"), JsonNumberAt(run, "chi2")});
  }
  std::vector<std::string> cal_names;
  for (const json& p : c.value("parameters", json::array())) cal_names.push_back(p.value("name", std::string()));
  const bool same = cal_names.size() >= 2 && cal_names[0] == names[0] && cal_names[1] == names[1];
  Block star{"theta* (calibrated values) with sigma", {names[0], names[1], names[0] + "_sigma", names[1] + "_sigma"}};
  if (same && std::isfinite(JsonNumberAt(c["parameters"][0], "value")) && std::isfinite(JsonNumberAt(c["parameters"][1], "value")))
    star.rows.push_back({JsonNumberAt(c["parameters"][0], "value"), JsonNumberAt(c["parameters"][1], "value"), JsonNumberAt(c["parameters"][0], "sigma"),
                         JsonNumberAt(c["parameters"][1], "sigma")});
  const int ig = b.Add(grid);
  const int id = b.Add(design);
  const int is = b.Add(star);
  const int ie = same ? b.Add(PosteriorEllipse(c, names)) : -1;
  const bool image = Uniform(x) && Uniform(y);
  const double top = std::min(std::max(dmax, 1e-12), 25.0);
  // Contour lines Δχ² = 2.30 and 6.18 by gnuplot's contouring of the grid, kept in a table file.
  b.Script(fmt::format("set table 'calibration_misfit_contours.dat'\nset contour base\nunset surface\nset cntrparam linear\n"
                       "set cntrparam levels discrete 2.30, 6.18\nsplot dat index {} using 1:2:4 with lines notitle\nunset table\n"
                       "unset contour\nset surface",
                       ig));
  b.Script(fmt::format("set xlabel '{}'\nset ylabel '{}'\nset cblabel 'Δχ^2 = χ^2 − χ^2_{{min}}'\nset cbrange [0:{}]\n"
                       "set palette defined (0 '#fff7ec', 0.1 '#fdd49e', 0.3 '#fc8d59', 0.6 '#d7301f', 1 '#7f0000')\n"
                       "set key below font ',9'\nset xrange [{}:{}]\nset yrange [{}:{}]\nunset grid",
                       Gp(names[0]), Gp(names[1]), top, x.front(), x.back(), y.front(), y.back()));
  std::string plot = image ? fmt::format("dat index {} using 1:2:4 with image pixels notitle, ", ig)
                           : fmt::format("dat index {} using 1:2:4 with points pt 5 ps 1.5 lc palette notitle, ", ig);
  // The table holds both levels (column 3 the level); each line is drawn from its own level's points.
  plot += "'calibration_misfit_contours.dat' using 1:($3 < 4.24 ? $2 : NaN) with lines lw 2 lc rgb '#08306b' title 'Δχ^2 = 2.30 (68.3 %)', "
          "'calibration_misfit_contours.dat' using 1:($3 > 4.24 ? $2 : NaN) with lines lw 2 dt 2 lc rgb '#08306b' title 'Δχ^2 = 6.18 (95.4 %)', ";
  if (id >= 0) plot += fmt::format("dat index {} using 1:2 with points pt 6 ps 1.3 lw 1.5 lc rgb '#000000' title 'DEM design points', ", id);
  if (ie >= 0) plot += fmt::format("dat index {} using 1:2 with lines lw 2 lc rgb '#1b7837' title '95 % ellipse (σ, correlation)', ", ie);
  if (is >= 0) plot += fmt::format("dat index {} using 1:2 with points pt 3 ps 2.5 lw 2 lc rgb '#1b7837' title 'θ*', ", is);
  b.Script("plot " + plot.substr(0, plot.size() - 2));
  int with_chi2 = 0;
  for (const auto& row : design.rows) with_chi2 += std::isfinite(row[3]) ? 1 : 0;
  b.fig().caption = fmt::format(
      "From misfit_surface of {}{}: Δχ² of the surrogate against the lab over a {} × {} grid of ({}, {}), χ²_min = {}{}; "
      "contours at Δχ² = 2.30 and 6.18 (68.3 % and 95.4 % for two parameters; the lines are in "
      "calibration_misfit_contours.dat); colours saturate at Δχ² = {}. Open circles: the {} DEM runs ({} with a χ² of their "
      "own in runs[].chi2){}.",
      Shown(r, c.value("file", std::string())), m.contains("source") ? " (" + m.value("source", std::string()) + ")" : std::string(),
      x.size(), y.size(), names[0], names[1], FormatNumber(chi2_min, 4), image ? "" : " (non-uniform grid: cells drawn as squares)",
      FormatNumber(top, 3), design.rows.size(), with_chi2,
      same ? "; cross and ellipse: θ* and its 95 % ellipse from σ and the correlation of calibration.json" : "");
  return b.Render(dir, gp);
}

// One load-cell log per configuration with its detected steady window shaded.
Figure LoadcellTraces(const ReportData& data, const std::string& dir, const std::string& gp) {
  const int n = static_cast<int>(data.traces.size());
  const int cols = std::min(3, std::max(1, n)), rows = (n + cols - 1) / std::max(1, cols);
  Builder b("loadcell_traces", "Load-cell traces and steady windows", 1100, std::max(300, 260 * rows));
  if (n == 0) return b.Missing("no load-cell logs: lab part missing or its files/*.json do not point to readable logs");
  std::vector<int> idx;
  for (const Trace& t : data.traces) {
    Block blk{fmt::format("{} (D = {} mm, W_B = {} mm, repeat {}): time, mass (every k-th sample)", t.file,
                          FormatNumber(t.D_mm, 3), FormatNumber(t.W_B_mm, 4), t.repeat),
              {"time_s", "mass_g"}};
    for (std::size_t i = 0; i < t.time_s.size(); ++i) blk.rows.push_back({t.time_s[i], t.mass_g[i]});
    idx.push_back(b.Add(blk));
  }
  b.Script(fmt::format("set multiplot layout {},{} margins 0.07,0.98,{},0.97 spacing 0.07,0.09", rows, cols, 0.25 / rows));
  b.Script("set xlabel 'time (s)' offset 0,0.5\nset ylabel 'mass (g)' offset 1.5,0\nset key bottom right font ',9'");
  for (int k = 0; k < n; ++k) {
    const Trace& t = data.traces[k];
    if (idx[k] < 0) continue;
    b.Script(fmt::format("set object 1 rect from {},graph 0 to {},graph 1 behind fc rgb '#d6eaf8' fs solid 1.0 noborder",
                         t.window_start_s, t.window_end_s));
    b.Script(fmt::format("plot dat index {} using 1:2 with lines lc rgb '#1f4e9a' title 'W_B = {} mm: Q = {} g/s', "
                         "NaN with boxes fc rgb '#d6eaf8' fs solid title 'steady window'",
                         idx[k], FormatNumber(t.W_B_mm, 4), FormatPm(t.Q_g_per_s, t.Q_se_g_per_s)));
  }
  b.Script("unset multiplot");
  b.fig().caption = "Each panel: the first repeat of one lab configuration (the log named in files/<name>.json of hopper rate), "
                    "thinned to at most 1500 samples, and its detected steady window (window_s) shaded.";
  return b.Render(dir, gp);
}

}  // namespace hopper::report
