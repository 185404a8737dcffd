// Validators of numeric command-line options: the value must be a finite number (no nan, inf)
// inside a closed range [lo, hi], printed back with a sane precision (CLI11's own
// PositiveNumber lets nan through and prints its upper bound as a 309-digit number).
//
//   cmd->add_option("--duration-s", o.duration_s, "...")->check(apps::FiniteNumber(0, 1e4, "s", /*lo_open=*/true));
//   // hopper sim x.toml --duration-s nan  ->  --duration-s: nan is not a finite number (expected 0 < value <= 1e+04 s)
#pragma once

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <cmath>
#include <cstdlib>
#include <string>

namespace hopper::apps {

// A finite number with lo <= value <= hi (lo < value when lo_open); `unit` is printed after the range.
inline CLI::Validator FiniteNumber(double lo, double hi, const std::string& unit, bool lo_open = false) {
  const std::string range =
      fmt::format("{:.6g} {} value <= {:.6g}{}", lo, lo_open ? "<" : "<=", hi, unit.empty() ? "" : " " + unit);
  return CLI::Validator(
      [=](std::string& text) -> std::string {
        char* end = nullptr;
        const double v = std::strtod(text.c_str(), &end);
        if (text.empty() || end == text.c_str() || *end != '\0') return fmt::format("\"{}\" is not a number (expected {})", text, range);
        if (!std::isfinite(v)) return fmt::format("{} is not a finite number (expected {})", text, range);
        if (v < lo || v > hi || (lo_open && v == lo)) return fmt::format("{} is out of range (expected {})", text, range);
        return std::string();
      },
      range);
}

}  // namespace hopper::apps
