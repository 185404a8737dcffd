// Private helpers of the sweep tables (tables.cpp) and the speed-error study (speed_error.cpp):
// a number as a CSV cell, a swept key's value text. (A number read from a case's results.json:
// JsonNumberAt, core/numbers.hpp.)
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/output.hpp"
#include "sweep/plan.hpp"

namespace hopper::sweep::detail {

// A CSV cell: the shortest exact text of a finite value, empty for NaN or infinity.
inline std::string CsvCell(double v) { return std::isfinite(v) ? CsvNumber(v) : std::string(); }

// The value text a case gives to `key`, or "" when the case does not set it.
inline std::string AssignedValue(const std::vector<Assignment>& assignments, const std::string& key) {
  for (const Assignment& a : assignments)
    if (a.key == key) return a.value_text;
  return "";
}

}  // namespace hopper::sweep::detail
