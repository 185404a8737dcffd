// The result of one fit, returned as data (like ceres::Solver::Summary); printing and JSON
// writing belong to apps/ (cmd_fit.cpp) and to ToJson() below.
//
// Uncertainty model (docs/fitting.md):
//   - weighted fit (the data carry standard errors σ_i): residuals r_i = (model - y_i)/σ_i,
//     covariance = (JᵀJ)⁻¹ of the weighted Jacobian at the minimum (Ceres covariance). `sigma` is
//     the standard error from the measured errors alone; `sigma_scaled` = sigma · sqrt(χ²/dof),
//     which is the one to quote when `errors_underestimated` says χ²/dof is too large
//     (p-value of χ² below 0.01);
//   - unweighted fit (no σ_i): σ_i = 1, the covariance is scaled by s² = SSR/dof, and `sigma`
//     equals `sigma_scaled`.
//   - y0 fixed to the wide-hopper mean: its σ (of the mean) is propagated linearly into the
//     covariance of the fitted parameters (FitReport::y0_sigma_propagated).
//   ci95 is value ± z·sigma with z = 1.96 for a weighted fit, the Student t quantile with dof
//   degrees of freedom for an unweighted one.
//
// Identifiability rule: a free parameter is flagged `identifiable = false` when
//   (1) it ends at one of its bounds (fit_law.hpp; the covariance of a bounded minimum is not
//       meaningful, its sigma is reported as NaN); the covariance of the others stays the
//       unconstrained linearisation, so a parameter degenerate with it is caught by rule (3);
//   (2) JᵀJ of the free parameters is rank-deficient (reciprocal condition number
//       below 1e-14) and the parameter has a component > 0.1 in a near-null right singular vector
//       of the weighted Jacobian J (singular value below 1e-7 of the largest); the other
//       parameters then get their σ from the pseudo-inverse; or
//   (3) sigma / |value| exceeds FitOptions::max_relative_sigma (default 1: the data do not
//       determine the parameter better than its own size), or
//   (4) it is the amplitude (Janda a1, saturating b1) of a decay length that is not identifiable:
//       the amplitude is then an extrapolation to R = 0 or W_B = 0 (seen with only wide hoppers:
//       b1 comes out locally "determined" for a spurious b2 ~ 10 that the data cannot rule out).
// A parameter held constant is `fixed`, not assessed.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "fit/laws.hpp"

namespace hopper::fit {

struct FitParameter {
  std::string name;  // "C", "k", "n", "Q0", "beta1", ...
  std::string unit;  // "1" for dimensionless
  double value = 0.0;
  double sigma = 0.0;         // standard error from the measured errors (NaN when not computable)
  double sigma_scaled = 0.0;  // sigma · sqrt(χ²/dof)
  double ci95_low = 0.0, ci95_high = 0.0;
  bool fixed = false;         // held constant (not fitted)
  bool at_bound = false;
  bool identifiable = true;
  std::string note;           // why unidentifiable, or how a fixed value was obtained
};

struct FitResidualPoint {
  int line = 0;           // line in the input file (0 when not from a file)
  double x = 0.0;         // D_mm or W_B_mm
  double y = 0.0;         // measured
  double sigma = 0.0;     // standard error used as weight (1 when unweighted)
  double model = 0.0;     // fitted law at x
  double residual = 0.0;  // y - model, unit of y
  double normalized = 0.0;  // (y - model) / sigma
};

struct FitReport {
  Law law = Law::kBeverloo;
  std::string equation;
  std::string y_unit;
  bool converged = false;     // Ceres CONVERGENCE and finite parameters and cost
  std::string termination;    // "CONVERGENCE", "NO_CONVERGENCE", "FAILURE", ...
  std::string message;        // Ceres' message, or why the fit failed
  int iterations = 0;
  std::vector<FitParameter> parameters;  // always three, in the law's order
  std::vector<std::string> free_names;   // names of the free parameters, order of `correlation`
  Eigen::MatrixXd correlation;           // among free parameters (NaN when not computable)
  bool covariance_ok = false;            // Ceres computed the covariance of all free parameters
  double reciprocal_condition_number = 0.0;  // of JᵀJ over those parameters
  std::string start_source = "automatic";  // which starting values gave the reported minimum
  bool weighted = false;                 // true: σ from the data; false: unit weights
  std::string sigma_source;              // "measured standard errors" or "residual scatter"
  int n_points = 0;
  int n_free = 0;
  int dof = 0;
  double cost = 0.0;        // Ceres cost: 1/2 Σ ρ(r_i²) (robust loss included)
  double chi2 = 0.0;        // Σ r_i² (no robust loss)
  double chi2_per_dof = 0.0;
  double chi2_p_value = 0.0;  // P(χ²_dof >= chi2); meaningful for weighted fits
  bool errors_underestimated = false;  // weighted fit with p-value < 0.01
  double r2 = 0.0;          // 1 - Σ w (y-model)² / Σ w (y-ȳ_w)², w = 1/σ²
  double aic = 0.0;         // weighted: χ² + 2 n_free; unweighted: n ln(SSR/n) + 2 n_free
  double aicc = 0.0;        // AIC + 2k(k+1)/(n-k-1)
  std::string loss;         // "none", "huber(1.345)", ...
  std::vector<FitResidualPoint> residuals;
  // Width-type laws with y0 fixed to the mean of the wide hoppers.
  std::string y0_mode = "fitted";  // "fitted" or "wide_mean"
  int n_wide = 0;
  double wide_min_mm = 0.0;
  bool y0_sigma_propagated = false;  // σ of the wide mean added to the others' covariance

  const FitParameter& Parameter(const std::string& name) const;
};

// JSON of the report (without provenance; the app adds it). NaN is written as null.
nlohmann::json ToJson(const FitReport& report);

}  // namespace hopper::fit
