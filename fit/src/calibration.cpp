// The calibration loop: design → runs → surrogate → posterior → new runs → confirmation.
// Method and equations in fit/calibration.hpp and docs/calibration.md.
#include "fit/calibration.hpp"

#include <fmt/format.h>
#include <gsl/gsl_cdf.h>
#include <gsl/gsl_qrng.h>
#include <gsl/gsl_statistics_double.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <limits>
#include <cmath>
#include <memory>

#include "core/error.hpp"
#include "core/log.hpp"
#include "fit/calibration_posterior.hpp"

namespace hopper::fit {

namespace {

bool SameDesign(const Design& a, const Design& b) {
  return a.theta == b.theta && a.wb_mm == b.wb_mm && a.seed == b.seed;
}

std::vector<double> ToScaled(const CalibrationOptions& o, const std::vector<double>& theta) {
  std::vector<double> u(theta.size());
  for (size_t j = 0; j < theta.size(); ++j)
    u[j] = (theta[j] - o.parameters[j].min) / (o.parameters[j].max - o.parameters[j].min);
  return u;
}

std::vector<double> ToPhysical(const CalibrationOptions& o, const Eigen::VectorXd& u) {
  std::vector<double> theta(u.size());
  for (int j = 0; j < u.size(); ++j)
    theta[j] = o.parameters[j].min + std::clamp(u(j), 0.0, 1.0) * (o.parameters[j].max - o.parameters[j].min);
  return theta;
}

double Distance(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0.0;
  for (size_t j = 0; j < a.size(); ++j) s += (a[j] - b[j]) * (a[j] - b[j]);
  return std::sqrt(s);
}

// The scaled width of W_B over the simulated widths' range.
struct WidthScale {
  double min = 0.0, max = 0.0;
  bool used() const { return max > min; }
  double operator()(double wb) const { return used() ? (wb - min) / (max - min) : 0.0; }
};

// Runs designs, reusing the state's earlier results for designs already done (resume).
class Runner {
 public:
  Runner(const CalibrationOptions& o, Simulator& sim, CalibrationState* state,
         const std::function<void(const CalibrationState&)>& on_state)
      : options_(o), sim_(sim), state_(state), on_state_(on_state) {}

  // Returns the runs of this batch (in the order of `designs`); appends new ones to the state.
  std::vector<CalibrationRun> Run(const std::vector<Design>& designs, const std::string& role, int iteration) {
    std::vector<CalibrationRun> out(designs.size());
    std::vector<Design> missing;
    std::vector<size_t> where;
    for (size_t i = 0; i < designs.size(); ++i) {
      const CalibrationRun* found = Find(designs[i]);
      if (found != nullptr) {
        out[i] = *found;
        ++from_state_;
      } else {
        missing.push_back(designs[i]);
        where.push_back(i);
      }
    }
    if (!missing.empty()) {
      std::vector<SimPoint> points = sim_.Run(missing);
      if (points.size() != missing.size())
        throw NumericalError(fmt::format("calibration: the simulator returned {} results for {} runs",
                                         points.size(), missing.size()));
      for (size_t i = 0; i < missing.size(); ++i) {
        CalibrationRun run{iteration, role, missing[i], points[i]};
        if (points[i].cached) ++cached_; else ++executed_;
        state_->runs.push_back(run);
        out[where[i]] = run;
      }
      if (on_state_) on_state_(*state_);
    }
    for (const CalibrationRun& r : out) done_.push_back(r);
    return out;
  }

  const std::vector<CalibrationRun>& done() const { return done_; }
  int executed() const { return executed_; }
  int cached() const { return cached_; }

 private:
  const CalibrationRun* Find(const Design& d) const {
    for (const CalibrationRun& r : state_->runs)
      if (SameDesign(r.design, d)) return &r;
    return nullptr;
  }
  const CalibrationOptions& options_;
  Simulator& sim_;
  CalibrationState* state_;
  const std::function<void(const CalibrationState&)>& on_state_;
  std::vector<CalibrationRun> done_;
  int executed_ = 0, cached_ = 0, from_state_ = 0;
};

std::vector<Design> DesignsAt(const CalibrationOptions& o, const std::vector<double>& theta) {
  std::vector<Design> d;
  for (double wb : o.Widths())
    for (std::uint64_t seed : o.seeds) d.push_back({theta, wb, seed});
  return d;
}

// Lab target in ln Q.
struct LabLog {
  Eigen::VectorXd y;
  Eigen::MatrixXd cov;
  std::vector<double> w;
};

LabLog MakeLabLog(const CalibrationOptions& o, const WidthScale& ws) {
  const int k = o.lab.size();
  LabLog l;
  l.y.resize(k);
  l.cov.resize(k, k);
  for (int i = 0; i < k; ++i) {
    l.y(i) = std::log(o.lab.q_grains_per_s[i]);
    l.w.push_back(ws(o.lab.wb_mm[i]));
    for (int j = 0; j < k; ++j)
      l.cov(i, j) = o.lab.q_cov(i, j) / (o.lab.q_grains_per_s[i] * o.lab.q_grains_per_s[j]);
  }
  return l;
}

// Distinct θ points of the runs, with whether any run there was steady / failed.
struct ThetaPoint {
  std::vector<double> u;
  bool any_steady = false, any_failed = false;
};
std::vector<ThetaPoint> ThetaPoints(const CalibrationOptions& o, const std::vector<CalibrationRun>& runs) {
  std::vector<ThetaPoint> pts;
  for (const CalibrationRun& r : runs) {
    if (r.role == "confirmation") continue;
    const std::vector<double> u = ToScaled(o, r.design.theta);
    auto it = std::find_if(pts.begin(), pts.end(), [&](const ThetaPoint& t) { return t.u == u; });
    if (it == pts.end()) {
      pts.push_back({u});
      it = pts.end() - 1;
    }
    (r.Used() ? it->any_steady : it->any_failed) = true;
  }
  return pts;
}

// Fits the surrogate on the steady runs (confirmation runs left out).
GpSurrogate FitSurrogate(const CalibrationOptions& o, const std::vector<CalibrationRun>& runs, const WidthScale& ws) {
  const int p = static_cast<int>(o.parameters.size());
  const int m = p + (ws.used() ? 1 : 0);
  std::vector<const CalibrationRun*> used;
  for (const CalibrationRun& r : runs)
    if (r.Used() && r.role != "confirmation") used.push_back(&r);
  Eigen::MatrixXd x(used.size(), m);
  Eigen::VectorXd y(used.size()), s(used.size());
  for (size_t i = 0; i < used.size(); ++i) {
    const std::vector<double> u = ToScaled(o, used[i]->design.theta);
    for (int j = 0; j < p; ++j) x(i, j) = u[j];
    if (ws.used()) x(i, p) = ws(used[i]->design.wb_mm);
    y(i) = std::log(used[i]->result.q_grains_per_s);
    s(i) = used[i]->result.q_se_grains_per_s / used[i]->result.q_grains_per_s;
  }
  GpSurrogate gp;
  // Quadratic trend in θ when the runs have at least twice as many distinct θ as its terms.
  const int distinct = static_cast<int>(ThetaPoints(o, runs).size());
  gp.set_quadratic_inputs(distinct >= 2 * (1 + m + p * (p + 1) / 2) ? p : 0);
  std::string why;
  if (!gp.Fit(x, y, s, &why))
    throw NumericalError(fmt::format("calibration: no surrogate from {} steady runs of {}: {}", used.size(),
                                     runs.size(), why));
  return gp;
}

// True when u lies in a failing region: the kernel-weighted fraction of steady runs around u
// (Gaussian weights of width 0.1 in scaled θ, over every θ point run) is below one half.
bool NearFailure(const std::vector<ThetaPoint>& pts, const std::vector<double>& u) {
  double sw = 0.0, steady = 0.0;
  for (const ThetaPoint& t : pts) {
    const double d = Distance(t.u, u) / 0.1;
    const double w = std::exp(-0.5 * d * d);
    sw += w;
    if (t.any_steady) steady += w;
  }
  return sw > 1e-12 && steady < 0.5 * sw;
}

// New θ points (each run at every width): θ* first, then among θ* ± 1.5 σ along the Laplace
// principal axes and 200 posterior samples those where the surrogate's variance relative to the
// lab's is largest. A point counts as new when it is farther than 0.3 of the smallest posterior σ
// (scaled) from every point run or chosen; points nearer a failed run than a steady one are skipped.
std::vector<std::vector<double>> ChooseNewPoints(const Posterior& post, const Eigen::VectorXd& u_star,
                                                 const Laplace& laplace, const Eigen::MatrixXd& samples,
                                                 const std::vector<ThetaPoint>& existing, int count) {
  const int p = static_cast<int>(u_star.size());
  double min_sd = 1.0;
  for (int j = 0; j < p; ++j)
    if (laplace.eigenvalues(j) > 0) min_sd = std::min(min_sd, 1.0 / std::sqrt(laplace.eigenvalues(j)));
  const double spacing = std::max(0.3 * min_sd, 1e-5);
  std::vector<std::vector<double>> chosen;
  auto is_new = [&](const std::vector<double>& u) {
    for (const ThetaPoint& t : existing)
      if (Distance(t.u, u) < spacing) return false;
    for (const auto& c : chosen)
      if (Distance(c, u) < spacing) return false;
    return !NearFailure(existing, u);
  };
  const std::vector<double> star(u_star.data(), u_star.data() + p);
  if (is_new(star)) chosen.push_back(star);
  std::vector<std::vector<double>> candidates;
  for (int j = 0; j < p; ++j) {
    const double sd = laplace.eigenvalues(j) > 0 ? std::min(1.0, 1.0 / std::sqrt(laplace.eigenvalues(j))) : 1.0;
    for (double sign : {-1.0, 1.0}) {
      Eigen::VectorXd u = u_star + sign * 1.5 * sd * laplace.eigenvectors.col(j);
      for (int i = 0; i < p; ++i) u(i) = std::clamp(u(i), 0.0, 1.0);
      candidates.emplace_back(u.data(), u.data() + p);
    }
  }
  const int stride = std::max<int>(1, static_cast<int>(samples.rows()) / 200);
  for (int i = 0; i < samples.rows(); i += stride) {
    const Eigen::VectorXd u = samples.row(i).transpose();
    candidates.emplace_back(u.data(), u.data() + p);
  }
  std::vector<std::pair<double, std::vector<double>>> scored;
  for (const auto& c : candidates)
    scored.push_back({post.SurrogateRatio(Eigen::Map<const Eigen::VectorXd>(c.data(), p)), c});
  std::stable_sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  for (const auto& s : scored) {
    if (static_cast<int>(chosen.size()) >= count) break;
    if (is_new(s.second)) chosen.push_back(s.second);
  }
  return chosen;
}

struct PosteriorFit {
  PosteriorMaximum max;
  Laplace laplace;
  Eigen::MatrixXd samples;
  double acceptance = 0.0;
  double surrogate_ratio = 0.0;
};

PosteriorFit AnalysePosterior(const Posterior& post, int samples, std::uint64_t seed) {
  PosteriorFit f;
  f.max = post.Maximise(SobolPoints(post.n_params(), 512));
  f.laplace = post.LaplaceAt(f.max.u, seed);
  f.samples = post.Sample(f.max.u, f.laplace.covariance, samples, seed, &f.acceptance);
  f.surrogate_ratio = post.SurrogateRatio(f.max.u);
  return f;
}

// Physical standard deviations from scaled ones.
std::vector<double> Sigmas(const CalibrationOptions& o, const Eigen::VectorXd& sd_scaled) {
  std::vector<double> s;
  for (int j = 0; j < sd_scaled.size(); ++j) s.push_back(sd_scaled(j) * (o.parameters[j].max - o.parameters[j].min));
  return s;
}

}  // namespace

bool CalibrationRun::Used() const {
  return result.status == "steady" && std::isfinite(result.q_grains_per_s) && result.q_grains_per_s > 0 &&
         std::isfinite(result.q_se_grains_per_s) && result.q_se_grains_per_s > 0;
}

int CalibrationOptions::InitialPoints() const {
  if (initial_points > 0) return initial_points;
  const int p = static_cast<int>(parameters.size());
  const int confirmation = ConfirmationRuns();
  const int available = (budget_runs - confirmation) / std::max(1, RunsPerPoint());
  return std::clamp(available / 2 + 1, p + 2, std::max(available, p + 2));
}

bool CalibrationOptions::Validate(std::string* why) const {
  auto fail = [why](std::string text) {
    *why = std::move(text);
    return false;
  };
  if (parameters.empty()) return fail("no [[parameter]] to calibrate");
  for (const CalibrationParameter& p : parameters)
    if (!(p.max > p.min)) return fail(fmt::format("parameter {}: max = {} must exceed min = {}", p.name, p.max, p.min));
  if (lab.size() < 1) return fail("the lab target has no points");
  if (lab.q_cov.rows() != lab.size() || lab.q_cov.cols() != lab.size())
    return fail("the lab covariance does not match the lab points");
  for (int i = 0; i < lab.size(); ++i) {
    if (!(lab.q_grains_per_s[i] > 0) || !(lab.q_cov(i, i) > 0))
      return fail(fmt::format("lab point W_B = {} mm: Q = {} and its variance {} must be > 0", lab.wb_mm[i],
                              lab.q_grains_per_s[i], lab.q_cov(i, i)));
  }
  if (lab.size() <= static_cast<int>(parameters.size()))
    return fail(fmt::format("{} lab points cannot determine {} parameters", lab.size(), parameters.size()));
  if (seeds.empty() || confirmation_seeds.empty()) return fail("seeds and confirmation_seeds must not be empty");
  const auto [wmin, wmax] = std::minmax_element(Widths().begin(), Widths().end());
  for (double wb : lab.wb_mm)
    if (wb < *wmin - 1e-9 || wb > *wmax + 1e-9)
      return fail(fmt::format("lab width W_B = {} mm lies outside the simulated widths {}..{} mm", wb, *wmin, *wmax));
  for (int i = 0; i < confirmation_lab.size(); ++i)
    if (!(confirmation_lab.q_grains_per_s[i] > 0) || !(confirmation_lab.q_cov(i, i) > 0))
      return fail(fmt::format("confirmation point W_B = {} mm: Q = {} and its variance {} must be > 0",
                              confirmation_lab.wb_mm[i], confirmation_lab.q_grains_per_s[i], confirmation_lab.q_cov(i, i)));
  const int confirmation = ConfirmationRuns();
  const int p = static_cast<int>(parameters.size());
  if (budget_runs < (p + 2) * RunsPerPoint() + confirmation)
    return fail(fmt::format("budget of {} runs is below the minimum {} ({} θ points × {} runs each + {} for the "
                            "confirmation)",
                            budget_runs, (p + 2) * RunsPerPoint() + confirmation, p + 2, RunsPerPoint(), confirmation));
  if (InitialPoints() * RunsPerPoint() + confirmation > budget_runs)
    return fail(fmt::format("initial_points = {} × {} runs + {} confirmation runs exceed the budget of {}",
                            InitialPoints(), RunsPerPoint(), confirmation, budget_runs));
  if (points_per_iteration < 1) return fail("points_per_iteration must be >= 1");
  if (!(ridge_correlation > 0 && ridge_correlation < 1)) return fail("ridge_correlation must lie in (0, 1)");
  if (mcmc_samples < 100) return fail("mcmc_samples must be >= 100");
  if (budget_wall_s < 0) return fail("budget wall_s must be >= 0");
  return true;
}

std::vector<std::vector<double>> SobolPoints(int dim, int count, int skip) {
  std::unique_ptr<gsl_qrng, decltype(&gsl_qrng_free)> q(gsl_qrng_alloc(gsl_qrng_sobol, dim), &gsl_qrng_free);
  std::vector<double> v(dim);
  for (int i = 0; i < skip; ++i) gsl_qrng_get(q.get(), v.data());
  std::vector<std::vector<double>> out;
  for (int i = 0; i < count; ++i) {
    gsl_qrng_get(q.get(), v.data());
    out.push_back(v);
  }
  return out;
}

namespace {

// Fills the result's parameters, correlation and identifiability from the final posterior.
void Summarise(const CalibrationOptions& o, const PosteriorFit& f, CalibrationResult* r) {
  const int p = static_cast<int>(o.parameters.size());
  const Eigen::MatrixXd& s = f.samples;
  PosteriorSummary& ps = r->posterior;
  ps.samples = static_cast<int>(s.rows());
  ps.acceptance = f.acceptance;
  ps.samples_theta.resize(s.rows(), p);
  for (int i = 0; i < s.rows(); ++i) {
    const std::vector<double> th = ToPhysical(o, s.row(i).transpose());
    for (int j = 0; j < p; ++j) ps.samples_theta(i, j) = th[j];
  }
  const Eigen::RowVectorXd mean = ps.samples_theta.colwise().mean();
  const Eigen::MatrixXd centred = ps.samples_theta.rowwise() - mean;
  const Eigen::MatrixXd cov = centred.transpose() * centred / std::max<Eigen::Index>(1, s.rows() - 1);
  ps.correlation.resize(p, p);
  for (int a = 0; a < p; ++a)
    for (int b = 0; b < p; ++b) ps.correlation(a, b) = cov(a, b) / std::sqrt(cov(a, a) * cov(b, b));
  r->correlation = ps.correlation;
  const std::vector<double> theta_star = ToPhysical(o, f.max.u);
  r->sigma_laplace = Sigmas(o, f.laplace.sd_in_bounds);
  Eigen::VectorXd range(p);
  for (int j = 0; j < p; ++j) range(j) = o.parameters[j].max - o.parameters[j].min;
  r->covariance_laplace = range.asDiagonal() * f.laplace.covariance * range.asDiagonal();
  r->hessian_eigen_ratio = f.laplace.eigenvalues(0) / std::max(f.laplace.eigenvalues(p - 1), 1e-300);
  // A flat direction is a ridge when it mixes parameters; along one parameter's axis it is that
  // parameter left undetermined (flagged below from its posterior spread).
  const bool flat = !f.laplace.full_rank || r->hessian_eigen_ratio < 1e-6;
  bool ridge = p > 1 && flat && f.laplace.eigenvectors.col(0).cwiseAbs().maxCoeff() < 0.99;
  for (int a = 0; a < p; ++a)
    for (int b = a + 1; b < p; ++b)
      if (std::abs(ps.correlation(a, b)) > o.ridge_correlation) ridge = true;
  r->parameters.clear();
  for (int j = 0; j < p; ++j) {
    std::vector<double> col(s.rows());
    for (int i = 0; i < s.rows(); ++i) col[i] = ps.samples_theta(i, j);
    std::sort(col.begin(), col.end());
    ps.mean.push_back(mean(j));
    ps.sd.push_back(std::sqrt(cov(j, j)));
    ps.q025.push_back(gsl_stats_quantile_from_sorted_data(col.data(), 1, col.size(), 0.025));
    ps.q50.push_back(gsl_stats_quantile_from_sorted_data(col.data(), 1, col.size(), 0.5));
    ps.q975.push_back(gsl_stats_quantile_from_sorted_data(col.data(), 1, col.size(), 0.975));
    FitParameter fp;
    fp.name = o.parameters[j].name;
    fp.unit = "1";
    fp.value = theta_star[j];
    fp.sigma = fp.sigma_scaled = ps.sd[j];
    fp.ci95_low = ps.q025[j];
    fp.ci95_high = ps.q975[j];
    fp.at_bound = f.max.u(j) < 1e-6 || f.max.u(j) > 1 - 1e-6;
    const bool undetermined = ps.sd[j] > 0.25 * range(j);
    fp.identifiable = !ridge && !undetermined;
    if (undetermined) fp.note = "posterior spread close to the prior's: the data do not determine it";
    else if (ridge) fp.note = "on a ridge with another parameter: only a combination is determined";
    else if (fp.at_bound) fp.note = "maximum at a bound of the parameter range";
    r->parameters.push_back(fp);
  }
  // Best- and least-determined directions of the posterior (physical units).
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  const Eigen::VectorXd v = eig.eigenvectors().col(0).normalized();
  const Eigen::VectorXd w = eig.eigenvectors().col(p - 1).normalized();
  r->determined_direction.assign(v.data(), v.data() + p);
  r->weak_direction.assign(w.data(), w.data() + p);
  r->determined_value = 0.0;
  for (int j = 0; j < p; ++j) r->determined_value += v(j) * theta_star[j];
  r->determined_sigma = std::sqrt(std::max(eig.eigenvalues()(0), 0.0));
  r->identifiable = std::all_of(r->parameters.begin(), r->parameters.end(), [](const FitParameter& x) { return x.identifiable; });
  if (ridge) {
    std::string combo;
    for (int j = 0; j < p; ++j) combo += fmt::format("{}{:+.4f}·{}", j ? " " : "", v(j), o.parameters[j].name);
    r->identifiability_note = fmt::format("ridge: the data determine {} = {:.5g} ± {:.2g}, not the parameters "
                                          "separately (posterior correlation, Hessian eigenvalue ratio {:.2g})",
                                          combo, r->determined_value, r->determined_sigma, r->hessian_eigen_ratio);
  } else if (!r->identifiable) {
    r->identifiability_note = "some parameters are not determined by the data (see their notes)";
  }
}

void Confirm(const CalibrationOptions& o, Runner& runner, const std::vector<double>& theta_star,
             CalibrationResult* r) {
  const LabTarget& target = o.ConfirmationTarget();
  std::vector<Design> designs;
  for (double wb : target.wb_mm)
    for (std::uint64_t seed : o.confirmation_seeds) designs.push_back({theta_star, wb, seed});
  const std::vector<CalibrationRun> runs = runner.Run(designs, "confirmation", -1);
  CalibrationResult::Confirmation& c = r->confirmation;
  c.done = true;
  int bad = 0;
  const size_t ns = o.confirmation_seeds.size();
  std::vector<int> steady;
  for (int k = 0; k < target.size(); ++k) {
    // Mean of the seeds at this width (inverse-variance weighted).
    double sw = 0.0, swq = 0.0;
    std::string status = "steady";
    for (size_t s = 0; s < ns; ++s) {
      const CalibrationRun& run = runs[k * ns + s];
      if (!run.Used()) {
        status = run.result.status;
        continue;
      }
      const double w = 1.0 / (run.result.q_se_grains_per_s * run.result.q_se_grains_per_s);
      sw += w;
      swq += w * run.result.q_grains_per_s;
    }
    c.wb_mm.push_back(target.wb_mm[k]);
    c.q_lab.push_back(target.q_grains_per_s[k]);
    c.q_lab_se.push_back(std::sqrt(target.q_cov(k, k)));
    c.status.push_back(sw > 0 ? "steady" : status);
    c.q.push_back(sw > 0 ? swq / sw : kCalibrationNaN);
    c.q_se.push_back(sw > 0 ? 1.0 / std::sqrt(sw) : kCalibrationNaN);
    if (sw > 0) steady.push_back(k);
    else ++bad;
  }
  // χ² = dᵀ (Σ_lab + diag σ_conf²)⁻¹ d over the widths with a steady run.
  const int n = static_cast<int>(steady.size());
  Eigen::VectorXd d(n);
  Eigen::MatrixXd cov(n, n);
  for (int a = 0; a < n; ++a) {
    d(a) = c.q_lab[steady[a]] - c.q[steady[a]];
    for (int b = 0; b < n; ++b) cov(a, b) = target.q_cov(steady[a], steady[b]);
    cov(a, a) += c.q_se[steady[a]] * c.q_se[steady[a]];
  }
  c.dof = n;
  c.chi2 = n > 0 ? d.dot(cov.llt().solve(d)) : kCalibrationNaN;
  c.p_value = c.dof > 0 ? gsl_cdf_chisq_Q(c.chi2, c.dof) : kCalibrationNaN;
  if (bad > 0) c.note = fmt::format("{} width(s) without a steady run at θ* are left out of χ²", bad);
}

MisfitSurface ComputeMisfitSurface(const CalibrationOptions& o, const Posterior& post, const Eigen::VectorXd& u_star) {
  constexpr int kGrid = 41;
  const int p = static_cast<int>(o.parameters.size());
  MisfitSurface m;
  const int gridded = std::min(p, 2);
  for (int a = 0; a < gridded; ++a) m.parameters.push_back(o.parameters[a].name);
  auto value = [&](int a, int i) { return o.parameters[a].min + (o.parameters[a].max - o.parameters[a].min) * i / (kGrid - 1.0); };
  for (int i = 0; i < kGrid; ++i) m.x.push_back(value(0, i));
  if (gridded == 2)
    for (int i = 0; i < kGrid; ++i) m.y.push_back(value(1, i));
  const int rows = gridded == 2 ? kGrid : 1;
  double best = std::numeric_limits<double>::infinity();
  for (int jy = 0; jy < rows; ++jy) {
    std::vector<double> row;
    for (int ix = 0; ix < kGrid; ++ix) {
      Eigen::VectorXd u = u_star;
      u(0) = ix / (kGrid - 1.0);
      if (gridded == 2) u(1) = jy / (kGrid - 1.0);
      double chi2 = kCalibrationNaN;
      if (!std::isfinite(post.LogPosterior(u, &chi2))) chi2 = kCalibrationNaN;
      row.push_back(chi2);
      if (std::isfinite(chi2)) best = std::min(best, chi2);
    }
    m.chi2.push_back(row);
  }
  m.chi2_min = std::isfinite(best) ? best : kCalibrationNaN;
  return m;
}

}  // namespace

double RunChi2(const CalibrationRun& run, const LabTarget& lab) {
  if (!run.Used()) return kCalibrationNaN;
  for (int k = 0; k < lab.size(); ++k) {
    if (std::abs(lab.wb_mm[k] - run.design.wb_mm) > 1e-9 * std::max(1.0, std::abs(lab.wb_mm[k]))) continue;
    const double d = run.result.q_grains_per_s - lab.q_grains_per_s[k];
    return d * d / (run.result.q_se_grains_per_s * run.result.q_se_grains_per_s + lab.q_cov(k, k));
  }
  return kCalibrationNaN;
}

CalibrationResult Calibrate(const CalibrationOptions& o, Simulator& simulator, CalibrationState* state,
                            const std::function<void(const CalibrationState&)>& on_state,
                            const std::function<void(const std::string&)>& on_progress) {
  std::string why;
  HOPPER_CHECK(o.Validate(&why)) << why;
  const auto start = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(); };
  auto progress = [&](const std::string& text) {
    LogInfo("calibrate: {}", text);
    if (on_progress) on_progress(text);
  };
  const int p = static_cast<int>(o.parameters.size());
  const auto [wmin, wmax] = std::minmax_element(o.Widths().begin(), o.Widths().end());
  const WidthScale ws{*wmin, *wmax};
  const LabLog lab = MakeLabLog(o, ws);
  const int confirmation_runs = o.ConfirmationRuns();
  Runner runner(o, simulator, state, on_state);
  CalibrationResult result;

  // 1. Initial space-filling design over (θ, W_B) jointly: the Sobol point's last coordinate
  // picks the width, so every initial run has its own θ (the θ-dependence is learnt from
  // InitialPoints() × RunsPerPoint() distinct θ, not from InitialPoints()).
  std::vector<Design> initial;
  const int n_widths = static_cast<int>(o.Widths().size());
  const int n_initial = o.InitialPoints() * n_widths;
  for (const auto& v : SobolPoints(p + 1, n_initial)) {
    const std::vector<double> theta = ToPhysical(o, Eigen::Map<const Eigen::VectorXd>(v.data(), p));
    const int k = std::min(n_widths - 1, static_cast<int>(v[p] * n_widths));
    for (std::uint64_t seed : o.seeds) initial.push_back({theta, o.Widths()[k], seed});
  }
  runner.Run(initial, "initial", 0);
  progress(fmt::format("initial design: {} runs over (θ, W_B)", initial.size()));

  std::vector<double> previous_star;
  std::vector<double> previous_sigma;
  for (int iteration = 1;; ++iteration) {
    const GpSurrogate gp = FitSurrogate(o, runner.done(), ws);
    const Posterior post(gp, lab.w, ws.used(), lab.y, lab.cov, p);
    const PosteriorFit f = AnalysePosterior(post, std::min(o.mcmc_samples, 600), o.seed + iteration);
    CalibrationIteration h;
    h.iteration = iteration;
    h.runs_total = static_cast<int>(runner.done().size());
    h.runs_used = static_cast<int>(std::count_if(runner.done().begin(), runner.done().end(),
                                                 [](const CalibrationRun& r) { return r.Used(); }));
    h.theta_star = ToPhysical(o, f.max.u);
    h.sigma_laplace = Sigmas(o, f.laplace.sd_in_bounds);
    h.log_posterior = f.max.log_posterior;
    h.surrogate_ratio = f.surrogate_ratio;
    h.hyper = gp.hyper();
    // Convergence: θ* steady within 0.2 σ and the surrogate error small against the lab's.
    bool moved = previous_star.empty();
    for (int j = 0; !moved && j < p; ++j) {
      const double sigma = std::max(h.sigma_laplace[j], previous_sigma[j]);
      moved = !(std::abs(h.theta_star[j] - previous_star[j]) < 0.2 * sigma);
    }
    previous_star = h.theta_star;
    previous_sigma = h.sigma_laplace;
    const int runs_left = o.budget_runs - confirmation_runs - static_cast<int>(runner.done().size());
    const int points_left = runs_left / o.RunsPerPoint();
    std::string stop;
    if (!moved && f.surrogate_ratio < o.converge_ratio) {
      stop = "converged";
      result.converged = true;
    } else if (points_left < 1) {
      stop = "budget of runs";
    } else if (o.budget_wall_s > 0 && elapsed() > o.budget_wall_s) {
      stop = "budget of wall time";
    }
    if (!stop.empty()) {
      h.note = "stop: " + stop;
      result.stop_reason = stop;
      result.history.push_back(h);
      break;
    }
    const auto points = ChooseNewPoints(post, f.max.u, f.laplace, f.samples, ThetaPoints(o, runner.done()),
                                        std::min(o.points_per_iteration, points_left));
    if (points.empty()) {
      h.note = "stop: no new informative point";
      result.stop_reason = "no new informative point";
      result.history.push_back(h);
      break;
    }
    std::vector<Design> batch;
    for (const auto& u : points) {
      h.new_points.push_back(ToPhysical(o, Eigen::Map<const Eigen::VectorXd>(u.data(), p)));
      const std::vector<Design> d = DesignsAt(o, h.new_points.back());
      batch.insert(batch.end(), d.begin(), d.end());
    }
    result.history.push_back(h);
    progress(fmt::format("iteration {}: {} runs, θ* = ({}), surrogate/lab variance {:.3g}; {} new θ points",
                         iteration, h.runs_total, fmt::join(h.theta_star, ", "), f.surrogate_ratio, points.size()));
    runner.Run(batch, "refine", iteration);
  }

  // Final posterior on all runs, then the confirmation sweep at θ*.
  result.surrogate = FitSurrogate(o, runner.done(), ws);
  const Posterior post(result.surrogate, lab.w, ws.used(), lab.y, lab.cov, p);
  const PosteriorFit f = AnalysePosterior(post, o.mcmc_samples, o.seed);
  result.log_posterior_max = f.max.log_posterior;
  result.chi2_lab = f.max.chi2;
  result.surrogate_ratio = f.surrogate_ratio;
  Eigen::VectorXd mean;
  Eigen::MatrixXd cov;
  post.Predict(f.max.u, &mean, &cov);
  for (int k = 0; k < mean.size(); ++k) {
    result.surrogate_mean_q.push_back(std::exp(mean(k)));
    result.surrogate_sd_q.push_back(std::exp(mean(k)) * std::sqrt(std::max(cov(k, k), 0.0)));
  }
  Summarise(o, f, &result);
  result.misfit_surface = ComputeMisfitSurface(o, post, f.max.u);
  progress(fmt::format("θ* = ({}); confirmation at the {} widths of the target", fmt::join(ToPhysical(o, f.max.u), ", "),
                       o.ConfirmationTarget().size()));
  Confirm(o, runner, ToPhysical(o, f.max.u), &result);
  result.runs = runner.done();
  result.runs_executed = runner.executed();
  result.runs_cached = runner.cached();
  return result;
}

}  // namespace hopper::fit
