// Step 2 of hopper report: the figures. Each figure is a gnuplot script (report_files/<id>.gp)
// over one data file (report_files/<id>.dat) that holds exactly the plotted points: blocks
// separated by two blank lines (gnuplot's `index`), each opened by "# [index k] <what>" and a
// "# column column ..." line with units. gnuplot runs as a child process (SVG terminal,
// `dynamic` so the page scales it) and its SVG is kept as report_files/<id>.svg.
// Units: lengths in mm, Q in grains/s, velocities in m/s, mass in g, time in s.
#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "core/error.hpp"
#include "core/flow_result.hpp"
#include "core/output.hpp"
#include "core/units.hpp"
#include "fit/laws.hpp"
#include "report/figure_builder.hpp"
#include "report/report.hpp"
#include "core/numbers.hpp"

namespace hopper::report {

namespace fs = std::filesystem;
using nlohmann::json;

// ---- helpers over the report data (figure_builder.hpp) ------------------------------------------------------------

// The first converged width-law fit: width.json by name, else any.
const json* PrimaryWidthFit(const json& r) {
  if (!r.contains("fits")) return nullptr;
  const json* any = nullptr;
  for (const json& f : r["fits"]) {
    if (f.value("law", "") != "width") continue;
    if (f.value("name", "") == "width") return &f;
    if (!any) any = &f;
  }
  return any;
}

std::array<double, 3> Params(const json& fit) {
  std::array<double, 3> p{NAN, NAN, NAN};
  int i = 0;
  for (const json& q : fit["parameters"])
    if (i < 3) p[i++] = JsonNumberAt(q, "value");
  return p;
}

std::string ParamText(const json& fit, const std::string& name, const std::string& symbol) {
  for (const json& q : fit["parameters"])
    if (q.value("name", "") == name) return fmt::format("{} = {}", symbol, FormatPm(JsonNumberAt(q, "value"), JsonNumberAt(q, "sigma")));
  return "";
}

// The law's curve at 200 points over [x0, x1].
Block Curve(const json& fit, fit::Law law, double x0, double x1, double grain_mm, const std::string& what) {
  Block b{what, {law == fit::Law::kWidth ? "W_B_mm" : "D_mm", "Q_model_grains_per_s"}};
  const auto p = Params(fit);
  const double g = JsonNumberAt(fit, "g_star_m_s2");
  for (int i = 0; i <= 200; ++i) {
    const double x = x0 + (x1 - x0) * i / 200.0;
    double y = NAN;
    if (fit::EvaluateLaw(law, p, x, grain_mm, std::isfinite(g) ? g : StudyInPlaneGravity_m_s2(), &y) && std::isfinite(y))
      b.rows.push_back({x, y});
  }
  return b;
}

// Q with its 95 % interval from a campaign-like row (interval columns, else 1.96 se).
std::vector<double> QRow(const json& row, double x) {
  const double q = JsonNumberAt(row, "Q_grains_per_s"), se = JsonNumberAt(row, "Q_se_grains_per_s");
  double lo = JsonNumberAt(row, "Q_ci95_low_grains_per_s"), hi = JsonNumberAt(row, "Q_ci95_high_grains_per_s");
  if (!std::isfinite(lo) || !std::isfinite(hi)) {
    lo = q - 1.96 * se;
    hi = q + 1.96 * se;
  }
  return {x, q, lo, hi, se};
}

double GrainOf(const json& rows) {
  for (const json& r : rows)
    if (std::isfinite(JsonNumberAt(r, "d_mm"))) return JsonNumberAt(r, "d_mm");
  return 2.0;
}

std::string DList(const json& rows) {
  std::set<double> ds;
  for (const json& r : rows)
    if (std::isfinite(JsonNumberAt(r, "D_mm")) && std::isfinite(JsonNumberAt(r, "Q_grains_per_s"))) ds.insert(JsonNumberAt(r, "D_mm"));
  std::string s;
  for (double d : ds) s += std::string(s.empty() ? "" : ", ") + FormatNumber(d, 3);
  return s.empty() ? "?" : s;
}

// Rows of the calibration's confirmation sweep (a few spellings of the documented keys).
const json* CalibrationRows(const json& r) {
  if (!r.contains("calibration")) return nullptr;
  const json& c = r["calibration"];
  if (c.contains("confirmation_rows")) return &c["confirmation_rows"];
  for (const char* k : {"confirmation", "confirmation_sweep"})
    if (c.contains(k)) {
      const json& x = c[k];
      if (x.is_array()) return &x;
      for (const char* rk : {"configurations", "rows", "cases", "runs"})
        if (x.is_object() && x.contains(rk) && x[rk].is_array()) return &x[rk];
    }
  return nullptr;
}

namespace {

// ---- the figures -----------------------------------------------------------------------------

Figure QAgainstWb(const ReportData& data, const std::string& dir, const std::string& gp) {
  const json& r = data.json;
  Builder b("q_vs_wb", "Flow rate against baffle length", 900, 700);
  std::string plot, res, caption;
  double xmax = 0;
  auto track_x = [&](const Block& blk) {
    for (const auto& row : blk.rows) xmax = std::max(xmax, row[0]);
  };
  const json* wfit = PrimaryWidthFit(r);
  int ilab = -1, ires = -1;
  if (r.contains("lab")) {
    Block lab{"lab campaign: W_B, mean Q of the repeats and its 95 % interval",
              {"W_B_mm", "Q_grains_per_s", "Q_ci95_low_grains_per_s", "Q_ci95_high_grains_per_s", "Q_se_grains_per_s"}};
    for (const json& row : r["lab"]["configurations"])
      if (std::isfinite(JsonNumberAt(row, "Q_grains_per_s"))) lab.rows.push_back(QRow(row, JsonNumberAt(row, "W_B_mm")));
    track_x(lab);
    ilab = b.Add(lab);
    if (ilab >= 0)
      plot += fmt::format("dat index {} using 1:2:3:4 with yerrorbars pt 7 ps 0.8 lc rgb '#1f4e9a' title 'lab, D = {} mm (95 % interval)', ",
                          ilab, DList(r["lab"]["configurations"]));
    caption += fmt::format("Lab: {} (mean of the used repeats, 95 % t interval). ", Shown(r, r["lab"]["campaign_csv"].get<std::string>()));
  }
  if (r.contains("sim")) {
    Block s{"single simulations (hopper sim): W_B, Q, Q - ci95, Q + ci95", {"W_B_mm", "Q_grains_per_s", "Q_low", "Q_high", "Q_se"}};
    for (const json& run : r["sim"]["runs"]) {
      const FlowRate f = ReadFlowRateJson(run, run.value("dir", std::string("a simulation run")));
      if (f.steady() && std::isfinite(JsonNumberAt(run, "W_B_mm")))
        s.rows.push_back({JsonNumberAt(run, "W_B_mm"), f.q_grains_s, f.ci95_low_grains_s, f.ci95_high_grains_s, f.se_grains_s});
    }
    track_x(s);
    const int i = b.Add(s);
    if (i >= 0) {
      plot += fmt::format("dat index {} using 1:2:3:4 with yerrorbars pt 9 ps 1.2 lc rgb '#c0392b' title 'simulation run(s), D = {} mm', ",
                          i, DList(r["sim"]["runs"]));
      caption += "Simulation runs: results.json of hopper sim (95 % interval). ";
    }
  }
  if (r.contains("sweep")) {
    Block s{"simulated sweep, uncalibrated (campaign.csv of hopper sweep)",
            {"W_B_mm", "Q_grains_per_s", "Q_ci95_low_grains_per_s", "Q_ci95_high_grains_per_s", "Q_se_grains_per_s"}};
    for (const json& row : r["sweep"]["configurations"])
      if (std::isfinite(JsonNumberAt(row, "Q_grains_per_s"))) s.rows.push_back(QRow(row, JsonNumberAt(row, "W_B_mm")));
    track_x(s);
    const int i = b.Add(s);
    if (i >= 0) {
      plot += fmt::format("dat index {} using 1:2:3:4 with yerrorbars pt 5 ps 0.8 lc rgb '#e67e22' title 'simulation, uncalibrated (sweep), D = {} mm', ",
                          i, DList(r["sweep"]["configurations"]));
      caption += fmt::format("Uncalibrated simulation: {}/campaign.csv. ", Shown(r, r["sweep"]["dir"].get<std::string>()));
    }
  }
  if (const json* rows = CalibrationRows(r)) {
    Block s{"simulation at the calibrated parameters (confirmation sweep of hopper calibrate)",
            {"W_B_mm", "Q_grains_per_s", "Q_low", "Q_high", "Q_se_grains_per_s"}};
    for (const json& row : *rows)
      if (std::isfinite(JsonNumberAt(row, "Q_grains_per_s")) && std::isfinite(JsonNumberAt(row, "W_B_mm"))) s.rows.push_back(QRow(row, JsonNumberAt(row, "W_B_mm")));
    track_x(s);
    const int i = b.Add(s);
    if (i >= 0) {
      plot += fmt::format("dat index {} using 1:2:3:4 with yerrorbars pt 13 ps 1.0 lc rgb '#27ae60' title 'simulation, calibrated', ", i);
      caption += "Calibrated simulation: confirmation sweep of calibration.json. ";
    }
    // The lab values that calibration was fitted to (its own target, which need not be the lab
    // campaign of this report): drawn beside the calibrated points so the two are compared.
    Block t{"the calibration's target (lab values of calibration.json, 95 % interval)",
            {"W_B_mm", "Q_grains_per_s", "Q_low", "Q_high", "Q_se_grains_per_s"}};
    for (const json& row : *rows) {
      const double q = JsonNumberAt(row, "Q_lab_grains_per_s"), se = JsonNumberAt(row, "Q_lab_se_grains_per_s"), x = JsonNumberAt(row, "W_B_mm");
      if (std::isfinite(q) && std::isfinite(se) && std::isfinite(x)) t.rows.push_back({x, q, q - 1.96 * se, q + 1.96 * se, se});
    }
    track_x(t);
    const int k = b.Add(t);
    if (k >= 0) {
      plot += fmt::format("dat index {} using 1:2:3:4 with yerrorbars pt 12 ps 1.0 lc rgb '#27ae60' title 'calibration target (its lab data)', ", k);
      caption += "Calibration target: the lab values calibration.json was fitted to";
      const json& c = r["calibration"];
      if (c.contains("lab") && c["lab"].contains("source") && c["lab"]["source"].is_string())
        caption += fmt::format(" ({})", c["lab"]["source"].get<std::string>());
      caption += "; it need not be the lab campaign above. ";
    }
  }
  if (b.empty()) return b.Missing("no flow rates: lab campaign, simulations and sweep are all missing");
  if (!r.contains("sweep")) caption += "Uncalibrated sweep: missing (no hopper sweep output). ";
  if (!CalibrationRows(r)) caption += "Calibrated simulation: missing (no confirmation sweep of hopper calibrate). ";
  xmax = std::max(1.0, xmax * 1.05);
  int colour = 0;
  const char* colours[] = {"#1f4e9a", "#5d8fd8", "#8e44ad", "#16a085"};
  if (r.contains("fits"))
    for (const json& f : r["fits"]) {
      if (f.value("law", "") != "width") continue;
      const double d = r.contains("lab") ? GrainOf(r["lab"]["configurations"]) : 2.0;
      const int i = b.Add(Curve(f, fit::Law::kWidth, 0, xmax, d, "width law of " + f.value("file", std::string())));
      if (i >= 0)
        plot += fmt::format("dat index {} using 1:2 with lines lw 1.5 dt {} lc rgb '{}' title 'width law ({}): {}, {}', ", i,
                            1 + colour % 3, colours[colour % 4], Gp(f.value("name", std::string())),
                            ParamText(f, "beta1", "β_1"), ParamText(f, "beta2", "β_2"));
      ++colour;
    }
  if (r["derived_fits"].contains("sweep_width")) {
    const json& f = r["derived_fits"]["sweep_width"];
    const int i = b.Add(Curve(f, fit::Law::kWidth, 0, xmax, GrainOf(r["sweep"]["configurations"]), "width law of the sweep"));
    if (i >= 0)
      plot += fmt::format("dat index {} using 1:2 with lines lw 1.5 lc rgb '#e67e22' title 'width law (sweep): {}, {}', ", i,
                          ParamText(f, "beta1", "β_1"), ParamText(f, "beta2", "β_2"));
  }
  if (wfit && ilab >= 0) {
    Block rb{"lab residuals against the width law " + wfit->value("name", std::string()) + ": Q - model and the 95 % interval",
             {"W_B_mm", "residual_grains_per_s", "residual_low", "residual_high"}};
    const auto p = Params(*wfit);
    for (const json& row : r["lab"]["configurations"]) {
      double m = NAN;
      const auto q = QRow(row, JsonNumberAt(row, "W_B_mm"));
      if (std::isfinite(q[1]) && fit::EvaluateLaw(fit::Law::kWidth, p, q[0], JsonNumberAt(row, "d_mm"), 0, &m))
        rb.rows.push_back({q[0], q[1] - m, q[2] - m, q[3] - m});
    }
    ires = b.Add(rb);
    caption += fmt::format("Curves: the width law Q = Q0 (1 + β1 exp(−W_B/(β2 d))) of each fit file; residuals against {}. ",
                           Shown(r, wfit->value("file", std::string())));
  }
  plot.resize(plot.size() - 2);
  b.Script(fmt::format("set xrange [0:{}]", xmax));
  if (ires >= 0) {
    b.Script("set multiplot\nset lmargin at screen 0.11\nset rmargin at screen 0.97");
    b.Script("set tmargin at screen 0.97\nset bmargin at screen 0.37\nset format x ''\nset ylabel 'Q (grains/s)'\nset key top right");
    // Headroom above the data for the legend (up to ten entries), so it never hides a point.
    b.Script("set offsets 0, 0, graph 0.8, graph 0.04");
    b.Script("plot " + plot);
    b.Script("set tmargin at screen 0.32\nset bmargin at screen 0.09\nset format x '%g'\nset xlabel 'W_B (mm)'");
    b.Script("set ylabel 'Q − law (grains/s)'\nunset key\nset ytics autofreq\nset autoscale y\nset offsets 0, 0, graph 0.2, graph 0.2");
    b.Script(fmt::format("plot dat index {} using 1:2:3:4 with yerrorbars pt 7 ps 0.8 lc rgb '#1f4e9a', 0 with lines lc rgb '#888888'", ires));
    b.Script("unset multiplot");
  } else {
    b.Script("set xlabel 'W_B (mm)'\nset ylabel 'Q (grains/s)'\nset key top right");
    b.Script("set offsets 0, 0, graph 0.8, graph 0.04");  // headroom for the legend above the data
    b.Script("plot " + plot);
  }
  b.fig().caption = caption + (ires >= 0 ? "Lower panel: lab residuals against the first width-law fit, with the 95 % intervals." : "");
  return b.Render(dir, gp);
}

Figure Collapse(const ReportData& data, const std::string& dir, const std::string& gp) {
  const json& r = data.json;
  Builder b("collapse", "Collapse Q/Q0 against W_B/d", 900, 560);
  std::string plot, caption;
  double xmax = 1;
  auto add = [&](const json& rows, const json& fit, const std::string& who, const char* colour, int pt) {
    const auto p = Params(fit);
    const double q0 = p[0];
    Block pts{who + ": W_B/d, Q/Q0 and its 95 % interval (Q0 of the fit)", {"W_B_over_d", "Q_over_Q0", "low", "high"}};
    for (const json& row : rows) {
      const auto q = QRow(row, JsonNumberAt(row, "W_B_mm"));
      const double d = JsonNumberAt(row, "d_mm");
      if (std::isfinite(q[1]) && d > 0) pts.rows.push_back({q[0] / d, q[1] / q0, q[2] / q0, q[3] / q0});
    }
    for (const auto& row : pts.rows) xmax = std::max(xmax, row[0] * 1.05);
    const int i = b.Add(pts);
    if (i < 0) return;
    Block c{who + ": 1 + beta1 exp(-x/beta2)", {"W_B_over_d", "Q_over_Q0_model"}};
    for (int k = 0; k <= 200; ++k) {
      const double x = xmax * k / 200.0;
      c.rows.push_back({x, 1 + p[1] * std::exp(-x / p[2])});
    }
    const int j = b.Add(c);
    plot += fmt::format("dat index {} using 1:2:3:4 with yerrorbars pt {} ps 0.8 lc rgb '{}' title '{} (95 % interval)', ", i, pt, colour, who);
    plot += fmt::format("dat index {} using 1:2 with lines lw 1.5 lc rgb '{}' title '{} width law: {}, {}', ", j, colour, who,
                        ParamText(fit, "beta1", "β_1"), ParamText(fit, "beta2", "β_2"));
    caption += fmt::format("{}: Q0 = {} grains/s from {}. ", who, FormatPm(p[0], JsonNumberAt(fit["parameters"][0], "sigma")),
                           Shown(r, fit.value("file", std::string())));
  };
  const json* wfit = PrimaryWidthFit(r);
  if (r.contains("lab") && wfit) add(r["lab"]["configurations"], *wfit, "lab", "#1f4e9a", 7);
  if (r.contains("sweep") && r["derived_fits"].contains("sweep_width"))
    add(r["sweep"]["configurations"], r["derived_fits"]["sweep_width"], "simulation (sweep)", "#e67e22", 5);
  if (b.empty())
    return b.Missing("needs a width-law fit of the lab campaign (fit part) or a simulated W_B sweep with enough baffle lengths");
  if (!r["derived_fits"].contains("sweep_width"))
    caption += r.contains("sweep") ? "Simulation: the sweep has too few baffle lengths at one D for a width-law fit. "
                                   : "Simulation: missing (a W_B sweep of hopper sweep gives its Q0, β1, β2). ";
  plot.resize(plot.size() - 2);
  // The curves were sampled up to the final xmax only for the later part; the range follows the points.
  b.Script(fmt::format("set xrange [0:{}]\nset xlabel 'W_B / d'\nset ylabel 'Q / Q_0'\nset key top right", xmax));
  b.Script("plot " + plot);
  b.fig().caption = caption + "Curves: 1 + β1 exp(−(W_B/d)/β2) with each fit's β1, β2.";
  return b.Render(dir, gp);
}

Figure QAgainstD(const ReportData& data, const std::string& dir, const std::string& gp) {
  const json& r = data.json;
  Builder b("q_vs_d", "Flow rate against outlet size", 900, 560);
  std::string plot, caption;
  double xmax = 0;
  auto points = [&](const json& rows, const std::string& who, double wb, const char* colour, int pt) {
    Block p{who + ": D, Q, 95 % interval (rows at W_B = " + FormatNumber(wb, 4) + " mm)",
            {"D_mm", "Q_grains_per_s", "Q_ci95_low_grains_per_s", "Q_ci95_high_grains_per_s", "Q_se_grains_per_s"}};
    for (const json& row : rows)
      if (JsonNumberAt(row, "W_B_mm") == wb && std::isfinite(JsonNumberAt(row, "Q_grains_per_s"))) p.rows.push_back(QRow(row, JsonNumberAt(row, "D_mm")));
    for (const auto& x : p.rows) xmax = std::max(xmax, x[0] * 1.05);
    const int i = b.Add(p);
    if (i >= 0) plot += fmt::format("dat index {} using 1:2:3:4 with yerrorbars pt {} lc rgb '{}' title '{}', ", i, pt, colour, who);
  };
  const json& d = r["derived_fits"];
  // The two sources of a D sweep: report part, its Beverloo and Janda fits, legend name, colour, point type.
  struct Src { const char* part; const char* bev; const char* jan; const char* who; const char* colour; int pt; };
  const Src sources[] = {Src{"lab", "lab_beverloo", "lab_janda", "lab", "#1f4e9a", 7},
                         Src{"sweep", "sweep_beverloo", "sweep_janda", "simulation (sweep)", "#e67e22", 5}};
  for (const Src& s : sources) {
    if (!r.contains(s.part) || !(d.contains(s.bev) || d.contains(s.jan))) continue;
    const json& fit = d.contains(s.bev) ? d[s.bev] : d[s.jan];
    points(r[s.part]["configurations"], s.who, JsonNumberAt(fit, "W_B_mm"), s.colour, s.pt);
    caption += fmt::format("{}: {}/campaign.csv. ", s.who, s.part);
  }
  if (b.empty()) return b.Missing("no D sweep: neither the lab campaign nor a simulated sweep has several outlet sizes D at one W_B");
  int dash = 1;
  for (const Src& s : sources) {
    for (auto [key, law, name] : {std::tuple{s.bev, fit::Law::kBeverloo, "Beverloo"}, std::tuple{s.jan, fit::Law::kJanda, "Janda"}}) {
      if (!d.contains(key)) continue;
      const json& f = d[key];
      const double grain = r.contains(s.part) ? GrainOf(r[s.part]["configurations"]) : 2.0;
      const int i = b.Add(Curve(f, law, 0.5 * xmax / 1.05 > 0 ? grain * 1.5 : 0, xmax, grain, std::string(name) + " law, " + s.who));
      if (i >= 0)
        plot += fmt::format("dat index {} using 1:2 with lines lw 1.5 dt {} lc rgb '{}' title '{} ({}), χ^2/dof = {}', ", i,
                            dash, s.colour, name, s.who, FormatNumber(JsonNumberAt(f, "chi2_per_dof"), 3));
      ++dash;
    }
  }
  plot.resize(plot.size() - 2);
  b.Script(fmt::format("set xrange [0:{}]\nset xlabel 'D (mm)'\nset ylabel 'Q (grains/s)'\nset key top left", xmax));
  b.Script("plot " + plot);
  b.fig().caption = caption + "Curves: Beverloo and Janda laws fitted by hopper report (fit/, Ceres) to those rows.";
  return b.Render(dir, gp);
}

}  // namespace

// Defined in report_figures_more.cpp (profiles, fields, transition height, calibration, traces).
Figure OutletProfiles(const ReportData& data, const std::string& dir, const std::string& gp);
Figure FieldMaps(const ReportData& data, const std::string& dir, const std::string& gp);
Figure TransitionHeight(const ReportData& data, const std::string& dir, const std::string& gp);
Figure CalibrationDiagnostics(const ReportData& data, const std::string& dir, const std::string& gp);
Figure CalibrationMisfit(const ReportData& data, const std::string& dir, const std::string& gp);
Figure LoadcellTraces(const ReportData& data, const std::string& dir, const std::string& gp);

std::vector<Figure> MakeFigures(ReportData* data, const std::string& dir, const std::string& gnuplot, bool force) {
  (void)force;  // report_files/ belongs to the report: checked by the caller before any work
  fs::create_directories(dir);
  std::vector<Figure> figs;
  using Maker = Figure (*)(const ReportData&, const std::string&, const std::string&);
  for (Maker m : std::initializer_list<Maker>{QAgainstWb, Collapse, QAgainstD, OutletProfiles, FieldMaps,
                                             TransitionHeight, CalibrationDiagnostics, CalibrationMisfit, LoadcellTraces})
    figs.push_back(m(*data, dir, gnuplot));
  json list = json::array();
  const std::string base = fs::path(dir).filename().string();
  for (const Figure& f : figs) {
    json j;
    j["id"] = f.id;
    j["title"] = f.title;
    j["status"] = f.made ? "made" : "missing";
    if (f.made) {
      j["caption"] = f.caption;
      j["svg"] = base + "/" + f.id + ".svg";
      j["data"] = base + "/" + f.id + ".dat";
      j["gnuplot_script"] = base + "/" + f.id + ".gp";
    } else {
      j["reason"] = f.missing;
    }
    list.push_back(j);
  }
  data->json["figures"] = list;
  return figs;
}

}  // namespace hopper::report
