// hopper fit beverloo|janda|width|velocity|height --data TABLE.csv: fits a flow law of docs/fitting.md
// to a table of measurements (the campaign table of `hopper rate`, a simulated sweep, or any CSV
// whose columns are chosen with --x/--y/--sigma) and reports parameters ± σ, correlations,
// χ²/dof, R², AIC, residuals and identifiability; a readable table on stdout, JSON with --out.
//
// Units are the lab's: D and W_B in mm, d in mm, g* in m/s², Q in grains/s. The method, the
// uncertainty model and the identifiability rule are in docs/fitting.md and fit/fit_report.hpp.
// Exit status: 0 converged, 2 bad input (file, line, column and value named; negative y, magnitudes
// beyond 1e100), 3 the fit did not converge or did not move from its start (NO_PROGRESS; the JSON
// is still written, with "converged": false and the termination status). Rows without a value in
// any used column (empty, nan, NA) are skipped alike for x, y, sigma and d, and listed.
#include <fmt/format.h>

#include <cmath>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "commands.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "core/output.hpp"
#include "command_provenance.hpp"
#include "core/provenance.hpp"
#include "core/units.hpp"
#include "core/csv_read.hpp"
#include "fit/fit_law.hpp"
#include "fit/gsl_fit.hpp"

namespace hopper::apps {

namespace {

struct FitCommandOptions {
  std::string law_text;
  std::string data_path;
  std::string x_column, y_column, sigma_column, d_column = "d_mm";
  std::string sigma_model = "measured";
  std::string sd_column = "Q_sd_grains_per_s", n_column = "n_used";
  std::optional<double> d_mm;
  double g_star_m_s2 = StudyInPlaneGravity_m_s2();
  bool free_exponent = false;
  double exponent = 1.5;
  std::string y0_mode = "fit";
  double wide_min_mm = 20.0;
  std::string loss = "none";
  double loss_scale = 1.345;
  std::vector<std::string> starts;
  int max_iterations = 200;
  double max_relative_sigma = 1.0;
  std::string y_unit;
  bool cross_check = false;
  std::string out;
  bool force = false;
};

// Magnitudes that no hopper measurement has (x in mm, y e.g. in grains/s): warned, not refused.
constexpr double kImplausibleX_mm = 1e5;
constexpr double kImplausibleY = 1e12;

std::string Num(double v, int precision = 6) { return std::isfinite(v) ? fmt::format("{:.{}g}", v, precision) : "-"; }

// Builds the fit options from the command line, checking every choice.
fit::FitOptions MakeFitOptions(const FitCommandOptions& c) {
  fit::FitOptions o;
  if (!fit::ParseLaw(c.law_text, &o.law))
    throw InputError(fmt::format("hopper fit: law \"{}\" is not one of {}", c.law_text, fit::LawSpellings()));
  o.g_star_m_s2 = c.g_star_m_s2;
  o.free_exponent = c.free_exponent;
  o.exponent = c.exponent;
  if (!fit::ParseY0Mode(c.y0_mode, &o.y0_mode))
    throw InputError(fmt::format("--q0 = \"{}\" is not one of fit|wide-mean", c.y0_mode));
  o.wide_min_mm = c.wide_min_mm;
  if (!fit::ParseLoss(c.loss, &o.loss))
    throw InputError(fmt::format("--loss = \"{}\" is not one of none|huber|cauchy", c.loss));
  o.loss_scale = c.loss_scale;
  o.max_iterations = c.max_iterations;
  o.max_relative_sigma = c.max_relative_sigma;
  o.y_unit = c.y_unit;
  const fit::LawInfo& info = fit::GetLawInfo(o.law);
  for (const std::string& s : c.starts) {
    const auto eq = s.find('=');
    bool ok = eq != std::string::npos;
    int index = -1;
    for (int j = 0; ok && j < 3; ++j)
      if (s.substr(0, eq) == info.parameter_names[j]) index = j;
    double value = 0;
    if (ok && index >= 0) {
      char* end = nullptr;
      const std::string v = s.substr(eq + 1);
      value = std::strtod(v.c_str(), &end);
      ok = !v.empty() && end == v.c_str() + v.size() && std::isfinite(value);
    }
    if (!ok || index < 0)
      throw InputError(fmt::format("--start \"{}\": expected NAME=VALUE with NAME one of {}|{}|{}", s,
                                   info.parameter_names[0], info.parameter_names[1], info.parameter_names[2]));
    o.start[index] = value;
  }
  std::string why;
  if (!o.Validate(&why)) throw InputError("hopper fit: " + why);
  return o;
}

struct LoadedData {
  fit::FitData data;
  std::string x_column, y_column, sigma_column, d_source;
  std::vector<int> skipped_lines;
  std::vector<std::string> skipped_columns;  // for each skipped line: the columns without a value
  bool warned_magnitude = false;
  double pooled_relative_sd = 0.0;  // --sigma-model pooled
  int pooled_dof = 0;
};

LoadedData LoadData(const FitCommandOptions& c, const fit::FitOptions& o) {
  const fit::LawInfo& info = fit::GetLawInfo(o.law);
  const CsvInput table = ReadCsvInput(c.data_path);
  LoadedData loaded;
  loaded.x_column = c.x_column.empty() ? info.default_x_column : c.x_column;
  loaded.y_column = c.y_column.empty() ? info.default_y_column : c.y_column;
  const int x_col = table.Column(loaded.x_column);
  const int y_col = table.Column(loaded.y_column);
  int sigma_col = -1;
  if (c.sigma_model != "measured" && c.sigma_model != "pooled")
    throw InputError(fmt::format("--sigma-model = \"{}\" is not one of measured|pooled", c.sigma_model));
  const bool pooled = c.sigma_model == "pooled";
  if (pooled && !c.sigma_column.empty())
    throw InputError(fmt::format("--sigma {} and --sigma-model pooled exclude each other (pooled takes --sd-column "
                                 "and --n-column)",
                                 c.sigma_column));
  const int sd_col = pooled ? table.Column(c.sd_column) : -1;
  const int n_col = pooled ? table.Column(c.n_column) : -1;
  std::vector<double> sd, n_used;
  if (pooled) {
    loaded.sigma_column = fmt::format("pooled relative scatter of {} over {}", c.sd_column, c.n_column);
  } else if (c.sigma_column == "none") {
    loaded.sigma_column = "none";
  } else if (!c.sigma_column.empty()) {
    sigma_col = table.Column(c.sigma_column);
    loaded.sigma_column = c.sigma_column;
  } else if (table.HasColumn(info.default_sigma_column)) {
    sigma_col = table.Column(info.default_sigma_column);
    loaded.sigma_column = info.default_sigma_column;
  } else {
    loaded.sigma_column = "none";
    LogWarning("{}: no column \"{}\"; fitting without weights (sigma from the residual scatter); pass --sigma COLUMN "
               "to weight",
               c.data_path, info.default_sigma_column);
  }
  int d_col = -1;
  if (c.d_mm) {
    loaded.d_source = fmt::format("--d-mm {:g}", *c.d_mm);
    loaded.data.grain_mm = {*c.d_mm};
  } else if (table.HasColumn(c.d_column)) {
    d_col = table.Column(c.d_column);
    loaded.d_source = fmt::format("column {}", c.d_column);
  } else {
    loaded.d_source = "default 2 mm (no d_mm column)";
    loaded.data.grain_mm = {2.0};
  }
  const int flags_col = table.HasColumn("flags") ? table.Column("flags") : -1;
  // A row with no value (empty, nan, NA) in any column the fit uses is skipped, the same for x, y,
  // sigma and d (e.g. a configuration whose repeats all clogged), with a warning naming the line
  // and the columns; a cell that is not a number is an error.
  const std::vector<std::pair<int, std::string>> used_columns = {
      {x_col, loaded.x_column}, {y_col, loaded.y_column}, {sigma_col, c.sigma_column.empty() ? std::string(info.default_sigma_column) : c.sigma_column},
      {sd_col, c.sd_column}, {n_col, c.n_column}, {d_col, c.d_column}};
  for (int r = 0; r < static_cast<int>(table.rows.size()); ++r) {
    std::string missing;
    for (const auto& [col, name] : used_columns)
      if (col >= 0 && table.IsEmpty(r, col)) missing += (missing.empty() ? "" : ", ") + name;
    if (!missing.empty()) {
      loaded.skipped_lines.push_back(table.lines[r]);
      loaded.skipped_columns.push_back(missing);
      LogWarning("{}:{}: no value in column(s) {}{}{}; row skipped", c.data_path, table.lines[r], missing,
                 flags_col >= 0 && !table.IsEmpty(r, flags_col) ? " (flags: " : "",
                 flags_col >= 0 && !table.IsEmpty(r, flags_col) ? table.rows[r][flags_col] + ")" : "");
      continue;
    }
    loaded.data.x.push_back(table.Number(r, x_col));
    loaded.data.y.push_back(table.Number(r, y_col));
    if (sigma_col >= 0) loaded.data.sigma.push_back(table.Number(r, sigma_col));
    if (pooled) {
      sd.push_back(table.Number(r, sd_col));
      n_used.push_back(table.Number(r, n_col));
    }
    if (d_col >= 0) loaded.data.grain_mm.push_back(table.Number(r, d_col));
    loaded.data.line.push_back(table.lines[r]);
    const double x = loaded.data.x.back(), y = loaded.data.y.back();
    if (!loaded.warned_magnitude && (std::abs(x) > kImplausibleX_mm || std::abs(y) > kImplausibleY)) {
      LogWarning("{}:{}: {} = {:.6g}, {} = {:.6g}: implausible magnitudes for a hopper (x in mm, y e.g. in "
                 "grains/s); check the units",
                 c.data_path, table.lines[r], loaded.x_column, x, loaded.y_column, y);
      loaded.warned_magnitude = true;
    }
  }
  loaded.data.x_name = loaded.x_column;
  loaded.data.y_name = loaded.y_column;
  if (d_col >= 0 && loaded.data.grain_mm.empty()) loaded.data.grain_mm = {2.0};
  if (pooled)
    loaded.data.sigma = fit::PooledRelativeSigma(loaded.data.y, sd, n_used, c.data_path, &loaded.pooled_relative_sd,
                                                 &loaded.pooled_dof);
  fit::CheckFitData(loaded.data, o, c.data_path);
  return loaded;
}

std::string OptionsText(const FitCommandOptions& c, const fit::FitOptions& o, const LoadedData& d) {
  std::string s;
  s += fmt::format("law = \"{}\"\ndata = \"{}\"\nx_column = \"{}\"\ny_column = \"{}\"\nsigma_column = \"{}\"\n",
                   c.law_text, c.data_path, d.x_column, d.y_column, d.sigma_column);
  s += fmt::format("d = \"{}\"\ng_star_m_s2 = {}\nfree_exponent = {}\nexponent = {}\nq0 = \"{}\"\nwide_min_mm = {}\n",
                   d.d_source, o.g_star_m_s2, o.free_exponent, o.exponent, c.y0_mode, o.wide_min_mm);
  s += fmt::format("sigma_model = \"{}\"\n", c.sigma_model);
  s += fmt::format("loss = \"{}\"\nloss_scale = {}\nmax_iterations = {}\nmax_relative_sigma = {}\n", c.loss,
                   o.loss_scale, o.max_iterations, o.max_relative_sigma);
  for (const auto& st : c.starts) s += fmt::format("start = \"{}\"\n", st);
  return s;
}

std::string ReadableTable(const fit::FitReport& r, const FitCommandOptions& c, const LoadedData& d,
                          const std::optional<fit::GslFitResult>& gsl, double gsl_difference) {
  std::string s;
  const fit::LawInfo& info = fit::GetLawInfo(r.law);
  s += fmt::format("hopper fit {}: {}\n", fit::ToString(r.law), r.equation);
  s += fmt::format("data: {} ({} points; x = {}, y = {} [{}], sigma = {}, d from {}; g* = {:.4f} m/s^2)\n",
                   c.data_path, r.n_points, d.x_column, d.y_column, r.y_unit, d.sigma_column, d.d_source,
                   c.g_star_m_s2);
  if (c.sigma_model == "pooled")
    s += fmt::format("sigma model: pooled relative repeat scatter {:.4g} % ({} degrees of freedom), sigma_i = s Q_i / "
                     "sqrt(n_used_i)\n",
                     100 * d.pooled_relative_sd, d.pooled_dof);
  if (!d.skipped_lines.empty()) {
    s += fmt::format("skipped rows without a value: {} row(s):", d.skipped_lines.size());
    for (std::size_t k = 0; k < d.skipped_lines.size(); ++k)
      s += fmt::format("{} line {} ({})", k ? "," : "", d.skipped_lines[k], d.skipped_columns[k]);
    s += "\n";
  }
  s += fmt::format("status: {} ({}) after {} iterations; loss {}\n", r.converged ? "converged" : "NOT CONVERGED",
                   r.termination, r.iterations, r.loss);
  s += fmt::format("{:<8} {:>13} {:>12} {:>12} {:>27}  {:<12} {}\n", "param", "value", "sigma", "sigma_scaled",
                   "95% interval", "identifiable", "unit");
  for (const auto& p : r.parameters) {
    s += fmt::format("{:<8} {:>13} {:>12} {:>12} {:>27}  {:<12} {}{}\n", p.name, Num(p.value, 7), Num(p.sigma, 4),
                     Num(p.sigma_scaled, 4), fmt::format("[{}, {}]", Num(p.ci95_low, 6), Num(p.ci95_high, 6)),
                     p.fixed ? "fixed" : (p.identifiable ? "yes" : "NO"), p.unit,
                     p.note.empty() ? "" : "  (" + p.note + ")");
  }
  s += fmt::format("sigma: {}\n", r.weighted ? "from the " + r.sigma_source + "; sigma_scaled = sigma*sqrt(chi2/dof)"
                                             : std::string("from the residual scatter (no measured errors)"));
  if (r.errors_underestimated)
    s += fmt::format("WARNING: chi2/dof = {} (p = {}): the measured errors look underestimated; quote sigma_scaled\n",
                     Num(r.chi2_per_dof, 4), Num(r.chi2_p_value, 3));
  if (r.covariance_ok) {
    s += "correlation:\n        ";
    for (const auto& n : r.free_names) s += fmt::format("{:>9}", n);
    s += "\n";
    for (int a = 0; a < r.correlation.rows(); ++a) {
      s += fmt::format("{:<8}", r.free_names[a]);
      for (int b = 0; b < r.correlation.cols(); ++b) s += fmt::format("{:>9.4f}", r.correlation(a, b));
      s += "\n";
    }
  } else {
    s += "correlation: not computable (rank-deficient Jacobian)\n";
  }
  s += fmt::format("chi2 = {}, dof = {}, chi2/dof = {}, p = {}; R^2 = {}; AIC = {}, AICc = {}\n", Num(r.chi2, 6),
                   r.dof, Num(r.chi2_per_dof, 4), Num(r.chi2_p_value, 3), Num(r.r2, 6), Num(r.aic, 6),
                   Num(r.aicc, 6));
  if (gsl)
    s += fmt::format("GSL cross-check: {} ({}), max relative parameter difference {:.2e}\n",
                     gsl->converged ? "converged" : "not converged", gsl->message, gsl_difference);
  s += fmt::format("residuals:\n{:>6} {:>10} {:>12} {:>10} {:>12} {:>11} {:>9}\n", "line", info.x_name, "y", "sigma",
                   "model", "y-model", "z");
  for (const auto& p : r.residuals)
    s += fmt::format("{:>6} {:>10} {:>12} {:>10} {:>12} {:>11} {:>9}\n", p.line, Num(p.x), Num(p.y, 7),
                     Num(p.sigma, 4), Num(p.model, 7), Num(p.residual, 4), Num(p.normalized, 3));
  return s;
}

void RunFit(const FitCommandOptions& c, AppContext& context) {
  if (!c.out.empty()) CheckOutputWritable(c.out, c.force);
  const fit::FitOptions o = MakeFitOptions(c);
  const LoadedData loaded = LoadData(c, o);
  fit::FitReport report = fit::FitLaw(loaded.data, o);
  if (c.sigma_model == "pooled") report.sigma_source = "pooled relative repeat scatter";

  std::optional<fit::GslFitResult> gsl;
  double gsl_difference = 0.0;
  if (c.cross_check) {
    std::optional<double> y0;
    if (report.y0_mode == "wide_mean") y0 = report.parameters[0].value;
    gsl = fit::FitLawWithGsl(loaded.data, o, fit::StartingValues(loaded.data, o, y0));
    for (int j = 0; j < 3; ++j) {
      const double v = report.parameters[j].value;
      gsl_difference = std::max(gsl_difference, std::abs(gsl->parameters[j] - v) / std::max(std::abs(v), 1e-300));
    }
  }

  std::fputs(ReadableTable(report, c, loaded, gsl, gsl_difference).c_str(), stdout);
  std::fflush(stdout);

  if (!c.out.empty()) {
    nlohmann::json j = fit::ToJson(report);
    j["data"] = {{"path", c.data_path},
                 {"x_column", loaded.x_column},
                 {"y_column", loaded.y_column},
                 {"sigma_column", loaded.sigma_column},
                 {"d_source", loaded.d_source},
                 {"skipped_lines", loaded.skipped_lines},
                 {"skipped_columns", loaded.skipped_columns},
                 {"sigma_model", c.sigma_model}};
    if (c.sigma_model == "pooled") {
      j["data"]["pooled_relative_sd"] = loaded.pooled_relative_sd;
      j["data"]["pooled_dof"] = loaded.pooled_dof;
    }
    j["g_star_m_s2"] = o.g_star_m_s2;
    if (gsl) {
      j["gsl_cross_check"] = {{"converged", gsl->converged},
                              {"message", gsl->message},
                              {"parameters", gsl->parameters},
                              {"sigma", gsl->sigma},
                              {"max_relative_difference", gsl_difference}};
    }
    const Provenance p = CommandProvenance(c.data_path, OptionsText(c, o, loaded));
    j["provenance"] = ToJson(p);
    WriteJsonAtomic(c.out, j, c.force);
  }
  if (!report.converged)
    throw NumericalError(fmt::format("fit {} did not converge: {}: {}{}", fit::ToString(report.law),
                                     report.termination, report.message,
                                     c.out.empty() ? "" : " (report written to " + c.out + ")"));
  (void)context;
}

}  // namespace

void RegisterFit(CLI::App& app, AppContext& context) {
  auto c = std::make_shared<FitCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "fit",
      "fit a flow law to a table: beverloo Q = C sqrt(g*) (D - k d)^(3/2); janda Q = C' sqrt(g*) (1 - alpha1 "
      "exp(-R/alpha2)) R^(3/2); width Q = Q0 (1 + beta1 exp(-W_B/(beta2 d))); velocity, height: same form for v_c "
      "and H_Tr. Units: D, W_B, d in mm; g* in m/s^2; Q in grains/s.");
  cmd->add_option("law", c->law_text, std::string("the law: ") + fit::LawSpellings())->required();
  cmd->add_option("--data", c->data_path, "CSV table ('#' comments, header; e.g. the campaign.csv of hopper rate)")
      ->required();
  cmd->add_option("--x", c->x_column, "column of x (default D_mm for beverloo/janda, W_B_mm for the others)");
  cmd->add_option("--y", c->y_column,
                  "column of y (default Q_grains_per_s; velocity: v_c_mm_per_s; height: H_Tr_mm)");
  cmd->add_option("--sigma", c->sigma_column,
                  "column of the standard error of y, or 'none' (default Q_se_grains_per_s if present)");
  cmd->add_option("--sigma-model", c->sigma_model,
                  "measured: the --sigma column as is; pooled: sigma_i = s y_i / sqrt(n_i), s the relative repeat "
                  "scatter pooled over all rows from --sd-column and --n-column")
      ->capture_default_str();
  cmd->add_option("--sd-column", c->sd_column, "column of the repeat standard deviation (pooled)")
      ->capture_default_str();
  cmd->add_option("--n-column", c->n_column, "column of the number of repeats used (pooled)")->capture_default_str();
  cmd->add_option("--d-column", c->d_column, "column of the grain diameter in mm")->capture_default_str();
  cmd->add_option("--d-mm", c->d_mm, "grain diameter in mm for every row (overrides the column; default 2 mm)");
  cmd->add_option("--g-star-m-s2", c->g_star_m_s2, "in-plane gravity g* in m/s^2 (9.8 sin 15 deg)")
      ->capture_default_str();
  cmd->add_flag("--free-exponent", c->free_exponent, "beverloo: fit the exponent n instead of holding it");
  cmd->add_option("--exponent", c->exponent, "beverloo: the exponent n when held constant")->capture_default_str();
  cmd->add_option("--q0,--y0", c->y0_mode,
                  "width/velocity/height: 'fit' the plateau Q0, or fix it to the 'wide-mean' of the wide hoppers")
      ->capture_default_str();
  cmd->add_option("--wide-min-mm", c->wide_min_mm, "wide hoppers for --q0 wide-mean: W_B >= this (mm)")
      ->capture_default_str();
  cmd->add_option("--loss", c->loss, "robust loss: none|huber|cauchy")->capture_default_str();
  cmd->add_option("--loss-scale", c->loss_scale, "scale of the robust loss in units of sigma")->capture_default_str();
  cmd->add_option("--start", c->starts, "starting value NAME=VALUE (repeatable; default automatic)");
  cmd->add_option("--max-iterations", c->max_iterations, "Ceres iteration limit")->capture_default_str();
  cmd->add_option("--max-relative-sigma", c->max_relative_sigma,
                  "a parameter with sigma/|value| above this is flagged unidentifiable")
      ->capture_default_str();
  cmd->add_option("--y-unit", c->y_unit, "unit of y in the report (default: the law's, e.g. grains/s)");
  cmd->add_flag("--cross-check", c->cross_check, "also fit with GSL nonlinear least squares and report the difference");
  cmd->add_option("--out", c->out, "write the full report as JSON (with provenance)");
  cmd->add_flag("--force", c->force, "overwrite an existing --out file");
  cmd->callback([c, &context] { RunFit(*c, context); });
}

}  // namespace hopper::apps
