// Gaussian-process surrogate of ln Q over scaled (θ, W_B); equations in fit/calibration_surrogate.hpp.
#include "fit/calibration_surrogate.hpp"

#include <gsl/gsl_multimin.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace hopper::fit {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// Bounds of the hyperparameters (scaled inputs in [0, 1]; y = ln Q).
// Tried and not adopted: bounding the length scales by the range of the scaled inputs (ℓ ≤ 1)
// makes μ_p's stated error honest on the analytic twin (RMS z 1.39 → 1.08 over 40 repetitions)
// but costs the accuracy of near-noiseless and width-law targets (tests/fit/calibration_test.cpp
// IdentityCheck… and WidthFitTarget… fail with it; docs/calibration.md).
constexpr double kMinLength = 0.05, kMaxLength = 20.0;
constexpr double kMinSignal = 1e-4, kMaxSignal = 10.0;
constexpr double kMinExtra = 1e-5, kMaxExtra = 1.0;

// Packs hyperparameters as logs: (ln ℓ_1..m, ln s_f, ln s_n).
std::vector<double> Pack(const GpHyperparameters& h) {
  std::vector<double> v;
  for (double l : h.length) v.push_back(std::log(l));
  v.push_back(std::log(h.signal_sd));
  v.push_back(std::log(h.extra_noise_sd));
  return v;
}

// Unpacks; returns false outside the bounds.
bool Unpack(const double* v, int m, GpHyperparameters* h) {
  h->length.resize(m);
  for (int j = 0; j < m; ++j) {
    h->length[j] = std::exp(v[j]);
    if (!(h->length[j] >= kMinLength && h->length[j] <= kMaxLength)) return false;
  }
  h->signal_sd = std::exp(v[m]);
  h->extra_noise_sd = std::exp(v[m + 1]);
  return h->signal_sd >= kMinSignal && h->signal_sd <= kMaxSignal && h->extra_noise_sd >= kMinExtra &&
         h->extra_noise_sd <= kMaxExtra;
}

struct NllContext {
  const GpSurrogate* gp;
  int m;
};

double NllForSimplex(const gsl_vector* v, void* params) {
  const auto* c = static_cast<const NllContext*>(params);
  GpHyperparameters h;
  if (!Unpack(v->data, c->m, &h)) return 1e300;
  const double nll = c->gp->NegativeLogLikelihood(h);
  return std::isfinite(nll) ? nll : 1e300;
}

}  // namespace

Eigen::MatrixXd GpSurrogate::Kernel(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                                    const GpHyperparameters& h) const {
  Eigen::MatrixXd k(a.rows(), b.rows());
  const double s2 = h.signal_sd * h.signal_sd;
  for (int i = 0; i < a.rows(); ++i)
    for (int j = 0; j < b.rows(); ++j) {
      double d2 = 0.0;
      for (int c = 0; c < a.cols(); ++c) {
        const double t = (a(i, c) - b(j, c)) / h.length[c];
        d2 += t * t;
      }
      k(i, j) = s2 * std::exp(-0.5 * d2);
    }
  return k;
}

Eigen::MatrixXd GpSurrogate::Basis(const Eigen::MatrixXd& a) const {
  const int m = static_cast<int>(a.cols());
  Eigen::MatrixXd h(a.rows(), basis_size(m));
  h.col(0).setOnes();
  h.middleCols(1, m) = a;
  int c = 1 + m;
  for (int i = 0; i < quadratic_inputs_; ++i)
    for (int j = i; j < quadratic_inputs_; ++j) h.col(c++) = a.col(i).cwiseProduct(a.col(j));
  return h;
}

double GpSurrogate::NegativeLogLikelihood(const GpHyperparameters& hyper) const {
  const int n = static_cast<int>(x_.rows());
  Eigen::MatrixXd k = Kernel(x_, x_, hyper);
  for (int i = 0; i < n; ++i) k(i, i) += sigma_(i) * sigma_(i) + hyper.extra_noise_sd * hyper.extra_noise_sd;
  Eigen::LLT<Eigen::MatrixXd> llt(k);
  if (llt.info() != Eigen::Success) return kInf;
  const Eigen::MatrixXd h = Basis(x_);
  const Eigen::MatrixXd kinv_h = llt.solve(h);
  const Eigen::MatrixXd a = h.transpose() * kinv_h;
  Eigen::LLT<Eigen::MatrixXd> a_llt(a);
  if (a_llt.info() != Eigen::Success) return kInf;
  const Eigen::VectorXd beta = a_llt.solve(kinv_h.transpose() * y_);
  const Eigen::VectorXd r = y_ - h * beta;
  const double quad = r.dot(llt.solve(r));
  double logdet = 0.0;
  const Eigen::MatrixXd lk = llt.matrixL();
  for (int i = 0; i < n; ++i) logdet += 2.0 * std::log(lk(i, i));
  const Eigen::MatrixXd la = a_llt.matrixL();
  for (int i = 0; i < la.rows(); ++i) logdet += 2.0 * std::log(la(i, i));
  const double nll = 0.5 * quad + 0.5 * logdet;
  return std::isfinite(nll) ? nll : kInf;
}

bool GpSurrogate::Condition(const Eigen::MatrixXd& x, const Eigen::VectorXd& y, const Eigen::VectorXd& sigma_y,
                            const GpHyperparameters& hyper, std::string* why) {
  x_ = x;
  y_ = y;
  sigma_ = sigma_y;
  hyper_ = hyper;
  const int n = static_cast<int>(x.rows());
  Eigen::MatrixXd k = Kernel(x_, x_, hyper_);
  for (int i = 0; i < n; ++i) k(i, i) += sigma_(i) * sigma_(i) + hyper_.extra_noise_sd * hyper_.extra_noise_sd;
  k_llt_.compute(k);
  if (k_llt_.info() != Eigen::Success) {
    *why = "the covariance matrix of the runs is not positive definite";
    return false;
  }
  const Eigen::MatrixXd h = Basis(x_);
  kinv_h_ = k_llt_.solve(h);
  a_llt_.compute(h.transpose() * kinv_h_);
  if (a_llt_.info() != Eigen::Success) {
    *why = "the linear trend of the surrogate is not determined by the runs (too few distinct inputs)";
    return false;
  }
  beta_ = a_llt_.solve(kinv_h_.transpose() * y_);
  alpha_ = k_llt_.solve(y_ - h * beta_);
  // Leave-one-out check of the predictive variance (closed form for universal kriging): with
  // P = K⁻¹ − K⁻¹H A⁻¹ HᵀK⁻¹, the prediction of run i from the others misses it by α_i / P_ii
  // with variance 1 / P_ii, so z_i = α_i / √P_ii; their mean square should be about 1 (reported;
  // it cannot see an error of the surrogate much smaller than the runs' noise).
  {
    const Eigen::MatrixXd kinv = k_llt_.solve(Eigen::MatrixXd::Identity(n, n));
    const Eigen::MatrixXd p = kinv - kinv_h_ * a_llt_.solve(kinv_h_.transpose());
    double z2 = 0.0;
    for (int i = 0; i < n; ++i) z2 += p(i, i) > 0.0 ? alpha_(i) * alpha_(i) / p(i, i) : 0.0;
    loo_z2_ = z2 / n;
  }
  nll_ = NegativeLogLikelihood(hyper_);
  return std::isfinite(nll_);
}

bool GpSurrogate::Fit(const Eigen::MatrixXd& x, const Eigen::VectorXd& y, const Eigen::VectorXd& sigma_y,
                      std::string* why) {
  const int n = static_cast<int>(x.rows()), m = static_cast<int>(x.cols());
  if (n < basis_size(m) + 1) {
    *why = "the surrogate needs at least " + std::to_string(basis_size(m) + 1) + " successful runs, has " + std::to_string(n);
    return false;
  }
  x_ = x;
  y_ = y;
  sigma_ = sigma_y;
  // Scale of the signal: scatter of y about its mean.
  const double mean = y.mean();
  const double sd = std::sqrt(std::max((y.array() - mean).square().sum() / std::max(1, n - 1), 1e-8));
  NllContext context{this, m};
  gsl_multimin_function f{&NllForSimplex, static_cast<size_t>(m + 2), &context};
  GpHyperparameters best;
  double best_nll = kInf;
  for (double start_length : {0.5, 2.0}) {  // two starts: a rough and a smooth surface
    GpHyperparameters h;
    h.length.assign(m, start_length);
    h.signal_sd = std::clamp(sd, 2 * kMinSignal, 0.5 * kMaxSignal);
    h.extra_noise_sd = std::clamp(0.1 * sigma_y.mean(), 2 * kMinExtra, 0.5 * kMaxExtra);
    const std::vector<double> start = Pack(h);
    gsl_vector* v = gsl_vector_alloc(m + 2);
    gsl_vector* step = gsl_vector_alloc(m + 2);
    for (int j = 0; j < m + 2; ++j) {
      gsl_vector_set(v, j, start[j]);
      gsl_vector_set(step, j, 0.7);
    }
    gsl_multimin_fminimizer* s = gsl_multimin_fminimizer_alloc(gsl_multimin_fminimizer_nmsimplex2, m + 2);
    gsl_multimin_fminimizer_set(s, &f, v, step);
    for (int it = 0; it < 600; ++it) {
      if (gsl_multimin_fminimizer_iterate(s) != 0) break;
      if (gsl_multimin_test_size(gsl_multimin_fminimizer_size(s), 1e-4) == GSL_SUCCESS) break;
    }
    GpHyperparameters found;
    if (Unpack(s->x->data, m, &found) && s->fval < best_nll) {
      best_nll = s->fval;
      best = found;
    }
    gsl_multimin_fminimizer_free(s);
    gsl_vector_free(step);
    gsl_vector_free(v);
  }
  if (!std::isfinite(best_nll)) {
    *why = "no hyperparameters of the surrogate give a finite likelihood";
    return false;
  }
  return Condition(x, y, sigma_y, best, why);
}

void GpSurrogate::Predict(const Eigen::MatrixXd& x_star, Eigen::VectorXd* mean, Eigen::MatrixXd* cov) const {
  const Eigen::MatrixXd ks = Kernel(x_, x_star, hyper_);  // n × q
  const Eigen::MatrixXd hs = Basis(x_star);               // q × p
  *mean = hs * beta_ + ks.transpose() * alpha_;
  if (cov == nullptr) return;
  const Eigen::MatrixXd kinv_ks = k_llt_.solve(ks);
  const Eigen::MatrixXd r = hs.transpose() - kinv_h_.transpose() * ks;  // p × q
  *cov = Kernel(x_star, x_star, hyper_) - ks.transpose() * kinv_ks + r.transpose() * a_llt_.solve(r);
  *cov = 0.5 * (*cov + cov->transpose());
}

}  // namespace hopper::fit
