// The calibration loop (docs/calibration.md): finds the simulation parameters θ (e.g. the plate
// friction μ_p and the wall friction μ_w) whose simulated width sweep Q(W_B) matches the lab's,
// with uncertainties, in a fixed budget of simulation runs. It knows nothing of DEM: it calls a
// Simulator with batches of designs (θ, W_B, seed) and gets Q ± σ_Q and a status back.
//
// The loop, with y = ln Q throughout:
// The lab target is a campaign (Q ± σ per width) or the width law fitted to one, evaluated at
// three simulated widths with its propagated covariance (fit/calibration_target.hpp).
//   1. initial design: Sobol points over the θ bounds and the widths jointly (gsl_qrng_sobol);
//   2. surrogate: Gaussian-process regression of ln Q over scaled (θ, W_B) carrying each run's
//      σ_Q/Q (fit/calibration_surrogate.hpp); runs that are not steady are recorded and left out;
//   3. posterior on the surrogate, uniform prior inside the bounds:
//        −2 ln p(θ) = rᵀC⁻¹r + ln|C|,  r_k = ln Q_lab,k − μ(θ, W_B,k),  C = Σ_lab + Σ_sur(θ),
//      Σ_lab the lab covariance of ln Q, Σ_sur(θ) the surrogate's predictive covariance at the lab
//      widths (its own error, correlated across widths). θ* = argmax p (Ceres within the bounds,
//      started from the best of 512 Sobol points); Laplace approximation from the full Hessian
//      of −ln p at θ*, truncated to the bounds (fit/calibration_posterior.hpp); Metropolis
//      samples (seeded) checked against it;
//   4. new runs: θ* and the posterior sample where the surrogate's variance relative to the lab's
//      is largest (where a run reduces the uncertainty of θ most), each at every width; points
//      where most nearby runs failed (kernel-weighted, width 0.1 of the range) are avoided;
//   5. stop when the budget (runs or wall time) leaves room only for the confirmation, or on
//      convergence: θ* moved by < 0.2 σ and the surrogate variance at θ* is < `converge_ratio`
//      of the lab's at every width;
//   6. confirmation sweep at θ* (other seeds) at the widths of the confirmation target (the
//      campaign when given besides a width-law target, else the lab target):
//        χ² = dᵀ (Σ_lab + diag σ_conf²)⁻¹ d,  d_k = Q_lab,k − Q_conf,k,  dof = number of widths
//      with a steady run (for a campaign Σ_lab is diagonal: Σ_k d_k² / (σ_lab,k² + σ_conf,k²)).
// Ridge: |ρ| > ridge_correlation, or the smallest eigenvalue of the Laplace Hessian below
// 1e-6 of the largest along a direction that mixes parameters (no component > 0.99), flags
// `identifiable = false` and reports the combination vᵀθ along the
// best-determined direction v with its σ. A parameter whose posterior σ exceeds 0.25 of its range
// (a uniform prior has 0.29) is also flagged as not determined.
//
//   hopper::fit::CalibrationOptions o;  // parameters, lab target, widths, budget, seeds
//   std::string why; if (!o.Validate(&why)) throw hopper::InputError(why);
//   hopper::fit::CalibrationState state;  // or loaded from a state file (resume)
//   hopper::fit::CalibrationResult r = hopper::fit::Calibrate(o, simulator, &state, save_state);
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "fit/calibration_surrogate.hpp"
#include "fit/fit_report.hpp"

namespace hopper::fit {

constexpr double kCalibrationNaN = std::numeric_limits<double>::quiet_NaN();

// One simulation to run.
struct Design {
  std::vector<double> theta;  // parameter values, in the order of CalibrationOptions::parameters
  double wb_mm = 0.0;         // baffle length W_B [mm]
  std::uint64_t seed = 1;
};

// Its outcome. Only status "steady" with finite Q > 0 and σ_Q > 0 enters the surrogate.
struct SimPoint {
  double q_grains_per_s = kCalibrationNaN;
  double q_se_grains_per_s = kCalibrationNaN;
  std::string status;   // "steady", "clogged", "failed", "timed_out", "not_steady", ...
  std::string message;  // reason, for anything but steady
  double wall_s = 0.0;  // wall time of the run (0 when served from a cache)
  bool cached = false;  // served from a run cache, not executed now
};

class Simulator {
 public:
  virtual ~Simulator() = default;
  // Returns one SimPoint per design, in order. May throw InputError (bad setup) but reports
  // failures of single runs through SimPoint::status.
  virtual std::vector<SimPoint> Run(const std::vector<Design>& batch) = 0;
};

struct CalibrationParameter {
  std::string key;   // scene key, e.g. "contact.plate_friction"
  std::string name;  // short name, e.g. "mu_p"
  double min = 0.0, max = 1.0;
};

// The lab target: ln Q at the lab widths with its covariance.
struct LabTarget {
  std::vector<double> wb_mm;
  std::vector<double> q_grains_per_s;
  Eigen::MatrixXd q_cov;  // covariance of Q [grains²/s²] (diagonal for a campaign table)
  std::string source;     // what it was read from
  std::string kind = "campaign";  // "campaign" or "width_fit" (fit/calibration_target.hpp)
  int size() const { return static_cast<int>(wb_mm.size()); }
};

struct CalibrationOptions {
  std::vector<CalibrationParameter> parameters;
  LabTarget lab;                          // the misfit's target (campaign, or width law: calibration_target.hpp)
  LabTarget confirmation_lab;             // compared with the confirmation sweep (empty: `lab`)
  std::vector<double> widths_mm;          // W_B of the simulated runs (empty: the lab's)
  std::vector<std::uint64_t> seeds{1};    // seeds of every design point
  std::vector<std::uint64_t> confirmation_seeds{1001};
  int budget_runs = 50;                   // simulation runs in all, confirmation included
  double budget_wall_s = 0.0;             // 0: no limit
  int initial_points = 0;                 // θ points of the Sobol design (0: automatic)
  int points_per_iteration = 2;           // θ* and the most informative posterior sample
  double converge_ratio = 0.1;            // surrogate / lab variance at θ* to stop early
  double ridge_correlation = 0.95;
  int mcmc_samples = 4000;                // after as many burn-in steps
  std::uint64_t seed = 1;                 // MCMC and candidate choice

  // Widths actually simulated.
  const std::vector<double>& Widths() const { return widths_mm.empty() ? lab.wb_mm : widths_mm; }
  int RunsPerPoint() const { return static_cast<int>(Widths().size() * seeds.size()); }
  const LabTarget& ConfirmationTarget() const { return confirmation_lab.size() > 0 ? confirmation_lab : lab; }
  int ConfirmationRuns() const { return static_cast<int>(ConfirmationTarget().size() * confirmation_seeds.size()); }
  int InitialPoints() const;
  bool Validate(std::string* why) const;
};

// One run of the calibration (a design and its outcome).
struct CalibrationRun {
  int iteration = 0;     // 0: initial design; -1: confirmation
  std::string role;      // "initial", "refine", "confirmation"
  Design design;
  SimPoint result;
  bool Used() const;     // enters the surrogate
};

// Everything needed to continue an interrupted calibration: the runs done so far. Replaying the
// deterministic loop over them reproduces every decision, so the result does not depend on when
// the calibration was interrupted.
struct CalibrationState {
  std::vector<CalibrationRun> runs;
  std::string fingerprint;  // of the calibration input, set by the caller; checked on resume
};
nlohmann::json ToJson(const CalibrationState& state);
CalibrationState StateFromJson(const nlohmann::json& j);  // throws InputError on a malformed state

struct PosteriorSummary {
  int samples = 0;
  double acceptance = 0.0;
  std::vector<double> mean, sd, q025, q50, q975;
  Eigen::MatrixXd correlation;
  Eigen::MatrixXd samples_theta;  // samples × parameters
};

struct CalibrationIteration {
  int iteration = 0;
  int runs_total = 0;      // runs so far (this iteration's included)
  int runs_used = 0;       // of which steady
  std::vector<double> theta_star, sigma_laplace;
  double log_posterior = 0.0;
  double surrogate_ratio = 0.0;  // max_k Σ_sur,kk / Σ_lab,kk at θ*
  GpHyperparameters hyper;
  std::vector<std::vector<double>> new_points;
  std::string note;
};

// χ²(θ) = rᵀC⁻¹r of the surrogate mean against the lab target (C = Σ_lab + Σ_sur(θ), the misfit
// of the posterior without its ln|C| term) on a grid over the bounds of the first two parameters
// (the others at θ*): chi2[j][i] at (x[i], y[j]); one parameter: y empty and a single row.
struct MisfitSurface {
  std::vector<std::string> parameters;  // names of the gridded parameters
  std::vector<double> x, y;             // grid values (physical units)
  std::vector<std::vector<double>> chi2;
  double chi2_min = kCalibrationNaN;    // smallest value on the grid
};

struct CalibrationResult {
  bool converged = false;      // stopped on convergence rather than on budget
  std::string stop_reason;
  std::vector<FitParameter> parameters;  // value = θ*, sigma = posterior sd, ci95 = 2.5/97.5 %
  Eigen::MatrixXd correlation;           // posterior (MCMC)
  Eigen::MatrixXd covariance_laplace;    // physical units
  std::vector<double> sigma_laplace;
  bool identifiable = true;
  std::string identifiability_note;
  std::vector<double> determined_direction;  // unit vector v (physical units) of the best-determined combination
  double determined_value = kCalibrationNaN, determined_sigma = kCalibrationNaN;
  std::vector<double> weak_direction;        // the least-determined direction
  double hessian_eigen_ratio = kCalibrationNaN;  // smallest / largest eigenvalue (scaled θ)
  PosteriorSummary posterior;
  double log_posterior_max = 0.0;
  double chi2_lab = 0.0;       // rᵀC⁻¹r at θ*
  double surrogate_ratio = 0.0;
  GpSurrogate surrogate;
  std::vector<double> surrogate_mean_q, surrogate_sd_q;  // Q at the lab widths at θ*
  MisfitSurface misfit_surface;  // on the final surrogate, 41 points per gridded parameter
  std::vector<CalibrationRun> runs;  // all, in order
  int runs_executed = 0;       // executed now (not from the state or a cache)
  int runs_cached = 0;
  std::vector<CalibrationIteration> history;
  // Confirmation sweep at θ*.
  struct Confirmation {
    bool done = false;
    std::vector<double> wb_mm, q, q_se, q_lab, q_lab_se;
    std::vector<std::string> status;
    double chi2 = kCalibrationNaN;
    int dof = 0;
    double p_value = kCalibrationNaN;
    std::string note;
  } confirmation;
};

// Runs (or, from `state`, continues) the calibration. `on_state` is called after every batch
// (save the state there). Throws NumericalError when no surrogate can be built (e.g. all runs
// failed).
CalibrationResult Calibrate(const CalibrationOptions& options, Simulator& simulator, CalibrationState* state,
                            const std::function<void(const CalibrationState&)>& on_state = {},
                            const std::function<void(const std::string&)>& on_progress = {});

// A run's own misfit against the lab target: (Q_sim − Q_lab(W_B))² / (σ_sim² + σ_lab²) where the
// target has the run's W_B and the run is steady; NaN otherwise.
double RunChi2(const CalibrationRun& run, const LabTarget& lab);

// JSON of the result (without provenance). Key names are documented in docs/calibration.md.
nlohmann::json ToJson(const CalibrationResult& result, const CalibrationOptions& options);

// Sobol points in [0, 1]^dim (GSL), skipping the first `skip`.
std::vector<std::vector<double>> SobolPoints(int dim, int count, int skip = 0);

}  // namespace hopper::fit
