// Ceres fits of the flow laws with covariance, goodness of fit and identifiability
// (fit/fit_law.hpp for the method, fit/fit_report.hpp for the uncertainty model and the rule).
#include "fit/fit_law.hpp"

#include <ceres/ceres.h>
#include <fmt/format.h>
#include <gsl/gsl_cdf.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "core/error.hpp"
#include "core/log.hpp"
#include "core/numbers.hpp"

namespace hopper::fit {

namespace {

// Bounds that keep each law evaluable (fit_law.hpp file comment).
constexpr double kMinDecay = 1e-3;           // a2 (mm) and b2 (dimensionless) lower bound
constexpr double kMaxDecay = 1e3;            // and upper bound (beyond it the law is a straight line)
constexpr double kMaxAmplitude = 1e3;        // saturating b1 upper bound (Q(0)/Q0 <= 1001)
constexpr double kBeverlooMinExponent = 0.5;
constexpr double kBeverlooMaxExponent = 5.0;
constexpr double kKMarginFraction = 1e-9;    // k <= (1 - this) min D/d
// Identifiability rule (2), fit_report.hpp: the near-null directions of the scaled Jacobian.
constexpr double kNullSingularRatio = 1e-7;
constexpr double kNullComponent = 0.1;
// Below this reciprocal condition number of JᵀJ the covariance is not computed (Ceres' default).
constexpr double kMinReciprocalCondition = 1e-14;
// A value this close to a bound (relative to max(1, |bound|)) is "at the bound".
constexpr double kAtBoundTolerance = 1e-7;
// Input magnitudes (CheckFitData): refused beyond kMaxMagnitude (and below its inverse).
constexpr double kMaxMagnitude = 1e100;
// A solve that ends at iteration 0 (no step) is "did not move" when max_j |p_j dcost/dp_j| / cost exceeds
// this at its end (a true optimum has a gradient at round-off level).
constexpr double kNoProgressRelativeGradient = 1e-6;
// Grid sizes of the starting-value scans.
constexpr int kStartGridSize = 400;

struct Bounds {
  std::array<double, 3> lower{-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
  std::array<double, 3> upper{HUGE_VAL, HUGE_VAL, HUGE_VAL};
};

bool IsSaturating(Law law) { return law == Law::kWidth || law == Law::kVelocity || law == Law::kHeight; }

double Weight(const FitData& data, int i) { return data.weighted() ? 1.0 / (data.sigma[i] * data.sigma[i]) : 1.0; }
double Sigma(const FitData& data, int i) { return data.weighted() ? data.sigma[i] : 1.0; }

double MaxBeverlooK(const FitData& data) {
  double min_ratio = HUGE_VAL;
  for (int i = 0; i < data.size(); ++i) min_ratio = std::min(min_ratio, data.x[i] / data.Grain(i));
  return min_ratio;
}

Bounds LawBounds(const FitData& data, const FitOptions& options) {
  Bounds b;
  switch (options.law) {
    case Law::kBeverloo:
      b.lower[1] = 0.0;
      b.upper[1] = (1.0 - kKMarginFraction) * MaxBeverlooK(data);
      b.lower[2] = kBeverlooMinExponent;
      b.upper[2] = kBeverlooMaxExponent;
      break;
    case Law::kJanda:
      b.upper[1] = 1.0;  // 1 - a1 exp(-R/a2) > 0 for every R > 0
      b.lower[2] = kMinDecay;
      b.upper[2] = kMaxDecay;
      break;
    default:
      b.lower[1] = -1.0;  // y0 (1 + b1 exp(...)) > 0 for every W_B >= 0
      b.upper[1] = kMaxAmplitude;
      b.lower[2] = kMinDecay;
      b.upper[2] = kMaxDecay;
      break;
  }
  return b;
}

// Which parameters are held constant.
std::array<bool, 3> FixedMask(const FitOptions& options) {
  std::array<bool, 3> fixed{false, false, false};
  if (options.law == Law::kBeverloo && !options.free_exponent) fixed[2] = true;
  if (IsSaturating(options.law) && options.y0_mode == Y0Mode::kWideMean) fixed[0] = true;
  return fixed;
}

// Weighted least squares of y on one basis vector u: returns amplitude and χ².
bool SolveOne(const FitData& data, const std::vector<double>& u, const std::vector<double>& y, double* a, double* chi2) {
  double suu = 0, suy = 0;
  for (int i = 0; i < data.size(); ++i) {
    const double w = Weight(data, i);
    suu += w * u[i] * u[i];
    suy += w * u[i] * y[i];
  }
  if (!(suu > 0.0)) return false;
  *a = suy / suu;
  *chi2 = 0;
  for (int i = 0; i < data.size(); ++i) *chi2 += Weight(data, i) * std::pow(y[i] - *a * u[i], 2);
  return std::isfinite(*chi2);
}

// Weighted least squares of y on two basis vectors u, v: y ≈ a u + b v.
bool SolveTwo(const FitData& data, const std::vector<double>& u, const std::vector<double>& v, double* a, double* b,
              double* chi2) {
  double suu = 0, suv = 0, svv = 0, suy = 0, svy = 0;
  for (int i = 0; i < data.size(); ++i) {
    const double w = Weight(data, i);
    suu += w * u[i] * u[i];
    suv += w * u[i] * v[i];
    svv += w * v[i] * v[i];
    suy += w * u[i] * data.y[i];
    svy += w * v[i] * data.y[i];
  }
  const double det = suu * svv - suv * suv;
  // Nearly collinear bases (decay far shorter or longer than the sampled range) are skipped.
  if (!(det > 1e-10 * suu * svv)) return false;
  *a = (svv * suy - suv * svy) / det;
  *b = (suu * svy - suv * suy) / det;
  *chi2 = 0;
  for (int i = 0; i < data.size(); ++i) *chi2 += Weight(data, i) * std::pow(data.y[i] - *a * u[i] - *b * v[i], 2);
  return std::isfinite(*chi2);
}

double LogGrid(double lo, double hi, int j, int n) { return lo * std::pow(hi / lo, static_cast<double>(j) / (n - 1)); }

double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? kNaN : s / v.size();
}

}  // namespace

const char* ToString(LossKind loss) {
  switch (loss) {
    case LossKind::kNone: return "none";
    case LossKind::kHuber: return "huber";
    case LossKind::kCauchy: return "cauchy";
  }
  return "unknown";
}

bool ParseLoss(std::string_view text, LossKind* loss) {
  for (LossKind k : {LossKind::kNone, LossKind::kHuber, LossKind::kCauchy}) {
    if (text == ToString(k)) {
      *loss = k;
      return true;
    }
  }
  return false;
}

const char* ToString(Y0Mode mode) { return mode == Y0Mode::kFit ? "fit" : "wide-mean"; }

bool ParseY0Mode(std::string_view text, Y0Mode* mode) {
  if (text == "fit") {
    *mode = Y0Mode::kFit;
    return true;
  }
  if (text == "wide-mean") {
    *mode = Y0Mode::kWideMean;
    return true;
  }
  return false;
}

bool FitOptions::Validate(std::string* why) const {
  auto fail = [&](const std::string& m) {
    *why = m;
    return false;
  };
  if (!(g_star_m_s2 > 0.0) || !std::isfinite(g_star_m_s2))
    return fail(fmt::format("g_star_m_s2 = {} violates 0 < g* (in-plane gravity, 9.8 sin 15° = 2.536)", g_star_m_s2));
  if (!(exponent >= kBeverlooMinExponent && exponent <= kBeverlooMaxExponent))
    return fail(fmt::format("exponent = {} violates {} <= n <= {}", exponent, kBeverlooMinExponent,
                            kBeverlooMaxExponent));
  if (!(loss_scale > 0.0) || !std::isfinite(loss_scale))
    return fail(fmt::format("loss_scale = {} violates 0 < scale (in units of σ)", loss_scale));
  if (max_iterations < 1) return fail(fmt::format("max_iterations = {} violates max_iterations >= 1", max_iterations));
  if (!(max_relative_sigma > 0.0))
    return fail(fmt::format("max_relative_sigma = {} violates max_relative_sigma > 0", max_relative_sigma));
  if (y0_mode == Y0Mode::kWideMean && !IsSaturating(law))
    return fail(fmt::format("y0 mode wide-mean applies to width|velocity|height, not to {}", ToString(law)));
  if (y0_mode == Y0Mode::kWideMean && !(wide_min_mm >= 0.0))
    return fail(fmt::format("wide_min_mm = {} violates wide_min_mm >= 0", wide_min_mm));
  if (free_exponent && law != Law::kBeverloo)
    return fail(fmt::format("a free exponent applies to beverloo only, not to {}", ToString(law)));
  const std::array<bool, 3> fixed = FixedMask(*this);
  for (int i = 0; i < 3; ++i) {
    if (start[i] && fixed[i])
      return fail(fmt::format("start {} = {} is given but {} is held constant ({})", GetLawInfo(law).parameter_names[i],
                              *start[i], GetLawInfo(law).parameter_names[i],
                              i == 2 ? "set the exponent, or free it" : "fixed to the wide-hopper mean"));
    if (start[i] && !std::isfinite(*start[i]))
      return fail(fmt::format("start {} = {} is not finite", GetLawInfo(law).parameter_names[i], *start[i]));
  }
  return true;
}

int MinimumPoints(const FitOptions& options) {
  const std::array<bool, 3> fixed = FixedMask(options);
  return 1 + static_cast<int>(std::count(fixed.begin(), fixed.end(), false));
}

void CheckFitData(const FitData& data, const FitOptions& options, const std::string& source) {
  const int n = data.size();
  const LawInfo& info = GetLawInfo(options.law);
  auto where = [&](int i) {
    return i < static_cast<int>(data.line.size()) ? fmt::format("{}:{}", source, data.line[i])
                                                   : fmt::format("{}: point {}", source, i + 1);
  };
  if (data.y.size() != data.x.size() || (data.weighted() && data.sigma.size() != data.x.size()) ||
      !(data.grain_mm.size() == 1 || data.grain_mm.size() == data.x.size()))
    throw InputError(fmt::format("{}: x, y, sigma and d have different lengths", source));
  if (n < MinimumPoints(options))
    throw InputError(fmt::format("{}: {} usable points; the {} law with these options needs at least {} (free "
                                 "parameters + 1)",
                                 source, n, ToString(options.law), MinimumPoints(options)));
  const std::string x_name = data.x_name.empty() ? std::string(info.x_name) : data.x_name;
  const std::string y_name = data.y_name.empty() ? std::string("y") : data.y_name;
  const char* quantity = options.law == Law::kVelocity ? "velocity" : options.law == Law::kHeight ? "transition height"
                                                                                                  : "flow rate";
  // |v| within 1e-100..1e100: chi^2 sums squares of ratios of such numbers.
  auto representable = [](double v) { return v == 0.0 || (std::abs(v) <= kMaxMagnitude && std::abs(v) >= 1.0 / kMaxMagnitude); };
  auto check_magnitude = [&](int i, const std::string& name, double v) {
    if (!representable(v))
      throw InputError(fmt::format("{}: column \"{}\" = {:.6g}: outside the magnitudes a fit can handle (|value| "
                                   "within {:g}..{:g}; change the unit)",
                                   where(i), name, v, 1.0 / kMaxMagnitude, kMaxMagnitude));
  };
  for (int i = 0; i < n; ++i) {
    const bool x_ok = IsSaturating(options.law) ? data.x[i] >= 0.0 : data.x[i] > 0.0;
    if (!std::isfinite(data.x[i]) || !x_ok)
      throw InputError(fmt::format("{}: {} = {} violates {} {} 0", where(i), x_name, data.x[i], x_name,
                                   IsSaturating(options.law) ? ">=" : ">"));
    if (!std::isfinite(data.y[i]))
      throw InputError(fmt::format("{}: column \"{}\" = {} is not finite", where(i), y_name, data.y[i]));
    if (data.y[i] < 0.0)
      throw InputError(fmt::format("{}: column \"{}\" = {}: a negative {} is not physical (expected >= 0)", where(i),
                                   y_name, data.y[i], quantity));
    if (data.weighted() && !(data.sigma[i] > 0.0 && std::isfinite(data.sigma[i])))
      throw InputError(fmt::format("{}: standard error = {} violates 0 < sigma < inf", where(i), data.sigma[i]));
    if (!(data.Grain(i) > 0.0 && std::isfinite(data.Grain(i))))
      throw InputError(fmt::format("{}: d_mm = {} violates d_mm > 0", where(i), data.Grain(i)));
    check_magnitude(i, x_name, data.x[i]);
    check_magnitude(i, y_name, data.y[i]);
    if (data.weighted()) check_magnitude(i, "standard error", data.sigma[i]);
    check_magnitude(i, "d_mm", data.Grain(i));
  }
  if (IsSaturating(options.law) && options.y0_mode == Y0Mode::kWideMean) {
    int wide = 0;
    for (int i = 0; i < n; ++i) wide += data.x[i] >= options.wide_min_mm;
    const int needed = data.weighted() ? 1 : 2;
    if (wide < needed)
      throw InputError(fmt::format("{}: {} points with {} >= {} mm (--wide-min-mm); the wide-mean y0 needs at least {}",
                                   source, wide, info.x_name, options.wide_min_mm, needed));
  }
}

double WideMean(const FitData& data, double wide_min_mm, double* sigma, int* count) {
  double sw = 0, swy = 0;
  std::vector<double> values;
  for (int i = 0; i < data.size(); ++i) {
    if (data.x[i] < wide_min_mm) continue;
    values.push_back(data.y[i]);
    const double w = Weight(data, i);
    sw += w;
    swy += w * data.y[i];
  }
  *count = static_cast<int>(values.size());
  if (values.empty()) {
    *sigma = kNaN;
    return kNaN;
  }
  const double mean = swy / sw;
  if (data.weighted()) {
    *sigma = 1.0 / std::sqrt(sw);
  } else if (values.size() >= 2) {
    double ss = 0;
    for (double v : values) ss += (v - mean) * (v - mean);
    *sigma = std::sqrt(ss / (values.size() - 1) / values.size());
  } else {
    *sigma = kNaN;
  }
  return mean;
}

std::array<double, 3> StartingValues(const FitData& data, const FitOptions& options, std::optional<double> fixed_y0) {
  const int n = data.size();
  const double sqrt_g = std::sqrt(options.g_star_m_s2);
  std::array<double, 3> p{};
  double best = HUGE_VAL;
  std::vector<double> u(n), v(n);
  switch (options.law) {
    case Law::kBeverloo: {
      const double exponent = options.start[2].value_or(options.exponent);
      const double k_max = (1.0 - 1e-3) * MaxBeverlooK(data);
      p = {Mean(data.y) / (sqrt_g * std::pow(Mean(data.x), exponent)), 0.0, exponent};
      for (int j = 0; j < kStartGridSize; ++j) {
        const double k = k_max * j / kStartGridSize;
        for (int i = 0; i < n; ++i) u[i] = sqrt_g * std::pow(data.x[i] - k * data.Grain(i), exponent);
        double c, chi2;
        if (SolveOne(data, u, data.y, &c, &chi2) && chi2 < best) {
          best = chi2;
          p = {c, k, exponent};
        }
      }
      break;
    }
    case Law::kJanda: {
      double r_sum = 0;
      for (int i = 0; i < n; ++i) r_sum += 0.5 * data.x[i];
      p = {Mean(data.y) / (sqrt_g * std::pow(r_sum / n, 1.5)), 0.5, r_sum / n};
      for (int j = 0; j < kStartGridSize; ++j) {
        const double a2 = LogGrid(1e-2, 1e3, j, kStartGridSize);
        for (int i = 0; i < n; ++i) {
          const double r = 0.5 * data.x[i];
          u[i] = sqrt_g * std::pow(r, 1.5);
          v[i] = -u[i] * std::exp(-r / a2);
        }
        double a, b, chi2;
        if (SolveTwo(data, u, v, &a, &b, &chi2) && chi2 < best && a != 0.0) {
          best = chi2;
          p = {a, b / a, a2};
        }
      }
      break;
    }
    case Law::kWidth:
    case Law::kVelocity:
    case Law::kHeight: {
      p = {fixed_y0.value_or(Mean(data.y)), 0.1, 1.0};
      std::vector<double> ones(n, 1.0), shifted(n);
      for (int j = 0; j < kStartGridSize; ++j) {
        const double b2 = LogGrid(kMinDecay, 1e3, j, kStartGridSize);
        for (int i = 0; i < n; ++i) v[i] = std::exp(-data.x[i] / (b2 * data.Grain(i)));
        double a, b, chi2;
        if (fixed_y0) {
          for (int i = 0; i < n; ++i) shifted[i] = data.y[i] - *fixed_y0;
          if (SolveOne(data, v, shifted, &b, &chi2) && chi2 < best && *fixed_y0 != 0.0) {
            best = chi2;
            p = {*fixed_y0, b / *fixed_y0, b2};
          }
        } else if (SolveTwo(data, ones, v, &a, &b, &chi2) && chi2 < best && a != 0.0) {
          best = chi2;
          p = {a, b / a, b2};
        }
      }
      break;
    }
  }
  for (int i = 0; i < 3; ++i)
    if (options.start[i]) p[i] = *options.start[i];
  if (fixed_y0) p[0] = *fixed_y0;
  return p;
}

const FitParameter& FitReport::Parameter(const std::string& name) const {
  for (const auto& p : parameters)
    if (p.name == name) return p;
  HOPPER_CHECK(false) << "no parameter " << name;
  return parameters.front();
}

std::vector<double> PooledRelativeSigma(const std::vector<double>& y, const std::vector<double>& sd,
                                        const std::vector<double>& n_used, const std::string& source,
                                        double* pooled_relative_sd, int* pooled_dof) {
  HOPPER_CHECK(y.size() == sd.size() && y.size() == n_used.size()) << "sizes differ";
  double sum = 0;
  int dof = 0;
  for (std::size_t i = 0; i < y.size(); ++i) {
    if (!(n_used[i] >= 1) || n_used[i] != std::floor(n_used[i]))
      throw InputError(fmt::format("{}: row {}: n_used = {} violates n_used >= 1 (an integer)", source, i + 1,
                                   n_used[i]));
    if (n_used[i] < 2) continue;
    if (!(y[i] != 0.0) || !(sd[i] >= 0.0))
      throw InputError(fmt::format("{}: row {}: y = {}, sd = {}: pooling needs y != 0 and sd >= 0", source, i + 1,
                                   y[i], sd[i]));
    sum += (n_used[i] - 1) * std::pow(sd[i] / y[i], 2);
    dof += static_cast<int>(n_used[i]) - 1;
  }
  if (dof < 1) throw InputError(fmt::format("{}: no row with n_used >= 2: the repeat scatter cannot be pooled", source));
  *pooled_relative_sd = std::sqrt(sum / dof);
  *pooled_dof = dof;
  std::vector<double> sigma(y.size());
  for (std::size_t i = 0; i < y.size(); ++i) sigma[i] = *pooled_relative_sd * std::abs(y[i]) / std::sqrt(n_used[i]);
  return sigma;
}

namespace {

// One Ceres solve from a given start; the problem keeps pointers into `p`, so a run is never moved.
struct CeresRun {
  std::array<double, 3> p{};
  std::unique_ptr<ceres::LossFunction> loss;
  std::unique_ptr<ceres::Problem> problem;
  ceres::Solver::Summary summary;
};

std::unique_ptr<CeresRun> SolveFrom(const FitData& data, const FitOptions& options, const std::array<bool, 3>& fixed,
                                    const Bounds& bounds, const std::array<double, 3>& start) {
  auto run = std::make_unique<CeresRun>();
  run->p = start;
  if (options.loss == LossKind::kHuber) run->loss = std::make_unique<ceres::HuberLoss>(options.loss_scale);
  if (options.loss == LossKind::kCauchy) run->loss = std::make_unique<ceres::CauchyLoss>(options.loss_scale);
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  run->problem = std::make_unique<ceres::Problem>(problem_options);
  double* p = run->p.data();
  for (int i = 0; i < data.size(); ++i) {
    run->problem->AddResidualBlock(
        MakeCostFunction(options.law, data.x[i], data.Grain(i), options.g_star_m_s2, data.y[i], Sigma(data, i)),
        run->loss.get(), &p[0], &p[1], &p[2]);
  }
  for (int j = 0; j < 3; ++j) {
    if (fixed[j]) {
      run->problem->SetParameterBlockConstant(&p[j]);
      continue;
    }
    if (std::isfinite(bounds.lower[j])) run->problem->SetParameterLowerBound(&p[j], 0, bounds.lower[j]);
    if (std::isfinite(bounds.upper[j])) run->problem->SetParameterUpperBound(&p[j], 0, bounds.upper[j]);
  }
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.function_tolerance = 1e-15;
  solver_options.gradient_tolerance = 1e-15;
  solver_options.parameter_tolerance = 1e-13;
  solver_options.logging_type = ceres::SILENT;
  solver_options.num_threads = 1;
  ceres::Solve(solver_options, run->problem.get(), &run->summary);
  return run;
}

std::array<double, 3> ClampStartToBounds(const std::array<double, 3>& p, const Bounds& bounds, const LawInfo& info) {
  std::array<double, 3> q = p;
  for (int j = 0; j < 3; ++j) {
    q[j] = std::clamp(p[j], bounds.lower[j], bounds.upper[j]);
    if (q[j] != p[j])
      LogWarning("fit {}: starting value {} = {} moved inside its bound to {}", ToString(info.law),
                 info.parameter_names[j], p[j], q[j]);
  }
  return q;
}

// The weighted (and robustified) Jacobian of the residuals with respect to `blocks`, dense.
Eigen::MatrixXd DenseJacobian(ceres::Problem& problem, const std::vector<double*>& blocks) {
  ceres::Problem::EvaluateOptions eval;
  eval.parameter_blocks = blocks;
  eval.apply_loss_function = true;
  ceres::CRSMatrix crs;
  if (!problem.Evaluate(eval, nullptr, nullptr, nullptr, &crs)) return Eigen::MatrixXd();
  Eigen::MatrixXd jacobian = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
  for (int r = 0; r < crs.num_rows; ++r)
    for (int q = crs.rows[r]; q < crs.rows[r + 1]; ++q) jacobian(r, crs.cols[q]) = crs.values[q];
  return jacobian;
}

// The steps of FitLaw, in order; docs/fitting.md ("Method", "Uncertainties", "Identifiability
// rule") describes each.

// The y0 of a saturating law when it is fixed to the wide-hopper mean (WideMean), with its σ.
struct FixedY0 {
  std::optional<double> value;
  double sigma = kNaN;
};

// The report's description of the fit (law, weights, loss, free parameters, dof = n - free) and,
// with --q0 wide-mean, y0 = the (weighted) mean of the points with x >= wide_min_mm.
FixedY0 DescribeFit(const FitData& data, const FitOptions& options, const std::array<bool, 3>& fixed,
                    FitReport* report) {
  const LawInfo& info = GetLawInfo(options.law);
  report->law = options.law;
  report->equation = info.equation;
  report->y_unit = options.y_unit.empty() ? info.default_y_unit : options.y_unit;
  report->weighted = data.weighted();
  report->sigma_source = data.weighted() ? "measured standard errors" : "residual scatter";
  report->n_points = data.size();
  report->loss = options.loss == LossKind::kNone ? "none"
                                                 : fmt::format("{}({:g})", ToString(options.loss), options.loss_scale);
  FixedY0 y0;
  if (fixed[0]) {
    y0.value = WideMean(data, options.wide_min_mm, &y0.sigma, &report->n_wide);
    report->y0_mode = "wide_mean";
    report->wide_min_mm = options.wide_min_mm;
  }
  for (int j = 0; j < 3; ++j) {
    if (fixed[j]) continue;
    report->free_names.push_back(info.parameter_names[j]);
  }
  report->n_free = static_cast<int>(report->free_names.size());
  report->dof = data.size() - report->n_free;
  return y0;
}

// Starting values: solve from the automatic start (StartingValues, moved inside the bounds);
// when the user gave starting values, solve from those too and keep the lower cost (a bad guess
// may end in a worse local minimum, which is logged). Sets start_source and the solver summary.
std::unique_ptr<CeresRun> SolveFromBestStart(const FitData& data, const FitOptions& options,
                                             const std::array<bool, 3>& fixed, const Bounds& bounds,
                                             const FixedY0& y0, FitReport* report) {
  const LawInfo& info = GetLawInfo(options.law);
  FitOptions automatic_options = options;
  automatic_options.start = {};
  std::unique_ptr<CeresRun> run = SolveFrom(
      data, options, fixed, bounds, ClampStartToBounds(StartingValues(data, automatic_options, y0.value), bounds, info));
  report->start_source = "automatic";
  const bool user_start = options.start[0] || options.start[1] || options.start[2];
  if (user_start) {
    std::unique_ptr<CeresRun> user =
        SolveFrom(data, options, fixed, bounds, ClampStartToBounds(StartingValues(data, options, y0.value), bounds, info));
    const bool user_usable = user->summary.termination_type == ceres::CONVERGENCE;
    const bool automatic_usable = run->summary.termination_type == ceres::CONVERGENCE;
    if ((user_usable && (!automatic_usable || user->summary.final_cost <= run->summary.final_cost * (1 + 1e-9))) ||
        (!user_usable && !automatic_usable)) {
      run = std::move(user);
      report->start_source = "user";
    } else {
      LogWarning("fit {}: the given starting values end at cost {:.6g} ({}), the automatic ones at {:.6g}; keeping "
                 "the automatic result",
                 ToString(options.law), user->summary.final_cost,
                 ceres::TerminationTypeToString(user->summary.termination_type), run->summary.final_cost);
      report->start_source = "automatic (the given start reached a higher cost)";
    }
  }
  const ceres::Solver::Summary& summary = run->summary;
  report->termination = ceres::TerminationTypeToString(summary.termination_type);
  report->message = summary.message;
  report->iterations = static_cast<int>(summary.iterations.size()) - 1;
  report->cost = summary.final_cost;
  return run;
}

// Goodness of fit, from the law itself (without the loss): residuals r_i = y_i - model_i, z_i =
// r_i / σ_i, χ² = Σ z_i², χ²/dof and p = P(χ²_dof >= χ²), R² = 1 - χ² / Σ w (y - ȳ_w)², AIC =
// χ² + 2k (weighted) or n ln(SSR/n) + 2k, AICc = AIC + 2k(k+1)/(n-k-1). Returns whether the
// cost, the parameters and every model value are finite; sets converged.
bool EvaluateGoodnessOfFit(const FitData& data, const FitOptions& options, const CeresRun& run, FitReport* report) {
  const int n = data.size();
  const std::array<double, 3>& p = run.p;
  double sw = 0, swy = 0, ssr = 0;
  bool finite = std::isfinite(run.summary.final_cost);
  for (int j = 0; j < 3; ++j) finite = finite && std::isfinite(p[j]);
  for (int i = 0; i < n; ++i) {
    FitResidualPoint r;
    r.line = i < static_cast<int>(data.line.size()) ? data.line[i] : 0;
    r.x = data.x[i];
    r.y = data.y[i];
    r.sigma = Sigma(data, i);
    if (!EvaluateLaw(options.law, p, data.x[i], data.Grain(i), options.g_star_m_s2, &r.model)) {
      r.model = kNaN;
      finite = false;
    }
    r.residual = r.y - r.model;
    r.normalized = r.residual / r.sigma;
    report->chi2 += r.normalized * r.normalized;
    ssr += r.residual * r.residual;
    sw += Weight(data, i);
    swy += Weight(data, i) * r.y;
    report->residuals.push_back(r);
  }
  const double y_mean = swy / sw;
  double ss_tot = 0;
  for (int i = 0; i < n; ++i) ss_tot += Weight(data, i) * std::pow(data.y[i] - y_mean, 2);
  report->chi2_per_dof = report->chi2 / report->dof;
  report->chi2_p_value = gsl_cdf_chisq_Q(report->chi2, report->dof);
  report->errors_underestimated = data.weighted() && report->chi2_p_value < 0.01;
  report->r2 = ss_tot > 0 ? 1.0 - report->chi2 / ss_tot : kNaN;
  const int k = report->n_free;
  report->aic = data.weighted() ? report->chi2 + 2.0 * k : n * std::log(ssr / n) + 2.0 * k;
  report->aicc = n - k - 1 > 0 ? report->aic + 2.0 * k * (k + 1) / (n - k - 1) : kNaN;
  const bool converged = run.summary.termination_type == ceres::CONVERGENCE;
  report->converged = converged && finite;
  if (converged && !finite) report->message += " (but the parameters or the model are not finite)";
  return finite;
}

// No step taken: Ceres' gradient and parameter tolerances are absolute, so with large numbers
// (y ~ 1e20) it may stop at the starting values and call that convergence. Only a start where
// the scale-free gradient max_j |p_j dcost/dp_j| / cost is at most kNoProgressRelativeGradient is
// an optimum; otherwise the fit is reported as not converged (NO_PROGRESS).
void CheckSolverMoved(CeresRun& run, const std::array<bool, 3>& fixed, FitReport* report) {
  if (!(report->converged && report->iterations == 0)) return;
  std::vector<double*> free_blocks;
  for (int j = 0; j < 3; ++j)
    if (!fixed[j]) free_blocks.push_back(&run.p[j]);
  ceres::Problem::EvaluateOptions eval;
  eval.parameter_blocks = free_blocks;
  double cost = 0.0;
  std::vector<double> gradient;
  if (free_blocks.empty() || !run.problem->Evaluate(eval, &cost, nullptr, &gradient, nullptr)) return;
  double relative = 0.0;
  for (std::size_t a = 0; a < free_blocks.size(); ++a)
    relative = std::max(relative, std::abs(*free_blocks[a] * gradient[a]) / std::max(cost, 1e-300));
  if (relative <= kNoProgressRelativeGradient) return;
  report->converged = false;
  report->termination = "NO_PROGRESS";
  report->message = fmt::format(
      "the solver stopped at its starting values without a step although the relative gradient there is {:.3g} "
      "(not an optimum); its tolerances do not suit numbers of this size: give the data in another unit",
      relative);
}

// Identifiability rule (1): a free parameter within kAtBoundTolerance · max(1, |bound|) of a bound.
bool ParameterAtBound(double value, double lo, double hi) {
  return (std::isfinite(lo) && std::abs(value - lo) <= kAtBoundTolerance * std::max(1.0, std::abs(lo))) ||
         (std::isfinite(hi) && std::abs(value - hi) <= kAtBoundTolerance * std::max(1.0, std::abs(hi)));
}

// The covariance of the free parameters (law indices `active`), NaN where not computed, and
// which parameters lie in the near-null space of the Jacobian (rule 2).
struct FreeCovariance {
  std::vector<int> active;
  Eigen::MatrixXd matrix;
  std::array<bool, 3> in_null_space{false, false, false};
  int Column(int law_index) const {
    return static_cast<int>(std::find(active.begin(), active.end(), law_index) - active.begin());
  }
};

// Ceres' covariance (dense SVD) of the active blocks, times `scale` (s² for unit weights);
// false when Ceres declines (rank-deficient JᵀJ).
bool CeresCovarianceOf(ceres::Problem& problem, const std::vector<double*>& blocks, double scale,
                       Eigen::MatrixXd* covariance) {
  const int m = static_cast<int>(blocks.size());
  ceres::Covariance::Options cov_options;
  cov_options.algorithm_type = ceres::DENSE_SVD;
  cov_options.null_space_rank = 0;
  cov_options.min_reciprocal_condition_number = kMinReciprocalCondition;
  cov_options.num_threads = 1;
  ceres::Covariance ceres_covariance(cov_options);
  std::vector<std::pair<const double*, const double*>> pairs;
  for (int a = 0; a < m; ++a)
    for (int b = a; b < m; ++b) pairs.emplace_back(blocks[a], blocks[b]);
  if (!ceres_covariance.Compute(pairs, &problem)) return false;
  for (int a = 0; a < m; ++a) {
    for (int b = a; b < m; ++b) {
      double c = 0;
      ceres_covariance.GetCovarianceBlock(blocks[a], blocks[b], &c);
      (*covariance)(a, b) = (*covariance)(b, a) = c * scale;
    }
  }
  return true;
}

// Rank-deficient JᵀJ (rule 2): the pseudo-inverse over the singular values above
// kNullSingularRatio of the largest, Cov = D V S⁻² Vᵀ D · scale (D = diag |p_j|, the SVD of the
// column-scaled Jacobian J D); a parameter with a component > kNullComponent in a singular vector
// below that ratio is marked in the null space.
Eigen::MatrixXd PseudoInverseCovariance(const Eigen::JacobiSVD<Eigen::MatrixXd>& svd, const Eigen::VectorXd& scale_p,
                                        double scale, FreeCovariance* cov) {
  const int m = static_cast<int>(cov->active.size());
  const Eigen::VectorXd s = svd.singularValues();
  const double s_max = s.size() > 0 ? s(0) : 0.0;
  Eigen::MatrixXd pseudo = Eigen::MatrixXd::Zero(m, m);
  for (int c = 0; c < m; ++c) {
    const double sc = c < s.size() ? s(c) : 0.0;
    const Eigen::VectorXd v = svd.matrixV().col(c);
    if (sc > kNullSingularRatio * s_max && sc > 0.0) {
      pseudo += v * v.transpose() / (sc * sc);
      continue;
    }
    for (int a = 0; a < m; ++a)
      if (std::abs(v(a)) > kNullComponent) cov->in_null_space[cov->active[a]] = true;
  }
  return scale_p.asDiagonal() * pseudo * scale_p.asDiagonal() * scale;
}

// y0 fixed to the wide-hopper mean: its σ is propagated into the fitted parameters,
// Cov += S Sᵀ σ_y0² with S = dp/dy0 = -(JᵀJ)⁻¹ Jᵀ j0 and j0_i = dr_i/dy0 = model_i/(y0 σ_i)
// (the correlation between the mean and the fit through the shared wide points is neglected).
void PropagateY0Sigma(const FitData& data, const Eigen::MatrixXd& jacobian, double y0, double y0_sigma, double scale,
                      Eigen::MatrixXd* covariance, FitReport* report) {
  const int n = data.size();
  Eigen::VectorXd j0(n);
  for (int i = 0; i < n; ++i) j0(i) = report->residuals[i].model / (y0 * Sigma(data, i));
  const Eigen::VectorXd sensitivity = -(*covariance / scale) * (jacobian.transpose() * j0);
  if (sensitivity.allFinite()) {
    *covariance += sensitivity * sensitivity.transpose() * (y0_sigma * y0_sigma);
    report->y0_sigma_propagated = true;
  }
}

// Covariance of the free parameters. The weighted Jacobian's singular values decide first
// (rule 2): a well-conditioned JᵀJ goes to Ceres' covariance (dense SVD), times s² = χ²/dof for
// unit weights; a rank-deficient one marks the parameters in its near-null directions and gives
// the others their σ from the pseudo-inverse. Parameters at a bound stay in it (the
// unconstrained linearisation: a parameter degenerate with one at a bound then shows a large σ).
FreeCovariance ComputeCovariance(const FitData& data, const std::array<bool, 3>& fixed, const FixedY0& y0,
                                 bool finite, CeresRun& run, FitReport* report) {
  std::array<double, 3>& p = run.p;
  FreeCovariance cov;
  for (int j = 0; j < 3; ++j)
    if (!fixed[j]) cov.active.push_back(j);
  const double scale = data.weighted() ? 1.0 : report->chi2_per_dof;  // s² for unit weights
  const int m = static_cast<int>(cov.active.size());
  cov.matrix = Eigen::MatrixXd::Constant(m, m, kNaN);
  std::vector<double*> active_blocks;
  for (int j : cov.active) active_blocks.push_back(&p[j]);
  if (!finite || m == 0) return cov;
  const Eigen::MatrixXd jacobian = DenseJacobian(*run.problem, active_blocks);
  if (jacobian.rows() != data.size() || jacobian.cols() != m) return cov;
  // Columns scaled by |p_j|: singular vectors in relative parameter changes, so that a
  // degeneracy between Q0 ~ 500 and beta1 ~ 0.3 is seen in both (and rcond is unit-free).
  Eigen::VectorXd scale_p(m);
  for (int a = 0; a < m; ++a) scale_p(a) = std::max(std::abs(p[cov.active[a]]), 1e-12);
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(jacobian * scale_p.asDiagonal(), Eigen::ComputeFullV);
  const Eigen::VectorXd s = svd.singularValues();
  const double s_max = s.size() > 0 ? s(0) : 0.0;
  const double s_min = s.size() == m ? s(m - 1) : 0.0;
  report->reciprocal_condition_number = s_max > 0 ? (s_min / s_max) * (s_min / s_max) : 0.0;
  // Ceres tests the unscaled JᵀJ against the same limit (and logs an error when it fails),
  // so it is asked only when both forms are well conditioned.
  const Eigen::VectorXd s_raw = Eigen::JacobiSVD<Eigen::MatrixXd>(jacobian).singularValues();
  const double rcond_raw = s_raw.size() == m && s_raw(0) > 0 ? std::pow(s_raw(m - 1) / s_raw(0), 2) : 0.0;
  if (report->reciprocal_condition_number >= kMinReciprocalCondition && rcond_raw >= kMinReciprocalCondition)
    report->covariance_ok = CeresCovarianceOf(*run.problem, active_blocks, scale, &cov.matrix);
  if (!report->covariance_ok) cov.matrix = PseudoInverseCovariance(svd, scale_p, scale, &cov);
  if (fixed[0] && std::isfinite(y0.sigma) && p[0] != 0.0)
    PropagateY0Sigma(data, jacobian, p[0], y0.sigma, scale, &cov.matrix, report);
  return cov;
}

// Correlations among all free parameters, ρ_ab = C_ab / sqrt(C_aa C_bb) (NaN where a parameter
// has no covariance or lies in the null space).
Eigen::MatrixXd FreeCorrelation(const std::array<bool, 3>& fixed, const FreeCovariance& cov, int k) {
  Eigen::MatrixXd correlation = Eigen::MatrixXd::Constant(k, k, kNaN);
  std::vector<int> free_law_index;
  for (int j = 0; j < 3; ++j)
    if (!fixed[j]) free_law_index.push_back(j);
  const int m = static_cast<int>(cov.active.size());
  for (int a = 0; a < k; ++a) {
    for (int b = 0; b < k; ++b) {
      const int ca = cov.Column(free_law_index[a]), cb = cov.Column(free_law_index[b]);
      if (ca == m || cb == m) continue;
      if (cov.in_null_space[free_law_index[a]] || cov.in_null_space[free_law_index[b]]) continue;
      correlation(a, b) = cov.matrix(ca, cb) / std::sqrt(cov.matrix(ca, ca) * cov.matrix(cb, cb));
    }
  }
  return correlation;
}

// One parameter of the report: value, σ (from the covariance, or why it has none), σ_scaled =
// σ · sqrt(χ²/dof) for weighted data, the 95 % interval value ± quantile · σ, and the
// identifiability rules (1)-(3).
FitParameter ReportParameter(int j, const FitData& data, const FitOptions& options, const CeresRun& run,
                             const std::array<bool, 3>& fixed, const Bounds& bounds, const FixedY0& y0, bool finite,
                             const FreeCovariance& cov, const FitReport& report) {
  const LawInfo& info = GetLawInfo(options.law);
  const std::array<double, 3>& p = run.p;
  const double quantile = data.weighted() ? gsl_cdf_ugaussian_Pinv(0.975) : gsl_cdf_tdist_Pinv(0.975, report.dof);
  const double inflation = data.weighted() ? std::sqrt(report.chi2_per_dof) : 1.0;
  const double lo = bounds.lower[j], hi = bounds.upper[j];
  FitParameter fp;
  fp.name = info.parameter_names[j];
  fp.unit = std::string(info.parameter_units[j]) == "y" ? report.y_unit : info.parameter_units[j];
  if (options.law == Law::kBeverloo && j == 0) fp.unit = fmt::format("grains s^-1 (m s^-2)^-1/2 mm^-{:g}", p[2]);
  fp.value = p[j];
  fp.fixed = fixed[j];
  fp.at_bound = !fixed[j] && ParameterAtBound(p[j], lo, hi);
  if (fixed[j]) {
    if (j == 0) {
      fp.sigma = fp.sigma_scaled = y0.sigma;
      fp.note = fmt::format("fixed to the {}mean of the {} points with {} >= {:g} mm; its sigma is {}propagated "
                            "into the other parameters",
                            data.weighted() ? "weighted " : "", report.n_wide, info.x_name, options.wide_min_mm,
                            report.y0_sigma_propagated ? "" : "not ");
    } else {
      fp.sigma = fp.sigma_scaled = 0.0;
      fp.note = "held constant";
    }
  } else if (!finite) {
    fp.sigma = fp.sigma_scaled = kNaN;
    fp.identifiable = false;
    fp.note = "fit failed";
  } else if (fp.at_bound) {
    fp.sigma = fp.sigma_scaled = kNaN;
    fp.identifiable = false;
    fp.note = fmt::format("at its bound {:g}; not determined by the data", std::abs(p[j] - lo) < std::abs(p[j] - hi) ? lo : hi);
  } else if (cov.in_null_space[j]) {
    fp.sigma = fp.sigma_scaled = kNaN;
    fp.identifiable = false;
    fp.note = "in the null space of the Jacobian: not determined by the data";
  } else {
    const int c = cov.Column(j);
    fp.sigma = c < static_cast<int>(cov.active.size()) ? std::sqrt(cov.matrix(c, c)) : kNaN;
    fp.sigma_scaled = fp.sigma * inflation;
    if (!report.covariance_ok) fp.note = "sigma from the pseudo-inverse (other parameters not determined)";
    if (!(fp.sigma <= options.max_relative_sigma * std::abs(fp.value))) {
      fp.identifiable = false;
      fp.note = fmt::format("sigma/|value| = {:.3g} > {:g}: not determined by the data", fp.sigma / std::abs(fp.value),
                            options.max_relative_sigma);
    }
  }
  fp.ci95_low = fp.value - quantile * fp.sigma;
  fp.ci95_high = fp.value + quantile * fp.sigma;
  return fp;
}

}  // namespace

FitReport FitLaw(const FitData& data, const FitOptions& options) {
  std::string why;
  if (!options.Validate(&why)) throw InputError(why);
  CheckFitData(data, options, "fit data");

  FitReport report;
  const std::array<bool, 3> fixed = FixedMask(options);
  const FixedY0 y0 = DescribeFit(data, options, fixed, &report);
  const Bounds bounds = LawBounds(data, options);
  std::unique_ptr<CeresRun> run = SolveFromBestStart(data, options, fixed, bounds, y0, &report);
  const bool finite = EvaluateGoodnessOfFit(data, options, *run, &report);
  CheckSolverMoved(*run, fixed, &report);
  const FreeCovariance cov = ComputeCovariance(data, fixed, y0, finite, *run, &report);
  report.correlation = FreeCorrelation(fixed, cov, report.n_free);
  for (int j = 0; j < 3; ++j)
    report.parameters.push_back(ReportParameter(j, data, options, *run, fixed, bounds, y0, finite, cov, report));
  // Rule (4): the amplitude of a decay whose length is not identified (Janda a1, saturating b1)
  // is an extrapolation to R = 0 or W_B = 0 and is not identified either.
  if (options.law != Law::kBeverloo && !report.parameters[2].identifiable && !report.parameters[2].fixed &&
      report.parameters[1].identifiable) {
    report.parameters[1].identifiable = false;
    report.parameters[1].note = fmt::format("amplitude of an unidentified decay length {}: an extrapolation",
                                            report.parameters[2].name);
  }
  return report;
}

}  // namespace hopper::fit
