// The flow-rate result, one schema for simulation and lab (docs/formats.md, "The flow-rate
// block"): what `hopper sim` (results.json / results.h5), `hopper rate` (the per-run load-cell
// JSON) and `hopper track` (the video summary's `flow_rate` object) write about Q, defined and
// serialised here only, so a reader sees the same keys with the same meaning in every file.
//
//   Q            mean discharge rate [grains/s] over the window [t0, t1] [s]
//   σ_Q          its standard error (method: how it was obtained; dof: its degrees of freedom)
//   95 % CI      [Q − t σ_Q, Q + t σ_Q], t = Student t(0.975, dof) (the normal 1.96 for dof
//                infinite or unknown); always a [low, high] pair, never a half-width
//   status       one word of ResultStatus; Q, σ_Q and the interval are null unless "steady"
//   grain mass   converts grains/s to g/s; the g/s keys are null when it is unknown
//
// JSON keys (FlowRateJsonKeys()): status, Q_grains_per_s, Q_se_grains_per_s,
// Q_ci95_grains_per_s, Q_se_dof, Q_se_method, window_s, Q_g_per_s, Q_se_g_per_s, Q_ci95_g_per_s.
// HDF5: the same names as datasets of a group (unit attribute 1/s, g/s, s, 1; the intervals and
// window_s of shape {2}; NaN for null) and the group attributes status and Q_se_method.
//
//   hopper::FlowRate q = hopper::MakeFlowRate(hopper::ResultStatus::kSteady, 250.0, 5.0, 40.0,
//                                             "blocking", 0.3, 10.0, grain_mass_kg);
//   nlohmann::json j;
//   hopper::AddFlowRateJson(q, &j);            // j["Q_ci95_grains_per_s"] = [239.9, 260.1]
//   hopper::FlowRate back = hopper::ReadFlowRateJson(j, "results.json");
#pragma once

#include <hdf5.h>

#include <nlohmann/json.hpp>

#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace hopper {

// The status word of every result file. The first five are flow statuses (a run's or a log's
// flow rate); kCompleted is a run without an outlet (no Q by design), kFailed a numerical
// failure, kInterrupted a run stopped by a signal and continued with --resume.
enum class ResultStatus { kSteady, kNotSteady, kTooShort, kClogged, kNoFlow, kCompleted, kFailed, kInterrupted };
const char* ToString(ResultStatus status);
// nullopt for a word that is none of the above.
std::optional<ResultStatus> ParseResultStatus(std::string_view text);
// Every status word, in the order of the enum (for messages and docs).
const std::vector<std::string>& ResultStatusWords();

struct FlowRate {
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  ResultStatus status = ResultStatus::kTooShort;
  double q_grains_s = kNaN;         // Q [grains/s]
  double se_grains_s = kNaN;        // σ_Q [grains/s]
  double ci95_low_grains_s = kNaN;  // Q − t(0.975, dof) σ_Q
  double ci95_high_grains_s = kNaN;
  double dof = kNaN;                // degrees of freedom of σ_Q (NaN: unknown, the normal quantile)
  std::string method;               // e.g. "blocking", "blocking_curve_fit", "batch_sandwich"
  double window_start_s = kNaN, window_end_s = kNaN;  // the time window Q is the mean over
  double grain_mass_kg = kNaN;      // for the g/s keys (NaN: unknown, they are null)
  bool steady() const { return status == ResultStatus::kSteady; }
};

// t(0.975, dof) (GSL's Student t), or the normal 1.959964 when dof is not finite and > 0.
double StudentT975(double dof);
// A result with its interval: [q − t σ, q + t σ], t = StudentT975(dof).
FlowRate MakeFlowRate(ResultStatus status, double q_grains_s, double se_grains_s, double dof, std::string method,
                      double window_start_s, double window_end_s, double grain_mass_kg);

// Sets the keys of the flow-rate block in *j (an object; other keys are left alone).
void AddFlowRateJson(const FlowRate& q, nlohmann::json* j);
// Reads the block back; InputError "<where>: key K = V: expected ..." on a missing key, a wrong
// type, an unknown status word or an interval that is not [low, high] with low <= high.
FlowRate ReadFlowRateJson(const nlohmann::json& j, const std::string& where);
// The JSON keys of the block, in the order AddFlowRateJson writes them.
const std::vector<std::string>& FlowRateJsonKeys();

// Writes the block into the HDF5 group `group` (created if needed) of an open file.
void WriteFlowRateH5(hid_t file, const std::string& group, const FlowRate& q);
// Reads it back (units checked: 1/s, g/s, s, 1); InputError naming the dataset on a mismatch.
FlowRate ReadFlowRateH5(hid_t file, const std::string& group, const std::string& where);

}  // namespace hopper
