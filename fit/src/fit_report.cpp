// JSON form of a FitReport (fit/fit_report.hpp); NaN and infinities become null.
#include "fit/fit_report.hpp"
#include "core/numbers.hpp"

#include <cmath>

namespace hopper::fit {

namespace {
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
                      {"value", JsonNumber(p.value)},
                      {"sigma", JsonNumber(p.sigma)},
                      {"sigma_scaled", JsonNumber(p.sigma_scaled)},
                      {"ci95_low", JsonNumber(p.ci95_low)},
                      {"ci95_high", JsonNumber(p.ci95_high)},
                      {"fixed", p.fixed},
                      {"at_bound", p.at_bound},
                      {"identifiable", p.identifiable},
                      {"note", p.note}});
  }
  j["parameters"] = params;
  nlohmann::json corr = nlohmann::json::array();
  for (int a = 0; a < r.correlation.rows(); ++a) {
    nlohmann::json row = nlohmann::json::array();
    for (int b = 0; b < r.correlation.cols(); ++b) row.push_back(JsonNumber(r.correlation(a, b)));
    corr.push_back(row);
  }
  j["correlation"] = {{"parameters", r.free_names}, {"matrix", corr}, {"computed", r.covariance_ok},
                      {"reciprocal_condition_number", JsonNumber(r.reciprocal_condition_number)}};
  j["n_points"] = r.n_points;
  j["n_free"] = r.n_free;
  j["dof"] = r.dof;
  j["cost"] = JsonNumber(r.cost);
  j["chi2"] = JsonNumber(r.chi2);
  j["chi2_per_dof"] = JsonNumber(r.chi2_per_dof);
  j["chi2_p_value"] = JsonNumber(r.chi2_p_value);
  j["errors_underestimated"] = r.errors_underestimated;
  j["r2"] = JsonNumber(r.r2);
  j["aic"] = JsonNumber(r.aic);
  j["aicc"] = JsonNumber(r.aicc);
  nlohmann::json res = nlohmann::json::array();
  for (const auto& p : r.residuals) {
    res.push_back({{"line", p.line},
                   {"x", JsonNumber(p.x)},
                   {"y", JsonNumber(p.y)},
                   {"sigma", JsonNumber(p.sigma)},
                   {"model", JsonNumber(p.model)},
                   {"residual", JsonNumber(p.residual)},
                   {"normalized", JsonNumber(p.normalized)}});
  }
  j["residuals"] = res;
  return j;
}

}  // namespace hopper::fit
