// Small number helpers used across the project: the NaN that marks "no value", a double as JSON
// (null when not finite: JSON has no NaN or infinity) and back, and a double as short text
// (iostream's default: 6 significant digits) for messages and attribute strings.
//
//   double q = hopper::kNaN;                      // not measured
//   j["Q_grains_per_s"] = hopper::JsonNumber(q);  // -> null
#pragma once

#include <cmath>
#include <limits>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

namespace hopper {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

inline nlohmann::json JsonNumber(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

// The reverse: j[key] when j is an object holding a number there, else NaN (missing, null for a
// non-finite value, or another type).
inline double JsonNumberAt(const nlohmann::json& j, const char* key) {
  return j.is_object() && j.contains(key) && j[key].is_number() ? j[key].get<double>() : kNaN;
}

inline std::string ShortNumber(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace hopper
