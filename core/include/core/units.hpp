// Physical constants and unit conversions used at I/O boundaries. Inside the code everything
// is SI; files use the lab's units (mm, g, grains/s) with the unit in the key or column name.
#pragma once

#include <cmath>

namespace hopper {

inline constexpr double kPi = 3.14159265358979323846;
// Standard gravity as used by the source study (DESIGN.md §1: g* = 9.8 sin 15°).
inline constexpr double kGravity_m_s2 = 9.8;
inline constexpr double kMillimetre_m = 1e-3;
inline constexpr double kGram_kg = 1e-3;

inline constexpr double MmToM(double mm) { return mm * kMillimetre_m; }
inline constexpr double MToMm(double m) { return m / kMillimetre_m; }
inline constexpr double DegToRad(double deg) { return deg * kPi / 180.0; }

// In-plane gravity of a hopper inclined by `inclination_deg` to the horizontal.
inline double InPlaneGravity_m_s2(double inclination_deg) { return kGravity_m_s2 * std::sin(DegToRad(inclination_deg)); }
// Mass of a sphere of diameter d and density rho.
inline double SphereMass_kg(double diameter_m, double density_kg_m3) {
  return density_kg_m3 * kPi * diameter_m * diameter_m * diameter_m / 6.0;
}

}  // namespace hopper
