// The surrogate of the calibration loop (docs/calibration.md): Gaussian-process regression of
// y = ln Q over the scaled inputs x = (u_1 .. u_p, w), where u_j = (θ_j − min_j)/(max_j − min_j)
// and w = (W_B − W_min)/(W_max − W_min), so that every input lies in [0, 1].
//
//   y(x) = h(x)ᵀβ + f(x),  h(x) = (1, x_1, .., x_m, and x_a x_b for a ≤ b < q)  (a trend,
//   "universal kriging": linear in every input, quadratic in the first q, the parameters),
//   f ~ GP(0, k),  k(x, x') = s_f² exp(−½ Σ_j (x_j − x'_j)² / ℓ_j²),
//   observation noise per run: σ_i² + s_n², σ_i = σ_Q,i / Q_i (the run's own standard error of
//   ln Q) and s_n a fitted extra scatter (the runs' σ_Q are themselves estimates).
//
// The hyperparameters (ℓ_1..ℓ_m, s_f, s_n) maximise the restricted marginal likelihood
//   −ln L = ½ rᵀK⁻¹r + ½ ln|K| + ½ ln|HᵀK⁻¹H|,  r = y − Hβ̂,  β̂ = (HᵀK⁻¹H)⁻¹HᵀK⁻¹y
// (GSL Nelder–Mead simplex in log space, bounded; ℓ_j ≤ 1, the range of the inputs). The prediction at points X* has mean
// H*β̂ + K*ᵀK⁻¹r and the full covariance K** − K*ᵀK⁻¹K* + RᵀA⁻¹R with R = H*ᵀ − HᵀK⁻¹K*,
// A = HᵀK⁻¹H: the surrogate's own error, including that of the trend, correlated across W_B.
//
//   hopper::fit::GpSurrogate gp;
//   gp.Fit(x, y, sigma_y);                 // x: n × m, scaled to [0, 1]
//   Eigen::VectorXd mean; Eigen::MatrixXd cov;
//   gp.Predict(x_star, &mean, &cov);       // x_star: q × m
#pragma once

#include <Eigen/Core>
#include <Eigen/Cholesky>

#include <string>
#include <vector>

namespace hopper::fit {

struct GpHyperparameters {
  std::vector<double> length;  // ℓ_j per input (scaled units)
  double signal_sd = 0.0;      // s_f (units of ln Q)
  double extra_noise_sd = 0.0; // s_n (units of ln Q)
};

class GpSurrogate {
 public:
  // Inputs 0..q-1 (the parameters) get quadratic trend terms (0: a linear trend). Call before Fit.
  void set_quadratic_inputs(int q) { quadratic_inputs_ = q; }
  int basis_size(int m) const { return 1 + m + quadratic_inputs_ * (quadratic_inputs_ + 1) / 2; }
  // Fits the hyperparameters and conditions on the data. Needs n > basis size + 1 points.
  // Returns false (with *why) when the data are too few or the linear algebra fails.
  bool Fit(const Eigen::MatrixXd& x, const Eigen::VectorXd& y, const Eigen::VectorXd& sigma_y, std::string* why);
  // Conditions on the data with given hyperparameters (no optimisation).
  bool Condition(const Eigen::MatrixXd& x, const Eigen::VectorXd& y, const Eigen::VectorXd& sigma_y,
                 const GpHyperparameters& hyper, std::string* why);
  void Predict(const Eigen::MatrixXd& x_star, Eigen::VectorXd* mean, Eigen::MatrixXd* cov) const;
  // −ln L (restricted) of the data for given hyperparameters; +inf when not computable.
  double NegativeLogLikelihood(const GpHyperparameters& hyper) const;

  const GpHyperparameters& hyper() const { return hyper_; }
  const Eigen::VectorXd& trend() const { return beta_; }        // β̂: (1, x_1, .., x_m, x_0², x_0 x_1, ..)
  const Eigen::VectorXd& weights() const { return alpha_; }     // K⁻¹ r
  const Eigen::MatrixXd& inputs() const { return x_; }
  double negative_log_likelihood() const { return nll_; }
  int size() const { return static_cast<int>(x_.rows()); }
  double loo_z2() const { return loo_z2_; }  // mean square of the runs' leave-one-out z (about 1)

 private:
  Eigen::MatrixXd Kernel(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, const GpHyperparameters& h) const;
  Eigen::MatrixXd Basis(const Eigen::MatrixXd& a) const;

  Eigen::MatrixXd x_;
  Eigen::VectorXd y_, sigma_;
  GpHyperparameters hyper_;
  Eigen::LLT<Eigen::MatrixXd> k_llt_;  // K = kernel + noise
  Eigen::LLT<Eigen::MatrixXd> a_llt_;  // A = Hᵀ K⁻¹ H
  Eigen::MatrixXd kinv_h_;             // K⁻¹ H
  Eigen::VectorXd beta_, alpha_;
  double nll_ = 0.0;
  double loo_z2_ = 1.0;
  int quadratic_inputs_ = 0;
};

}  // namespace hopper::fit
