// Posterior of the calibration parameters on the surrogate: maximum (Ceres), Laplace covariance,
// Metropolis samples. Equations in fit/calibration_posterior.hpp.
#include "fit/calibration_posterior.hpp"

#include <ceres/ceres.h>
#include <gsl/gsl_cdf.h>
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

namespace hopper::fit {

namespace {

constexpr double kNegInf = -std::numeric_limits<double>::infinity();

struct ResidualFunctor {
  const Posterior* posterior;
  bool operator()(double const* const* parameters, double* residuals) const {
    return posterior->Residuals(parameters[0], residuals);
  }
};

}  // namespace

Posterior::Posterior(const GpSurrogate& gp, std::vector<double> w_lab, bool with_width, Eigen::VectorXd y_lab,
                     Eigen::MatrixXd cov_lab, int n_params)
    : gp_(gp), w_lab_(std::move(w_lab)), with_width_(with_width), y_lab_(std::move(y_lab)),
      cov_lab_(std::move(cov_lab)), n_params_(n_params) {
  Eigen::LLT<Eigen::MatrixXd> llt(cov_lab_);
  const Eigen::MatrixXd l = llt.matrixL();
  for (int i = 0; i < l.rows(); ++i) logdet_lab_ += 2.0 * std::log(l(i, i));
}

Eigen::MatrixXd Posterior::Inputs(const Eigen::VectorXd& u) const {
  const int k = static_cast<int>(y_lab_.size());
  Eigen::MatrixXd x(k, n_params_ + (with_width_ ? 1 : 0));
  for (int i = 0; i < k; ++i) {
    x.row(i).head(n_params_) = u.transpose();
    if (with_width_) x(i, n_params_) = w_lab_[i];
  }
  return x;
}

void Posterior::Predict(const Eigen::VectorXd& u, Eigen::VectorXd* mean, Eigen::MatrixXd* cov) const {
  gp_.Predict(Inputs(u), mean, cov);
}

bool Posterior::Residuals(const double* u, double* residuals) const {
  const Eigen::Map<const Eigen::VectorXd> uv(u, n_params_);
  Eigen::VectorXd mean;
  Eigen::MatrixXd cov;
  Predict(uv, &mean, &cov);
  const Eigen::MatrixXd c = cov_lab_ + cov;
  Eigen::LLT<Eigen::MatrixXd> llt(c);
  if (llt.info() != Eigen::Success) return false;
  const Eigen::VectorXd white = llt.matrixL().solve(y_lab_ - mean);
  const Eigen::MatrixXd l = llt.matrixL();
  double logdet = 0.0;
  for (int i = 0; i < l.rows(); ++i) logdet += 2.0 * std::log(l(i, i));
  const int k = static_cast<int>(y_lab_.size());
  for (int i = 0; i < k; ++i) residuals[i] = white(i);
  residuals[k] = std::sqrt(std::max(logdet - logdet_lab_, 0.0) + 1e-12);
  for (int i = 0; i <= k; ++i)
    if (!std::isfinite(residuals[i])) return false;
  return true;
}

double Posterior::LogPosterior(const Eigen::VectorXd& u, double* chi2) const {
  for (int j = 0; j < n_params_; ++j)
    if (!(u(j) >= 0.0 && u(j) <= 1.0)) return kNegInf;
  std::vector<double> r(n_residuals());
  if (!Residuals(u.data(), r.data())) return kNegInf;
  double sum = 0.0, c2 = 0.0;
  for (int i = 0; i < n_residuals(); ++i) {
    sum += r[i] * r[i];
    if (i + 1 < n_residuals()) c2 += r[i] * r[i];
  }
  if (chi2 != nullptr) *chi2 = c2;
  return -0.5 * sum;
}

double Posterior::SurrogateRatio(const Eigen::VectorXd& u) const {
  Eigen::VectorXd mean;
  Eigen::MatrixXd cov;
  Predict(u, &mean, &cov);
  double ratio = 0.0;
  for (int i = 0; i < cov.rows(); ++i) ratio = std::max(ratio, cov(i, i) / cov_lab_(i, i));
  return ratio;
}

PosteriorMaximum Posterior::Maximise(const std::vector<std::vector<double>>& starts) const {
  PosteriorMaximum best;
  best.log_posterior = kNegInf;
  best.u = Eigen::VectorXd::Constant(n_params_, 0.5);
  for (const auto& s : starts) {
    const Eigen::VectorXd u = Eigen::Map<const Eigen::VectorXd>(s.data(), n_params_);
    const double lp = LogPosterior(u);
    if (lp > best.log_posterior) {
      best.log_posterior = lp;
      best.u = u;
    }
  }
  std::vector<double> p(best.u.data(), best.u.data() + n_params_);
  ceres::Problem problem;
  auto* cost = new ceres::DynamicNumericDiffCostFunction<ResidualFunctor, ceres::CENTRAL>(
      new ResidualFunctor{this});
  cost->AddParameterBlock(n_params_);
  cost->SetNumResiduals(n_residuals());
  problem.AddResidualBlock(cost, nullptr, p.data());
  for (int j = 0; j < n_params_; ++j) {
    problem.SetParameterLowerBound(p.data(), j, 0.0);
    problem.SetParameterUpperBound(p.data(), j, 1.0);
  }
  ceres::Solver::Options options;
  options.max_num_iterations = 200;
  options.function_tolerance = 1e-12;
  options.parameter_tolerance = 1e-10;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  const Eigen::VectorXd u = Eigen::Map<const Eigen::VectorXd>(p.data(), n_params_);
  double chi2 = 0.0;
  const double lp = LogPosterior(u, &chi2);
  if (lp >= best.log_posterior) {
    best.u = u;
    best.log_posterior = lp;
  }
  LogPosterior(best.u, &best.chi2);
  best.converged = summary.IsSolutionUsable();
  return best;
}

double Posterior::NegLogPosteriorUnbounded(const Eigen::VectorXd& u) const {
  std::vector<double> r(n_residuals());
  if (!Residuals(u.data(), r.data())) return std::numeric_limits<double>::infinity();
  double sum = 0.0;
  for (double x : r) sum += x * x;
  return 0.5 * sum;
}

namespace {

// Gauss–Newton JᵀJ of the residuals at u (central differences, one-sided at a bound).
Eigen::MatrixXd GaussNewtonHessian(const Posterior& post, const Eigen::VectorXd& u) {
  const int k = post.n_residuals(), p = post.n_params();
  Eigen::MatrixXd jac(k, p);
  std::vector<double> rp(k), rm(k);
  for (int j = 0; j < p; ++j) {
    const double h = 1e-4;
    Eigen::VectorXd up = u, um = u;
    up(j) = std::min(1.0, u(j) + h);
    um(j) = std::max(0.0, u(j) - h);
    const bool ok = post.Residuals(up.data(), rp.data()) && post.Residuals(um.data(), rm.data());
    for (int i = 0; i < k; ++i) jac(i, j) = ok ? (rp[i] - rm[i]) / (up(j) - um(j)) : 0.0;
  }
  return jac.transpose() * jac;
}

// Full Hessian of −ln p at u by central differences (step h in scaled units, beyond the bounds
// where needed); false when a value is not finite.
bool FullHessian(const Posterior& post, const Eigen::VectorXd& u, Eigen::MatrixXd* hessian) {
  const int p = post.n_params();
  constexpr double h = 1e-3;
  const double f0 = post.NegLogPosteriorUnbounded(u);
  auto f = [&](int a, double da, int b, double db) {
    Eigen::VectorXd x = u;
    x(a) += da;
    x(b) += db;
    return post.NegLogPosteriorUnbounded(x);
  };
  hessian->resize(p, p);
  for (int a = 0; a < p; ++a) {
    (*hessian)(a, a) = (f(a, h, a, 0) - 2 * f0 + f(a, -h, a, 0)) / (h * h);
    for (int b = 0; b < a; ++b)
      (*hessian)(a, b) = (*hessian)(b, a) = (f(a, h, b, h) - f(a, h, b, -h) - f(a, -h, b, h) + f(a, -h, b, -h)) / (4 * h * h);
  }
  return std::isfinite(f0) && hessian->allFinite();
}

// A draw of N(mu, s²) truncated to [lo, hi] by inversion (upper tail through Q for precision).
double TruncatedNormal(double mu, double s, double lo, double hi, gsl_rng* rng) {
  if (!(hi > lo)) return lo;
  if (!(s > 0) || !std::isfinite(s)) return std::clamp(mu, lo, hi);
  const double a = (lo - mu) / s, b = (hi - mu) / s, v = gsl_rng_uniform_pos(rng);
  double z = 0.0;
  if (a > 0) {
    const double qa = gsl_cdf_ugaussian_Q(a), qb = gsl_cdf_ugaussian_Q(b);
    if (!(qa > qb)) return lo;
    z = gsl_cdf_ugaussian_Qinv(qa - v * (qa - qb));
  } else {
    const double pa = gsl_cdf_ugaussian_P(a), pb = gsl_cdf_ugaussian_P(b);
    if (!(pb > pa)) return hi;
    z = gsl_cdf_ugaussian_Pinv(pa + v * (pb - pa));
  }
  return std::isfinite(z) ? std::clamp(mu + s * z, lo, hi) : std::clamp(mu, lo, hi);
}

}  // namespace

Eigen::VectorXd TruncatedGaussianSd(const Eigen::VectorXd& mean, const Eigen::MatrixXd& precision, int samples,
                                    std::uint64_t seed) {
  const int p = static_cast<int>(mean.size());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (precision + precision.transpose()));
  Eigen::VectorXd ev = eig.eigenvalues();
  const double floor = std::max(1e-10 * ev.maxCoeff(), 1e-12);
  for (int j = 0; j < p; ++j) ev(j) = std::isfinite(ev(j)) ? std::max(ev(j), floor) : floor;
  const Eigen::MatrixXd prec = eig.eigenvectors() * ev.asDiagonal() * eig.eigenvectors().transpose();
  std::vector<Eigen::VectorXd> directions;
  for (int j = 0; j < p; ++j) directions.push_back(Eigen::VectorXd::Unit(p, j));
  for (int j = 0; j < p; ++j) directions.push_back(eig.eigenvectors().col(j));
  std::unique_ptr<gsl_rng, decltype(&gsl_rng_free)> rng(gsl_rng_alloc(gsl_rng_mt19937), &gsl_rng_free);
  gsl_rng_set(rng.get(), static_cast<unsigned long>(seed));
  Eigen::VectorXd u = mean.cwiseMax(0.0).cwiseMin(1.0);
  const int burn = std::max(10, samples / 10);
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(p), sum2 = Eigen::VectorXd::Zero(p);
  for (int sweep = 0; sweep < burn + samples; ++sweep) {
    for (const Eigen::VectorXd& d : directions) {
      // Along u + t d the Gaussian is N(t0, 1/a); the box allows t ∈ [lo, hi].
      const double a = d.dot(prec * d);
      const double t0 = -d.dot(prec * (u - mean)) / a;
      double lo = -std::numeric_limits<double>::infinity(), hi = std::numeric_limits<double>::infinity();
      for (int j = 0; j < p; ++j) {
        if (std::abs(d(j)) < 1e-14) continue;
        const double t1 = (0.0 - u(j)) / d(j), t2 = (1.0 - u(j)) / d(j);
        lo = std::max(lo, std::min(t1, t2));
        hi = std::min(hi, std::max(t1, t2));
      }
      u += TruncatedNormal(t0, 1.0 / std::sqrt(a), lo, hi, rng.get()) * d;
      u = u.cwiseMax(0.0).cwiseMin(1.0);
    }
    if (sweep >= burn) {
      sum += u;
      sum2 += u.cwiseProduct(u);
    }
  }
  const Eigen::VectorXd m = sum / samples;
  return (sum2 / samples - m.cwiseProduct(m)).cwiseMax(0.0).cwiseSqrt() *
         std::sqrt(static_cast<double>(samples) / std::max(1, samples - 1));
}

Laplace Posterior::LaplaceAt(const Eigen::VectorXd& u, std::uint64_t seed) const {
  Laplace l;
  l.full_hessian = FullHessian(*this, u, &l.hessian);
  if (!l.full_hessian) l.hessian = GaussNewtonHessian(*this, u);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(l.hessian);
  l.eigenvalues = eig.eigenvalues();
  l.eigenvectors = eig.eigenvectors();
  const double largest = std::max(l.eigenvalues.maxCoeff(), 1e-300);
  Eigen::VectorXd inv(n_params_);
  for (int j = 0; j < n_params_; ++j) {
    const bool keep = l.eigenvalues(j) > 1e-10 * largest;
    if (!keep) l.full_rank = false;
    inv(j) = 1.0 / std::max(l.eigenvalues(j), 1e-10 * largest);
  }
  l.covariance = l.eigenvectors * inv.asDiagonal() * l.eigenvectors.transpose();
  l.sd_in_bounds = TruncatedGaussianSd(u, l.hessian, 4000, seed);
  return l;
}

Eigen::MatrixXd Posterior::Sample(const Eigen::VectorXd& u0, const Eigen::MatrixXd& proposal_cov, int samples,
                                  std::uint64_t seed, double* acceptance) const {
  const int p = n_params_;
  // Regularised proposal: eigenvalues clamped to [1e-8, 0.1] (scaled units), times 2.38²/p.
  auto regularise = [p](const Eigen::MatrixXd& cov) {
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
    Eigen::VectorXd ev = eig.eigenvalues();
    for (int j = 0; j < p; ++j) ev(j) = std::isfinite(ev(j)) ? std::clamp(ev(j), 1e-8, 0.1) : 0.01;
    Eigen::MatrixXd c = eig.eigenvectors() * ev.asDiagonal() * eig.eigenvectors().transpose();
    c *= 2.38 * 2.38 / p;
    return Eigen::MatrixXd(c.llt().matrixL());
  };
  Eigen::MatrixXd chol = regularise(proposal_cov.allFinite() ? proposal_cov : Eigen::MatrixXd::Identity(p, p) * 0.01);
  std::unique_ptr<gsl_rng, decltype(&gsl_rng_free)> rng(gsl_rng_alloc(gsl_rng_mt19937), &gsl_rng_free);
  gsl_rng_set(rng.get(), static_cast<unsigned long>(seed));
  Eigen::VectorXd u = u0;
  double lp = LogPosterior(u);
  const int burn = samples;
  Eigen::MatrixXd out(samples, p);
  Eigen::MatrixXd burn_samples(burn / 2, p);
  int accepted = 0;
  for (int step = 0; step < burn + samples; ++step) {
    if (step == burn / 2 && burn / 2 > 4 * p) {  // adapt once from the first half of the burn-in
      const Eigen::RowVectorXd mean = burn_samples.colwise().mean();
      const Eigen::MatrixXd centred = burn_samples.rowwise() - mean;
      const Eigen::MatrixXd cov = centred.transpose() * centred / (burn_samples.rows() - 1);
      if (cov.allFinite() && cov.trace() > 0) chol = regularise(cov);
    }
    Eigen::VectorXd z(p);
    for (int j = 0; j < p; ++j) z(j) = gsl_ran_gaussian(rng.get(), 1.0);
    const Eigen::VectorXd proposal = u + chol * z;
    const double lp_new = LogPosterior(proposal);
    const bool accept = lp_new > kNegInf && std::log(gsl_rng_uniform_pos(rng.get())) < lp_new - lp;
    if (accept) {
      u = proposal;
      lp = lp_new;
    }
    if (step < burn / 2) burn_samples.row(step) = u.transpose();
    if (step >= burn) {
      out.row(step - burn) = u.transpose();
      if (accept) ++accepted;
    }
  }
  if (acceptance != nullptr) *acceptance = samples > 0 ? static_cast<double>(accepted) / samples : 0.0;
  return out;
}

}  // namespace hopper::fit
