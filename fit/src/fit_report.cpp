// JSON form of a FitReport (fit/fit_report.hpp); NaN and infinities become null.
#include "fit/fit_report.hpp"

#include <cmath>

namespace hopper::fit {

namespace {
nlohmann::json Number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
}  // namespace

nlohmann::json ToJson(const FitReport& r) {
  nlohmann::json j;
  j["law"] = ToString(r.law);
  j["equation"] = r.equation;
  j["units"] = {{"x", GetLawInfo(r.law).x_name},
                {"y", r.y_unit},
                {"g_star", "m/s^2"},
                {"d", "mm"}};
  j["converged"] = r.converged;
  j["termination"] = r.termination;
  j["message"] = r.message;
  j["iterations"] = r.iterations;
  j["weighted"] = r.weighted;
  j["sigma_source"] = r.sigma_source;
  j["sigma_printed"] = r.weighted ? "sigma: from the " + r.sigma_source + "; sigma_scaled = sigma*sqrt(chi2/dof)"
                                  : std::string("sigma: scaled by the residual scatter (s^2 = SSR/dof)");
  j["loss"] = r.loss;
  j["start_source"] = r.start_source;
  j["y0_mode"] = r.y0_mode;
  if (r.y0_mode == "wide_mean") {
    j["n_wide"] = r.n_wide;
    j["wide_min_mm"] = r.wide_min_mm;
    j["y0_sigma_propagated"] = r.y0_sigma_propagated;
  }
  nlohmann::json params = nlohmann::json::array();
  for (const auto& p : r.parameters) {
    params.push_back({{"name", p.name},
                      {"unit", p.unit},
                      {"value", Number(p.value)},
                      {"sigma", Number(p.sigma)},
                      {"sigma_scaled", Number(p.sigma_scaled)},
                      {"ci95_low", Number(p.ci95_low)},
                      {"ci95_high", Number(p.ci95_high)},
                      {"fixed", p.fixed},
                      {"at_bound", p.at_bound},
                      {"identifiable", p.identifiable},
                      {"note", p.note}});
  }
  j["parameters"] = params;
  nlohmann::json corr = nlohmann::json::array();
  for (int a = 0; a < r.correlation.rows(); ++a) {
    nlohmann::json row = nlohmann::json::array();
    for (int b = 0; b < r.correlation.cols(); ++b) row.push_back(Number(r.correlation(a, b)));
    corr.push_back(row);
  }
  j["correlation"] = {{"parameters", r.free_names}, {"matrix", corr}, {"computed", r.covariance_ok},
                      {"reciprocal_condition_number", Number(r.reciprocal_condition_number)}};
  j["n_points"] = r.n_points;
  j["n_free"] = r.n_free;
  j["dof"] = r.dof;
  j["cost"] = Number(r.cost);
  j["chi2"] = Number(r.chi2);
  j["chi2_per_dof"] = Number(r.chi2_per_dof);
  j["chi2_p_value"] = Number(r.chi2_p_value);
  j["errors_underestimated"] = r.errors_underestimated;
  j["r2"] = Number(r.r2);
  j["aic"] = Number(r.aic);
  j["aicc"] = Number(r.aicc);
  nlohmann::json res = nlohmann::json::array();
  for (const auto& p : r.residuals) {
    res.push_back({{"line", p.line},
                   {"x", Number(p.x)},
                   {"y", Number(p.y)},
                   {"sigma", Number(p.sigma)},
                   {"model", Number(p.model)},
                   {"residual", Number(p.residual)},
                   {"normalized", Number(p.normalized)}});
  }
  j["residuals"] = res;
  return j;
}

}  // namespace hopper::fit
