// An independent second method for the fits of fit/fit_law.hpp: GSL's nonlinear least squares
// (gsl_multifit_nlinear, Levenberg–Marquardt trust region, finite-difference Jacobian) on the
// same weighted residuals (model - y)/σ, with the same fixed parameters and starting values but
// no bounds (use it on problems whose minimum is interior). The covariance is GSL's
// (JᵀJ)⁻¹ from gsl_multifit_nlinear_covar, scaled by χ²/dof for unweighted data as FitLaw does.
// Tests require agreement with Ceres to 1e-6 relative in the parameters.
//
//   hopper::fit::GslFitResult g = hopper::fit::FitLawWithGsl(data, options, start);
//   if (g.converged) compare(g.parameters, report.parameters);
#pragma once

#include <array>
#include <string>

#include "fit/fit_law.hpp"

namespace hopper::fit {

struct GslFitResult {
  bool converged = false;
  std::string message;              // GSL status text
  int iterations = 0;
  std::array<double, 3> parameters{};  // law order; fixed ones as given
  std::array<double, 3> sigma{};       // 0 for fixed parameters
  double chi2 = 0.0;
};

// `start` in the law's order (typically StartingValues()); fixed parameters follow `options`
// (Beverloo n unless free_exponent; y0 when y0_mode is kWideMean, from WideMean()).
GslFitResult FitLawWithGsl(const FitData& data, const FitOptions& options, const std::array<double, 3>& start);

}  // namespace hopper::fit
