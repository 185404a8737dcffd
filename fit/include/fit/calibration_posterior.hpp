// The posterior of the calibration parameters on the surrogate (docs/calibration.md):
// θ scaled to u ∈ [0, 1]^p, uniform prior inside the bounds,
//   −2 ln p(u) = rᵀC⁻¹r + ln|C| + const,  r = y_lab − μ(u),  C = Σ_lab + Σ_sur(u),
// with y = ln Q at the lab widths, μ and Σ_sur the surrogate's predictive mean and covariance.
// The maximum is found with Ceres (bounded, residuals L_C⁻¹r and √(ln|C| − ln|Σ_lab|), whose
// squares sum to −2 ln p + const). The Laplace approximation is the Gaussian at the maximum with
// precision H = the full Hessian of −ln p (central differences of ½ Σ residuals², step 10⁻³ in
// scaled units), times the uniform prior: its standard deviations are those of that Gaussian
// truncated to the bounds (exact Gibbs sampling along the Hessian's axes and the coordinates).
// Not the Gauss–Newton JᵀJ: the misfit at the maximum is not small (χ² ~ number of lab widths)
// and C depends on θ, so the neglected Σ r ∇²r and the curvature of ln|C| are of the order of
// JᵀJ itself (on the twin experiment JᵀJ was nearly singular where H is not, and the Laplace σ
// came out 20 times the posterior's). Metropolis samples (GSL's MT19937, seeded) give the full
// posterior.
//
//   hopper::fit::Posterior post(gp, lab_inputs_w, y_lab, cov_lab, n_params);
//   hopper::fit::PosteriorMaximum m = post.Maximise(start_points);
//   hopper::fit::Laplace l = post.LaplaceAt(m.u);
//   Eigen::MatrixXd samples = post.Sample(m.u, l.covariance, 4000, seed, &acceptance);
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

#include "fit/calibration_surrogate.hpp"

namespace hopper::fit {

struct PosteriorMaximum {
  Eigen::VectorXd u;
  double log_posterior = 0.0;  // ln p up to a constant: −½ (χ² + ln|C|/|Σ_lab|)
  double chi2 = 0.0;           // rᵀC⁻¹r
  bool converged = false;
};

struct Laplace {
  Eigen::MatrixXd hessian;     // of −ln p at the maximum (scaled units); JᵀJ if not computable
  Eigen::MatrixXd covariance;  // its inverse, eigenvalues floored at 1e-10 of the largest (unbounded Gaussian)
  Eigen::VectorXd eigenvalues; // of the Hessian, ascending (may be ≤ 0 along a flat or non-concave direction)
  Eigen::MatrixXd eigenvectors;
  Eigen::VectorXd sd_in_bounds;  // sd of the Gaussian truncated to [0, 1]^p (the Laplace posterior)
  bool full_rank = true;       // every eigenvalue above 1e-10 of the largest
  bool full_hessian = true;    // false: Gauss–Newton fallback (the Hessian was not computable)
};

// Standard deviations of N(mean, precision⁻¹) truncated to [0, 1]^p, from `samples` sweeps of
// exact Gibbs updates along the coordinates and the precision's eigenvectors (seeded; the
// eigen-directions cross a ridge or a flat direction in one step). Needs no model evaluation.
Eigen::VectorXd TruncatedGaussianSd(const Eigen::VectorXd& mean, const Eigen::MatrixXd& precision, int samples,
                                    std::uint64_t seed);

class Posterior {
 public:
  // `w_lab`: scaled width of each lab point (ignored when the surrogate has no width input,
  // `with_width` false); y_lab = ln Q_lab; cov_lab its covariance.
  Posterior(const GpSurrogate& gp, std::vector<double> w_lab, bool with_width, Eigen::VectorXd y_lab,
            Eigen::MatrixXd cov_lab, int n_params);

  int n_params() const { return n_params_; }
  // Surrogate mean and covariance of ln Q at the lab widths for scaled parameters u.
  void Predict(const Eigen::VectorXd& u, Eigen::VectorXd* mean, Eigen::MatrixXd* cov) const;
  // ln p(u) up to a constant (−inf outside [0, 1]^p); optional χ² part.
  double LogPosterior(const Eigen::VectorXd& u, double* chi2 = nullptr) const;
  // Residuals whose squared sum is −2 ln p + const (size n_lab + 1); false if not computable.
  bool Residuals(const double* u, double* residuals) const;
  // −ln p(u) + const = ½ Σ residuals², ignoring the bounds (the surrogate is defined beyond
  // them); +inf when not computable.
  double NegLogPosteriorUnbounded(const Eigen::VectorXd& u) const;
  int n_residuals() const { return static_cast<int>(y_lab_.size()) + 1; }

  // Best of `starts` (scaled points), then Ceres within [0, 1]^p from it.
  PosteriorMaximum Maximise(const std::vector<std::vector<double>>& starts) const;
  // Laplace approximation at u (the maximum); `seed` for the truncated-Gaussian sd.
  Laplace LaplaceAt(const Eigen::VectorXd& u, std::uint64_t seed = 1) const;
  // Random-walk Metropolis from u0 with a proposal from `proposal_cov` (regularised, adapted once
  // from the first half of the burn-in); `samples` kept after as many burn-in steps.
  Eigen::MatrixXd Sample(const Eigen::VectorXd& u0, const Eigen::MatrixXd& proposal_cov, int samples,
                         std::uint64_t seed, double* acceptance) const;
  // Max over lab widths of Σ_sur,kk / Σ_lab,kk at u.
  double SurrogateRatio(const Eigen::VectorXd& u) const;

 private:
  Eigen::MatrixXd Inputs(const Eigen::VectorXd& u) const;

  const GpSurrogate& gp_;
  std::vector<double> w_lab_;
  bool with_width_;
  Eigen::VectorXd y_lab_;
  Eigen::MatrixXd cov_lab_;
  double logdet_lab_ = 0.0;
  int n_params_;
};

}  // namespace hopper::fit
