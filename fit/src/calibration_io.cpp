// JSON of the calibration state (resume) and of the result (calibration.json); key names are
// documented in docs/calibration.md and read by `hopper report`, keep them stable.
#include <fmt/format.h>

#include <cmath>

#include "core/error.hpp"
#include "fit/calibration.hpp"
#include "core/numbers.hpp"

namespace hopper::fit {

namespace {

double FromNumber(const nlohmann::json& j) {
  return j.is_null() ? kCalibrationNaN : j.get<double>();
}
nlohmann::json Numbers(const std::vector<double>& v) {
  nlohmann::json a = nlohmann::json::array();
  for (double x : v) a.push_back(JsonNumber(x));
  return a;
}
nlohmann::json Matrix(const Eigen::MatrixXd& m) {
  nlohmann::json a = nlohmann::json::array();
  for (int i = 0; i < m.rows(); ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (int j = 0; j < m.cols(); ++j) row.push_back(JsonNumber(m(i, j)));
    a.push_back(row);
  }
  return a;
}

nlohmann::json RunJson(const CalibrationRun& r, const CalibrationOptions* o) {
  nlohmann::json j;
  j["iteration"] = r.iteration;
  j["role"] = r.role;
  j["theta"] = Numbers(r.design.theta);
  if (o != nullptr)
    for (size_t k = 0; k < o->parameters.size() && k < r.design.theta.size(); ++k)
      j[o->parameters[k].name] = JsonNumber(r.design.theta[k]);
  j["W_B_mm"] = JsonNumber(r.design.wb_mm);
  j["seed"] = r.design.seed;
  j["status"] = r.result.status;
  j["Q_grains_per_s"] = JsonNumber(r.result.q_grains_per_s);
  j["Q_se_grains_per_s"] = JsonNumber(r.result.q_se_grains_per_s);
  j["message"] = r.result.message;
  j["wall_s"] = JsonNumber(r.result.wall_s);
  j["cached"] = r.result.cached;
  j["used"] = r.Used();
  if (o != nullptr) j["chi2"] = JsonNumber(RunChi2(r, o->lab));
  return j;
}

}  // namespace

nlohmann::json ToJson(const CalibrationState& state) {
  nlohmann::json runs = nlohmann::json::array();
  for (const CalibrationRun& r : state.runs) runs.push_back(RunJson(r, nullptr));
  return {{"format", "hopperflow calibration state 1"}, {"fingerprint", state.fingerprint}, {"runs", runs}};
}

CalibrationState StateFromJson(const nlohmann::json& j) {
  CalibrationState s;
  try {
    if (j.at("format").get<std::string>() != "hopperflow calibration state 1")
      throw InputError("calibration state: unknown format \"" + j.at("format").get<std::string>() + "\"");
    s.fingerprint = j.at("fingerprint").get<std::string>();
    for (const nlohmann::json& r : j.at("runs")) {
      CalibrationRun run;
      run.iteration = r.at("iteration").get<int>();
      run.role = r.at("role").get<std::string>();
      for (const nlohmann::json& t : r.at("theta")) run.design.theta.push_back(FromNumber(t));
      run.design.wb_mm = FromNumber(r.at("W_B_mm"));
      run.design.seed = r.at("seed").get<std::uint64_t>();
      run.result.status = r.at("status").get<std::string>();
      run.result.q_grains_per_s = FromNumber(r.at("Q_grains_per_s"));
      run.result.q_se_grains_per_s = FromNumber(r.at("Q_se_grains_per_s"));
      run.result.message = r.at("message").get<std::string>();
      run.result.wall_s = FromNumber(r.at("wall_s"));
      run.result.cached = r.at("cached").get<bool>();
      s.runs.push_back(run);
    }
  } catch (const nlohmann::json::exception& e) {
    throw InputError(fmt::format("calibration state: malformed ({})", e.what()));
  }
  return s;
}

nlohmann::json ToJson(const CalibrationResult& r, const CalibrationOptions& o) {
  nlohmann::json j;
  j["converged"] = r.converged;
  j["stop_reason"] = r.stop_reason;
  nlohmann::json params = nlohmann::json::array();
  for (size_t k = 0; k < r.parameters.size(); ++k) {
    const FitParameter& p = r.parameters[k];
    params.push_back({{"name", p.name},
                      {"key", o.parameters[k].key},
                      {"unit", p.unit},
                      {"value", JsonNumber(p.value)},
                      {"sigma", JsonNumber(p.sigma)},
                      {"sigma_laplace", JsonNumber(r.sigma_laplace[k])},
                      {"ci95_low", JsonNumber(p.ci95_low)},
                      {"ci95_high", JsonNumber(p.ci95_high)},
                      {"min", o.parameters[k].min},
                      {"max", o.parameters[k].max},
                      {"at_bound", p.at_bound},
                      {"identifiable", p.identifiable},
                      {"note", p.note}});
  }
  j["parameters"] = params;
  std::vector<std::string> names;
  for (const auto& p : o.parameters) names.push_back(p.name);
  j["correlation"] = {{"parameters", names}, {"matrix", Matrix(r.correlation)}, {"source", "posterior samples"}};
  j["covariance_laplace"] = {{"parameters", names}, {"matrix", Matrix(r.covariance_laplace)}};
  nlohmann::json ident = {{"identifiable", r.identifiable},
                          {"note", r.identifiability_note},
                          {"hessian_eigen_ratio", JsonNumber(r.hessian_eigen_ratio)},
                          {"determined_direction", Numbers(r.determined_direction)},
                          {"determined_value", JsonNumber(r.determined_value)},
                          {"determined_sigma", JsonNumber(r.determined_sigma)},
                          {"weak_direction", Numbers(r.weak_direction)}};
  j["identifiability"] = ident;
  j["dem_runs"] = static_cast<int>(r.runs.size());
  j["runs_executed"] = r.runs_executed;
  j["runs_cached"] = r.runs_cached;
  j["runs_steady"] = static_cast<int>(std::count_if(r.runs.begin(), r.runs.end(), [](const CalibrationRun& x) { return x.Used(); }));
  j["budget_runs"] = o.budget_runs;
  nlohmann::json runs = nlohmann::json::array();
  for (const CalibrationRun& x : r.runs) runs.push_back(RunJson(x, &o));
  j["runs"] = runs;
  const PosteriorSummary& ps = r.posterior;
  j["posterior"] = {{"method", "random-walk Metropolis on the surrogate, uniform prior within the bounds"},
                    {"samples", ps.samples},
                    {"acceptance", JsonNumber(ps.acceptance)},
                    {"mean", Numbers(ps.mean)},
                    {"sd", Numbers(ps.sd)},
                    {"q025", Numbers(ps.q025)},
                    {"median", Numbers(ps.q50)},
                    {"q975", Numbers(ps.q975)},
                    {"log_posterior_max", JsonNumber(r.log_posterior_max)},
                    {"chi2_lab_at_max", JsonNumber(r.chi2_lab)}};
  const GpHyperparameters& h = r.surrogate.hyper();
  nlohmann::json inputs = names;
  inputs.push_back("W_B");
  j["surrogate"] = {{"kind", "gaussian_process"},
                    {"output", "ln Q_grains_per_s"},
                    {"inputs", inputs},
                    {"inputs_scaled", "(theta - min)/(max - min), (W_B - min W_B)/(max W_B - min W_B)"},
                    {"length_scales", Numbers(h.length)},
                    {"signal_sd", JsonNumber(h.signal_sd)},
                    {"extra_noise_sd", JsonNumber(h.extra_noise_sd)},
                    {"trend", Numbers(std::vector<double>(r.surrogate.trend().data(),
                                                          r.surrogate.trend().data() + r.surrogate.trend().size()))},
                    {"training_runs", r.surrogate.size()},
                    {"negative_log_likelihood", JsonNumber(r.surrogate.negative_log_likelihood())},
                    {"leave_one_out_z2", JsonNumber(r.surrogate.loo_z2())},
                    {"surrogate_to_lab_variance_at_max", JsonNumber(r.surrogate_ratio)},
                    {"Q_at_max_grains_per_s", Numbers(r.surrogate_mean_q)},
                    {"Q_sd_at_max_grains_per_s", Numbers(r.surrogate_sd_q)}};
  nlohmann::json lab = {{"source", o.lab.source},
                        {"W_B_mm", Numbers(o.lab.wb_mm)},
                        {"Q_grains_per_s", Numbers(o.lab.q_grains_per_s)}};
  std::vector<double> se;
  for (int k = 0; k < o.lab.size(); ++k) se.push_back(std::sqrt(o.lab.q_cov(k, k)));
  lab["Q_se_grains_per_s"] = Numbers(se);
  lab["kind"] = o.lab.kind;
  lab["Q_covariance"] = Matrix(o.lab.q_cov);
  j["lab"] = lab;
  nlohmann::json history = nlohmann::json::array();
  for (const CalibrationIteration& it : r.history) {
    nlohmann::json np = nlohmann::json::array();
    for (const auto& x : it.new_points) np.push_back(Numbers(x));
    history.push_back({{"iteration", it.iteration},
                       {"runs_total", it.runs_total},
                       {"runs_steady", it.runs_used},
                       {"theta_star", Numbers(it.theta_star)},
                       {"sigma_laplace", Numbers(it.sigma_laplace)},
                       {"log_posterior", JsonNumber(it.log_posterior)},
                       {"surrogate_to_lab_variance", JsonNumber(it.surrogate_ratio)},
                       {"length_scales", Numbers(it.hyper.length)},
                       {"new_points", np},
                       {"note", it.note}});
  }
  j["history"] = history;
  const MisfitSurface& ms = r.misfit_surface;
  nlohmann::json chi2 = nlohmann::json::array();
  for (const auto& row : ms.chi2) chi2.push_back(Numbers(row));
  j["misfit_surface"] = {{"parameters", ms.parameters},
                         {"x", Numbers(ms.x)},
                         {"y", Numbers(ms.y)},
                         {"chi2", chi2},
                         {"chi2_min", JsonNumber(ms.chi2_min)},
                         {"source", "surrogate mean against the lab target, weighted by lab and surrogate variance"}};
  const auto& c = r.confirmation;
  j["confirmation"] = {{"done", c.done},
                       {"source", o.ConfirmationTarget().source},
                       {"seeds", o.confirmation_seeds},
                       {"W_B_mm", Numbers(c.wb_mm)},
                       {"Q_grains_per_s", Numbers(c.q)},
                       {"Q_se_grains_per_s", Numbers(c.q_se)},
                       {"status", c.status},
                       {"Q_lab_grains_per_s", Numbers(c.q_lab)},
                       {"Q_lab_se_grains_per_s", Numbers(c.q_lab_se)},
                       {"chi2", JsonNumber(c.chi2)},
                       {"dof", c.dof},
                       {"p_value", JsonNumber(c.p_value)},
                       {"note", c.note}};
  return j;
}

}  // namespace hopper::fit
