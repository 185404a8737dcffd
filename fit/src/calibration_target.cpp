// The calibration's lab target from a `hopper fit width` result; equations in
// fit/calibration_target.hpp.
#include "fit/calibration_target.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <cmath>

#include "core/error.hpp"

namespace hopper::fit {

namespace {

constexpr std::array<const char*, 3> kNames{"Q0", "beta1", "beta2"};

[[noreturn]] void Bad(const std::string& source, const std::string& key, const std::string& value,
                      const std::string& rule) {
  throw InputError(fmt::format("{}: {} = {}: expected {}", source, key, value, rule));
}

const nlohmann::json& Member(const nlohmann::json& j, const std::string& source, const std::string& path,
                             const char* key) {
  if (!j.is_object() || !j.contains(key))
    Bad(source, path.empty() ? key : path + "." + key, "(missing)", "a key of a `hopper fit width --out` result");
  return j.at(key);
}

double FiniteNumber(const nlohmann::json& j, const std::string& source, const std::string& key) {
  if (!j.is_number() || !std::isfinite(j.get<double>()))
    Bad(source, key, j.dump(), "a finite number");
  return j.get<double>();
}

}  // namespace

double WidthFitLaw::Q(double wb_mm) const {
  return q0_grains_per_s * (1.0 + beta1 * std::exp(-wb_mm / (beta2 * d_mm)));
}

WidthFitLaw ReadWidthFit(const nlohmann::json& j, const std::string& source, double d_mm) {
  WidthFitLaw law;
  law.source = source;
  law.d_mm = d_mm;
  if (!(d_mm > 0) || !std::isfinite(d_mm)) Bad(source, "d_mm", fmt::format("{}", d_mm), "a grain diameter > 0 mm");
  const nlohmann::json& name = Member(j, source, "", "law");
  if (!name.is_string() || name.get<std::string>() != "width")
    Bad(source, "law", name.dump(), "\"width\" (the result of `hopper fit width`)");
  const nlohmann::json& converged = Member(j, source, "", "converged");
  if (!converged.is_boolean() || !converged.get<bool>())
    Bad(source, "converged", converged.dump(), "true (a target needs a converged fit)");
  const nlohmann::json& under = j.contains("errors_underestimated") ? j.at("errors_underestimated") : nlohmann::json(false);
  law.sigma_used = under.is_boolean() && under.get<bool>() ? "sigma_scaled" : "sigma";
  const nlohmann::json& params = Member(j, source, "", "parameters");
  if (!params.is_array()) Bad(source, "parameters", params.dump(), "an array of {name, value, sigma, ...}");
  std::array<double, 3> value{}, sigma{};
  std::array<bool, 3> fixed{};
  for (int a = 0; a < 3; ++a) {
    const auto it = std::find_if(params.begin(), params.end(), [&](const nlohmann::json& p) {
      return p.is_object() && p.contains("name") && p.at("name") == kNames[a];
    });
    const std::string key = fmt::format("parameters[{}]", kNames[a]);
    if (it == params.end()) Bad(source, key, "(missing)", "the width law's parameters Q0, beta1, beta2");
    value[a] = FiniteNumber(Member(*it, source, key, "value"), source, key + ".value");
    fixed[a] = it->contains("fixed") && it->at("fixed").is_boolean() && it->at("fixed").get<bool>();
    const nlohmann::json& s = Member(*it, source, key, law.sigma_used.c_str());
    if (!s.is_number() || !std::isfinite(s.get<double>()) || !(s.get<double>() > 0))
      Bad(source, key + "." + law.sigma_used, s.dump(),
          fixed[a] ? "a standard error > 0 (a parameter held fixed without one cannot be a target)"
                   : "a finite standard error > 0 (the fit did not determine this parameter)");
    sigma[a] = s.get<double>();
  }
  law.q0_grains_per_s = value[0];
  law.beta1 = value[1];
  law.beta2 = value[2];
  if (!(law.q0_grains_per_s > 0)) Bad(source, "parameters[Q0].value", fmt::format("{}", value[0]), "Q0 > 0");
  if (!(law.beta2 > 0)) Bad(source, "parameters[beta2].value", fmt::format("{}", value[2]), "beta2 > 0");
  // Correlation among the free parameters, in the order of correlation.parameters.
  Eigen::Matrix3d rho = Eigen::Matrix3d::Identity();
  const nlohmann::json& corr = Member(j, source, "", "correlation");
  const nlohmann::json& names = Member(corr, source, "correlation", "parameters");
  const nlohmann::json& matrix = Member(corr, source, "correlation", "matrix");
  if (!names.is_array() || !matrix.is_array() || matrix.size() != names.size())
    Bad(source, "correlation", corr.dump(), "parameters [names] and a square matrix of as many rows");
  std::vector<int> index;
  for (const nlohmann::json& n : names) {
    int found = -1;
    for (int a = 0; a < 3; ++a)
      if (n == kNames[a]) found = a;
    if (found < 0 || fixed[found]) Bad(source, "correlation.parameters", names.dump(), "names of the free parameters among Q0, beta1, beta2");
    index.push_back(found);
  }
  for (size_t r = 0; r < index.size(); ++r) {
    if (!matrix[r].is_array() || matrix[r].size() != index.size())
      Bad(source, fmt::format("correlation.matrix[{}]", r), matrix[r].dump(), fmt::format("a row of {} numbers", index.size()));
    for (size_t c = 0; c < index.size(); ++c) {
      const double v = FiniteNumber(matrix[r][c], source, fmt::format("correlation.matrix[{}][{}]", r, c));
      if (r != c) rho(index[r], index[c]) = v;
    }
  }
  for (int a = 0; a < 3; ++a)
    if (!fixed[a] && std::find(index.begin(), index.end(), a) == index.end())
      Bad(source, "correlation.parameters", names.dump(), fmt::format("every free parameter ({} is missing)", kNames[a]));
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) law.covariance(a, b) = sigma[a] * sigma[b] * rho(a, b);
  Eigen::LLT<Eigen::Matrix3d> llt(law.covariance);
  if (llt.info() != Eigen::Success)
    Bad(source, "correlation.matrix", matrix.dump(), "a positive definite correlation (|rho| < 1)");
  // The fitted widths (default widths of the simulation).
  if (j.contains("residuals") && j.at("residuals").is_array())
    for (const nlohmann::json& r : j.at("residuals"))
      if (r.is_object() && r.contains("x") && r.at("x").is_number()) law.data_widths_mm.push_back(r.at("x").get<double>());
  std::sort(law.data_widths_mm.begin(), law.data_widths_mm.end());
  law.data_widths_mm.erase(std::unique(law.data_widths_mm.begin(), law.data_widths_mm.end()), law.data_widths_mm.end());
  return law;
}

std::vector<double> WidthFitComparisonWidths(const std::vector<double>& simulated_widths_mm) {
  std::vector<double> w = simulated_widths_mm;
  std::sort(w.begin(), w.end());
  w.erase(std::unique(w.begin(), w.end()), w.end());
  if (w.size() < 3)
    throw InputError(fmt::format("a width-fit target is compared at three simulated widths; [design] widths_mm has {} "
                                 "distinct value(s)",
                                 w.size()));
  return {w.front(), w[w.size() / 2], w.back()};
}

LabTarget WidthFitTarget(const WidthFitLaw& law, const std::vector<double>& simulated_widths_mm) {
  const std::vector<double> widths = WidthFitComparisonWidths(simulated_widths_mm);
  LabTarget lab;
  lab.kind = "width_fit";
  Eigen::Matrix3d jac;
  for (int k = 0; k < 3; ++k) {
    const double wb = widths[k], e = std::exp(-wb / (law.beta2 * law.d_mm));
    lab.wb_mm.push_back(wb);
    lab.q_grains_per_s.push_back(law.Q(wb));
    jac(k, 0) = 1.0 + law.beta1 * e;
    jac(k, 1) = law.q0_grains_per_s * e;
    jac(k, 2) = law.q0_grains_per_s * law.beta1 * e * wb / (law.beta2 * law.beta2 * law.d_mm);
  }
  lab.q_cov = jac * law.covariance * jac.transpose();
  lab.q_cov = 0.5 * (lab.q_cov + lab.q_cov.transpose());
  Eigen::LLT<Eigen::MatrixXd> llt(lab.q_cov);
  if (llt.info() != Eigen::Success)
    throw InputError(fmt::format("{}: the width law's covariance propagated to W_B = {}, {}, {} mm is not positive "
                                 "definite (beta1 = {} leaves the widths indistinguishable)",
                                 law.source, widths[0], widths[1], widths[2], law.beta1));
  lab.source = fmt::format("{} (width law Q0 = {:.6g}, beta1 = {:.4g}, beta2 = {:.4g}, d = {:g} mm, {}; at W_B = {}, "
                           "{}, {} mm with the propagated covariance)",
                           law.source, law.q0_grains_per_s, law.beta1, law.beta2, law.d_mm, law.sigma_used, widths[0],
                           widths[1], widths[2]);
  return lab;
}

}  // namespace hopper::fit
