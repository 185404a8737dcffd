// The flow-rate block of every result file: statuses, the interval, JSON and HDF5 (see
// core/flow_result.hpp and docs/formats.md).
#include "core/flow_result.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <gsl/gsl_cdf.h>

#include <array>
#include <cmath>
#include <tuple>
#include <utility>

#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/units.hpp"

namespace hopper {
namespace {

using nlohmann::json;

constexpr std::array<std::pair<ResultStatus, const char*>, 8> kStatusWords = {{
    {ResultStatus::kSteady, "steady"},
    {ResultStatus::kNotSteady, "not_steady"},
    {ResultStatus::kTooShort, "too_short"},
    {ResultStatus::kClogged, "clogged"},
    {ResultStatus::kNoFlow, "no_flow"},
    {ResultStatus::kCompleted, "completed"},
    {ResultStatus::kFailed, "failed"},
    {ResultStatus::kInterrupted, "interrupted"},
}};

json Number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
json Pair(double a, double b) { return std::isfinite(a) && std::isfinite(b) ? json::array({a, b}) : json(nullptr); }

double ToGrams(double grains_s, double grain_mass_kg) { return grains_s * (grain_mass_kg / kGram_kg); }

[[noreturn]] void Bad(const std::string& where, const std::string& key, const json& value, const std::string& expected) {
  throw InputError(fmt::format("{}: key {} = {}: expected {}", where, key, value.dump(), expected));
}

const json& Key(const json& j, const std::string& where, const std::string& key) {
  if (!j.is_object() || !j.contains(key)) throw InputError(fmt::format("{}: key {} missing (the flow-rate block, docs/formats.md)", where, key));
  return j.at(key);
}

double NumberOrNaN(const json& j, const std::string& where, const std::string& key) {
  const json& v = Key(j, where, key);
  if (v.is_null()) return FlowRate::kNaN;
  if (!v.is_number()) Bad(where, key, v, "a number or null");
  return v.get<double>();
}

std::pair<double, double> PairOrNaN(const json& j, const std::string& where, const std::string& key) {
  const json& v = Key(j, where, key);
  if (v.is_null()) return {FlowRate::kNaN, FlowRate::kNaN};
  if (!v.is_array() || v.size() != 2 || !v[0].is_number() || !v[1].is_number() || v[0].get<double>() > v[1].get<double>())
    Bad(where, key, v, "[low, high] with low <= high, or null");
  return {v[0].get<double>(), v[1].get<double>()};
}

void CheckUnit(hid_t file, const std::string& path, const std::string& unit, const std::string& where) {
  const std::string have = H5HasAttribute(file, path, "unit") ? H5GetStringAttribute(file, path, "unit") : std::string("(none)");
  if (have != unit) throw InputError(fmt::format("{}: dataset {} has unit '{}', expected '{}'", where, path, have, unit));
}

}  // namespace

const char* ToString(ResultStatus status) {
  for (const auto& [s, word] : kStatusWords)
    if (s == status) return word;
  return "?";
}

std::optional<ResultStatus> ParseResultStatus(std::string_view text) {
  for (const auto& [s, word] : kStatusWords)
    if (text == word) return s;
  return std::nullopt;
}

const std::vector<std::string>& ResultStatusWords() {
  static const std::vector<std::string> words = [] {
    std::vector<std::string> w;
    for (const auto& [s, word] : kStatusWords) w.emplace_back(word);
    return w;
  }();
  return words;
}

double StudentT975(double dof) {
  return std::isfinite(dof) && dof > 0 ? gsl_cdf_tdist_Pinv(0.975, dof) : gsl_cdf_ugaussian_Pinv(0.975);
}

FlowRate MakeFlowRate(ResultStatus status, double q_grains_s, double se_grains_s, double dof, std::string method,
                      double window_start_s, double window_end_s, double grain_mass_kg) {
  FlowRate q;
  q.status = status;
  q.q_grains_s = q_grains_s;
  q.se_grains_s = se_grains_s;
  q.dof = dof;
  q.method = std::move(method);
  q.window_start_s = window_start_s;
  q.window_end_s = window_end_s;
  q.grain_mass_kg = grain_mass_kg;
  const double half = StudentT975(dof) * se_grains_s;
  q.ci95_low_grains_s = q_grains_s - half;
  q.ci95_high_grains_s = q_grains_s + half;
  return q;
}

const std::vector<std::string>& FlowRateJsonKeys() {
  static const std::vector<std::string> keys = {"status",      "Q_grains_per_s", "Q_se_grains_per_s", "Q_ci95_grains_per_s",
                                                "Q_se_dof",    "Q_se_method",    "window_s",          "Q_g_per_s",
                                                "Q_se_g_per_s", "Q_ci95_g_per_s"};
  return keys;
}

void AddFlowRateJson(const FlowRate& q, json* j) {
  const bool steady = q.steady();
  const auto value = [&](double v) { return steady ? Number(v) : json(nullptr); };
  const auto g = [&](double v) { return steady ? Number(ToGrams(v, q.grain_mass_kg)) : json(nullptr); };
  (*j)["status"] = ToString(q.status);
  (*j)["Q_grains_per_s"] = value(q.q_grains_s);
  (*j)["Q_se_grains_per_s"] = value(q.se_grains_s);
  (*j)["Q_ci95_grains_per_s"] = steady ? Pair(q.ci95_low_grains_s, q.ci95_high_grains_s) : json(nullptr);
  (*j)["Q_se_dof"] = value(q.dof);
  (*j)["Q_se_method"] = steady && !q.method.empty() ? json(q.method) : json(nullptr);
  (*j)["window_s"] = steady ? Pair(q.window_start_s, q.window_end_s) : json(nullptr);
  (*j)["Q_g_per_s"] = g(q.q_grains_s);
  (*j)["Q_se_g_per_s"] = g(q.se_grains_s);
  (*j)["Q_ci95_g_per_s"] = steady ? Pair(ToGrams(q.ci95_low_grains_s, q.grain_mass_kg), ToGrams(q.ci95_high_grains_s, q.grain_mass_kg))
                                  : json(nullptr);
}

FlowRate ReadFlowRateJson(const json& j, const std::string& where) {
  FlowRate q;
  const json& status = Key(j, where, "status");
  if (!status.is_string()) Bad(where, "status", status, "a status word");
  const std::optional<ResultStatus> s = ParseResultStatus(status.get<std::string>());
  if (!s) Bad(where, "status", status, "one of " + fmt::format("{}", fmt::join(ResultStatusWords(), ", ")));
  q.status = *s;
  q.q_grains_s = NumberOrNaN(j, where, "Q_grains_per_s");
  q.se_grains_s = NumberOrNaN(j, where, "Q_se_grains_per_s");
  std::tie(q.ci95_low_grains_s, q.ci95_high_grains_s) = PairOrNaN(j, where, "Q_ci95_grains_per_s");
  q.dof = NumberOrNaN(j, where, "Q_se_dof");
  const json& method = Key(j, where, "Q_se_method");
  if (!method.is_null() && !method.is_string()) Bad(where, "Q_se_method", method, "a word or null");
  q.method = method.is_string() ? method.get<std::string>() : std::string();
  std::tie(q.window_start_s, q.window_end_s) = PairOrNaN(j, where, "window_s");
  const double q_g = NumberOrNaN(j, where, "Q_g_per_s");
  PairOrNaN(j, where, "Q_ci95_g_per_s");
  NumberOrNaN(j, where, "Q_se_g_per_s");
  if (std::isfinite(q_g) && std::isfinite(q.q_grains_s) && q.q_grains_s != 0) q.grain_mass_kg = q_g * kGram_kg / q.q_grains_s;
  if (q.steady() && !(std::isfinite(q.q_grains_s) && std::isfinite(q.se_grains_s)))
    Bad(where, "Q_se_grains_per_s", Key(j, where, "Q_se_grains_per_s"), "Q and its standard error as numbers when status is steady");
  return q;
}

void WriteFlowRateH5(hid_t file, const std::string& group, const FlowRate& q) {
  H5EnsureGroup(file, group);
  const bool steady = q.steady();
  const double nan = FlowRate::kNaN;
  const auto v = [&](double x) { return steady && std::isfinite(x) ? x : nan; };
  const auto g = [&](double x) { return v(ToGrams(x, q.grain_mass_kg)); };
  const auto write = [&](const char* name, std::vector<double> x, const char* unit) {
    H5WriteDoubles(file, group + "/" + name, x, {x.size()}, unit);
  };
  H5SetAttribute(file, group, "status", std::string(ToString(q.status)));
  H5SetAttribute(file, group, "Q_se_method", steady ? q.method : std::string());
  write("Q_grains_per_s", {v(q.q_grains_s)}, "1/s");
  write("Q_se_grains_per_s", {v(q.se_grains_s)}, "1/s");
  write("Q_ci95_grains_per_s", {v(q.ci95_low_grains_s), v(q.ci95_high_grains_s)}, "1/s");
  write("Q_se_dof", {v(q.dof)}, "1");
  write("window_s", {v(q.window_start_s), v(q.window_end_s)}, "s");
  write("Q_g_per_s", {g(q.q_grains_s)}, "g/s");
  write("Q_se_g_per_s", {g(q.se_grains_s)}, "g/s");
  write("Q_ci95_g_per_s", {g(q.ci95_low_grains_s), g(q.ci95_high_grains_s)}, "g/s");
}

FlowRate ReadFlowRateH5(hid_t file, const std::string& group, const std::string& where) {
  FlowRate q;
  const std::string word = H5GetStringAttribute(file, group, "status");
  const std::optional<ResultStatus> s = ParseResultStatus(word);
  if (!s) throw InputError(fmt::format("{}: {} attribute status = '{}': expected a status word", where, group, word));
  q.status = *s;
  q.method = H5GetStringAttribute(file, group, "Q_se_method");
  const auto read = [&](const char* name, const char* unit, std::size_t n) {
    const std::string path = group + "/" + name;
    if (!H5Exists(file, path)) throw InputError(fmt::format("{}: dataset {} missing (the flow-rate block)", where, path));
    CheckUnit(file, path, unit, where);
    std::vector<double> x = H5ReadDoubles(file, path);
    if (x.size() != n) throw InputError(fmt::format("{}: dataset {} has {} values, expected {}", where, path, x.size(), n));
    return x;
  };
  q.q_grains_s = read("Q_grains_per_s", "1/s", 1)[0];
  q.se_grains_s = read("Q_se_grains_per_s", "1/s", 1)[0];
  const std::vector<double> ci = read("Q_ci95_grains_per_s", "1/s", 2);
  q.ci95_low_grains_s = ci[0], q.ci95_high_grains_s = ci[1];
  q.dof = read("Q_se_dof", "1", 1)[0];
  const std::vector<double> w = read("window_s", "s", 2);
  q.window_start_s = w[0], q.window_end_s = w[1];
  const double q_g = read("Q_g_per_s", "g/s", 1)[0];
  read("Q_se_g_per_s", "g/s", 1);
  read("Q_ci95_g_per_s", "g/s", 2);
  if (std::isfinite(q_g) && std::isfinite(q.q_grains_s) && q.q_grains_s != 0) q.grain_mass_kg = q_g * kGram_kg / q.q_grains_s;
  return q;
}

}  // namespace hopper
