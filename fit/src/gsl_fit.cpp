// GSL nonlinear least squares on the same problems as FitLaw, as an independent cross-check
// (fit/gsl_fit.hpp). Levenberg–Marquardt trust region with a central-difference Jacobian.
#include "fit/gsl_fit.hpp"

#include <gsl/gsl_blas.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_matrix.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_vector.h>

#include <cmath>
#include <vector>

namespace hopper::fit {

namespace {

struct Context {
  const FitData* data;
  const FitOptions* options;
  std::array<double, 3> full;
  std::vector<int> free_index;  // law index of each free parameter
};

int Residuals(const gsl_vector* x, void* params, gsl_vector* f) {
  auto* ctx = static_cast<Context*>(params);
  std::array<double, 3> p = ctx->full;
  for (std::size_t j = 0; j < ctx->free_index.size(); ++j) p[ctx->free_index[j]] = gsl_vector_get(x, j);
  const FitData& d = *ctx->data;
  for (int i = 0; i < d.size(); ++i) {
    double model = 0;
    if (!EvaluateLaw(ctx->options->law, p, d.x[i], d.Grain(i), ctx->options->g_star_m_s2, &model)) return GSL_EDOM;
    const double sigma = d.weighted() ? d.sigma[i] : 1.0;
    gsl_vector_set(f, i, (model - d.y[i]) / sigma);
  }
  return GSL_SUCCESS;
}

}  // namespace

GslFitResult FitLawWithGsl(const FitData& data, const FitOptions& options, const std::array<double, 3>& start) {
  GslFitResult result;
  Context ctx{&data, &options, start, {}};
  const bool saturating = options.law == Law::kWidth || options.law == Law::kVelocity || options.law == Law::kHeight;
  for (int j = 0; j < 3; ++j) {
    const bool fixed = (options.law == Law::kBeverloo && j == 2 && !options.free_exponent) ||
                       (saturating && j == 0 && options.y0_mode == Y0Mode::kWideMean);
    if (!fixed) ctx.free_index.push_back(j);
  }
  if (options.law == Law::kBeverloo && !options.free_exponent) ctx.full[2] = options.exponent;
  if (saturating && options.y0_mode == Y0Mode::kWideMean) {
    double sigma;
    int count;
    ctx.full[0] = WideMean(data, options.wide_min_mm, &sigma, &count);
  }
  const std::size_t n = data.size(), p = ctx.free_index.size();

  gsl_error_handler_t* previous_handler = gsl_set_error_handler_off();  // statuses are returned, not aborted on
  gsl_multifit_nlinear_fdf fdf;
  fdf.f = Residuals;
  fdf.df = nullptr;  // finite differences: independent of Ceres' automatic derivatives
  fdf.fvv = nullptr;
  fdf.n = n;
  fdf.p = p;
  fdf.params = &ctx;
  gsl_multifit_nlinear_parameters params = gsl_multifit_nlinear_default_parameters();
  params.trs = gsl_multifit_nlinear_trs_lm;
  params.fdtype = GSL_MULTIFIT_NLINEAR_CTRDIFF;
  gsl_multifit_nlinear_workspace* w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &params, n, p);
  gsl_vector* x0 = gsl_vector_alloc(p);
  for (std::size_t j = 0; j < p; ++j) gsl_vector_set(x0, j, ctx.full[ctx.free_index[j]]);
  int status = gsl_multifit_nlinear_init(x0, &fdf, w);
  int info = 0;
  if (status == GSL_SUCCESS) status = gsl_multifit_nlinear_driver(1000, 1e-14, 1e-14, 1e-14, nullptr, nullptr, &info, w);
  result.converged = status == GSL_SUCCESS;
  result.message = gsl_strerror(status);
  result.iterations = static_cast<int>(gsl_multifit_nlinear_niter(w));

  const gsl_vector* x = gsl_multifit_nlinear_position(w);
  const gsl_vector* f = gsl_multifit_nlinear_residual(w);
  gsl_blas_ddot(f, f, &result.chi2);
  result.parameters = ctx.full;
  result.sigma = {0.0, 0.0, 0.0};
  for (std::size_t j = 0; j < p; ++j) result.parameters[ctx.free_index[j]] = gsl_vector_get(x, j);
  gsl_matrix* covar = gsl_matrix_alloc(p, p);
  const gsl_matrix* jac = gsl_multifit_nlinear_jac(w);
  gsl_multifit_nlinear_covar(jac, 0.0, covar);
  const double scale = data.weighted() ? 1.0 : result.chi2 / (static_cast<double>(n) - p);
  for (std::size_t j = 0; j < p; ++j) result.sigma[ctx.free_index[j]] = std::sqrt(scale * gsl_matrix_get(covar, j, j));

  gsl_matrix_free(covar);
  gsl_vector_free(x0);
  gsl_multifit_nlinear_free(w);
  gsl_set_error_handler(previous_handler);
  return result;
}

}  // namespace hopper::fit
