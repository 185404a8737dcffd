// The lab target of the calibration from a `hopper fit width` result (docs/calibration.md):
// the width law Q(W_B) = Q0 (1 + β1 exp(−W_B/(β2 d))) with the covariance Σ_φ of φ = (Q0, β1, β2)
// (σ_a σ_b ρ_ab from the fit's standard errors and correlation), evaluated at three of the
// simulated widths W_k (the smallest, the middle one, the largest) with the propagated covariance
//   Q_lab,k = Q(W_k; φ̂),   Σ_lab = J Σ_φ Jᵀ,   J_k = ∂Q/∂φ at W_k:
//     ∂Q/∂Q0 = 1 + β1 e_k,  ∂Q/∂β1 = Q0 e_k,  ∂Q/∂β2 = Q0 β1 e_k W_k/(β2² d),  e_k = exp(−W_k/(β2 d)).
// Three widths because the law has three parameters: the map φ ↔ (Q(W_1), Q(W_2), Q(W_3)) is
// one-to-one, so χ² at those widths is, to first order, (φ_sim − φ̂)ᵀ Σ_φ⁻¹ (φ_sim − φ̂) — the
// comparison of the width-law parameters — while at more widths J Σ_φ Jᵀ would be singular
// (rank 3) and penalise every departure of the simulated curve from the law's shape as if the
// lab had measured it exactly. Q in grains/s, widths and d in mm.
//
//   hopper::fit::WidthFitLaw law = hopper::fit::ReadWidthFit(json, "fit.json", 2.0);
//   hopper::fit::LabTarget lab = hopper::fit::WidthFitTarget(law, {4, 6, 10, 14});  // at 4, 10, 14 mm
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "fit/calibration.hpp"

namespace hopper::fit {

struct WidthFitLaw {
  double q0_grains_per_s = 0.0, beta1 = 0.0, beta2 = 0.0;
  double d_mm = 0.0;              // grain diameter of the law's W_B/(β2 d)
  Eigen::Matrix3d covariance;     // of (Q0, β1, β2)
  std::vector<double> data_widths_mm;  // W_B of the fitted points (the fit's residuals), sorted, distinct
  std::string sigma_used;         // "sigma" or "sigma_scaled" (when the fit says its errors are underestimated)
  std::string source;             // file it was read from
  double Q(double wb_mm) const;   // the law at W_B
};

// Reads the JSON of `hopper fit width --out`. d_mm > 0 is the grain diameter the fit used (the
// caller resolves it: docs/calibration.md). Throws InputError naming `source`, the key, the value
// and the rule: another law, a fit that did not converge, a missing or non-finite parameter or
// standard error, a correlation matrix that does not match, a covariance that is not positive
// definite. A free parameter takes `sigma` (or `sigma_scaled` when `errors_underestimated`);
// a fixed one enters with its own sigma, uncorrelated, and is refused without one.
WidthFitLaw ReadWidthFit(const nlohmann::json& j, const std::string& source, double d_mm);

// The three comparison widths among the simulated ones: smallest, middle (sorted index n/2),
// largest. Throws InputError with fewer than three distinct widths.
std::vector<double> WidthFitComparisonWidths(const std::vector<double>& simulated_widths_mm);

// The lab target: the law and its propagated covariance at WidthFitComparisonWidths(widths).
LabTarget WidthFitTarget(const WidthFitLaw& law, const std::vector<double>& simulated_widths_mm);

}  // namespace hopper::fit
