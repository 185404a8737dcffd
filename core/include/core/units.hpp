// Physical constants and unit conversions used at I/O boundaries. Inside the code everything
// is SI; files use the lab's units (mm, g, grains/s) with the unit in the key or column name.
#pragma once

#include <cmath>

namespace hopper {

inline constexpr double kPi = 3.14159265358979323846;
// Gravity of the model, the source study's value (docs/scene.md, [gravity]): g* = g sin θ in the
// plane of the hopper, g cos θ pressing the grains on the plate. Not to be confused with the
// standard gravity below, which only converts a force reading into a mass.
inline constexpr double kGravity_m_s2 = 9.8;
// The hopper's inclination to the horizontal in the source study: g* = 9.8 sin 15° = 2.5364 m/s².
inline constexpr double kHopperInclination_deg = 15.0;
// Standard gravity (CGPM 1901): a load cell reading in newtons is a mass of F / 9.80665 kg, as
// scales are calibrated.
inline constexpr double kStandardGravity_m_s2 = 9.80665;
inline constexpr double kMillimetre_m = 1e-3;
inline constexpr double kGram_kg = 1e-3;

inline constexpr double MmToM(double mm) { return mm * kMillimetre_m; }
inline constexpr double MToMm(double m) { return m / kMillimetre_m; }
inline constexpr double DegToRad(double deg) { return deg * kPi / 180.0; }

// In-plane gravity of a hopper inclined by `inclination_deg` to the horizontal.
inline double InPlaneGravity_m_s2(double inclination_deg) { return kGravity_m_s2 * std::sin(DegToRad(inclination_deg)); }
// g* of the source study's hopper, 9.8 sin 15° = 2.5364 m/s² (the default of the scene and of the fits).
inline double StudyInPlaneGravity_m_s2() { return InPlaneGravity_m_s2(kHopperInclination_deg); }
// Mass of a sphere of diameter d and density rho.
inline double SphereMass_kg(double diameter_m, double density_kg_m3) {
  return density_kg_m3 * kPi * diameter_m * diameter_m * diameter_m / 6.0;
}

}  // namespace hopper
