// Fitting a flow law (fit/laws.hpp) to a table of measurements with Ceres: automatic starting
// values, weights from the measured standard errors, optional robust loss, physical bounds,
// covariance, goodness of fit and identifiability flags, all returned in a FitReport.
//
// Bounds (where the physics needs them, and to keep a degenerate fit finite): Beverloo k >= 0 and
// k <= (1 - 1e-9) min_i D_i/d_i so that D - k d stays positive, n in [0.5, 5]; Janda a1 <= 1
// (Q > 0 for every R), a2 in [1e-3, 1e3] mm; saturating b1 in [-1, 1e3] (y > 0 at W_B = 0),
// b2 in [1e-3, 1e3]. A parameter that ends at a bound is reported as not identifiable.
//
// Starting values (so a user never has to guess): every law is linear in its amplitude(s) once
// its one nonlinear parameter is fixed (k for Beverloo, a2 for Janda, b2 for the saturating
// law). StartingValues() scans that parameter on a grid (linear in k over its bounds; 400
// logarithmic steps of a2 in [1e-2, 1e3] mm and of b2 in [1e-3, 1e3]) and solves the weighted
// linear least squares for the amplitudes at each grid point, keeping the best χ². When the user
// gives starting values, FitLaw solves from both and keeps the lower cost (FitReport::start_source).
//
//   hopper::fit::FitData data;          // x = D_mm, y = Q_grains_per_s, sigma = Q_se_grains_per_s
//   data.x = {...}; data.y = {...}; data.sigma = {...}; data.grain_mm = {2.0, 2.0, ...};
//   hopper::fit::FitOptions options;
//   options.law = hopper::fit::Law::kBeverloo;
//   std::string why;
//   if (!options.Validate(&why)) throw hopper::InputError(why);
//   hopper::fit::FitReport report = hopper::fit::FitLaw(data, options);
//   if (!report.converged) ...;        // report.termination, report.message
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/units.hpp"
#include "fit/fit_report.hpp"
#include "fit/laws.hpp"

namespace hopper::fit {

// One table of measurements. All vectors have the same length; `sigma` may be empty
// (unweighted fit); `grain_mm` may hold one value for all points.
struct FitData {
  std::vector<double> x;         // D_mm (Beverloo, Janda) or W_B_mm (saturating laws)
  std::vector<double> y;         // measured quantity (Q in grains/s for the flow-rate laws)
  std::vector<double> sigma;     // standard error of y (same unit), or empty
  std::vector<double> grain_mm;  // grain diameter d per point, or a single value
  std::vector<int> line;         // input file line of each point (optional, for reports)
  std::string x_name, y_name;    // column names for messages ("" = the law's D_mm / W_B_mm and "y")

  int size() const { return static_cast<int>(x.size()); }
  double Grain(int i) const { return grain_mm.size() == 1 ? grain_mm[0] : grain_mm[i]; }
  bool weighted() const { return !sigma.empty(); }
};

enum class LossKind { kNone, kHuber, kCauchy };
const char* ToString(LossKind loss);
bool ParseLoss(std::string_view text, LossKind* loss);  // "none", "huber", "cauchy"

// How y0 (Q0, v0, H0) of a saturating law is obtained.
enum class Y0Mode { kFit, kWideMean };
const char* ToString(Y0Mode mode);
bool ParseY0Mode(std::string_view text, Y0Mode* mode);  // "fit", "wide-mean"

struct FitOptions {
  Law law = Law::kBeverloo;
  double g_star_m_s2 = StudyInPlaneGravity_m_s2();  // 9.8 sin 15° = 2.5364 m/s² (core/units.hpp)
  std::string y_unit;           // unit of y in reports; "" = the law's default
  bool free_exponent = false;   // Beverloo: fit n instead of holding it at `exponent`
  double exponent = 1.5;        // Beverloo n when held constant
  Y0Mode y0_mode = Y0Mode::kFit;
  double wide_min_mm = 20.0;    // wide hoppers for kWideMean: W_B >= wide_min_mm
  LossKind loss = LossKind::kNone;
  double loss_scale = 1.345;    // in units of the normalised residual (σ)
  std::array<std::optional<double>, 3> start;  // user starting values (law order); unset = automatic
  int max_iterations = 200;
  double max_relative_sigma = 1.0;  // identifiability rule (3), see fit_report.hpp

  // false with a message naming the option, the value and the rule.
  bool Validate(std::string* why) const;
};

// The minimum number of points for `options` (free parameters + 1, so that dof >= 1).
int MinimumPoints(const FitOptions& options);

// Checks the data against the options: sizes, finite values, σ > 0, d > 0, x > 0, y >= 0 (every
// law describes a non-negative quantity: a negative flow rate, speed or height is not physical),
// magnitudes within 1e-100..1e100 (their squares must not over- or underflow), enough points,
// wide hoppers present for kWideMean. Throws InputError naming `source` (the file), the line, the
// column and the value.
void CheckFitData(const FitData& data, const FitOptions& options, const std::string& source);

// Automatic starting values in the law's parameter order (see the file comment). y0 of a
// saturating law is taken from `fixed_y0` when given.
std::array<double, 3> StartingValues(const FitData& data, const FitOptions& options,
                                     std::optional<double> fixed_y0 = std::nullopt);

// y0 fixed to the mean of the wide hoppers (x >= wide_min_mm): weighted mean with σ = 1/sqrt(Σ 1/σ_i²)
// for weighted data, plain mean with σ = sd/sqrt(m) otherwise. Sets *count to the points used.
double WideMean(const FitData& data, double wide_min_mm, double* sigma, int* count);

// Standard errors from a pooled relative repeat scatter, for tables whose per-row standard
// errors rest on a few repeats (a σ from 4 repeats is itself uncertain by ~40 % and can come out
// several times too small): s² = Σ (n_i - 1)(sd_i/y_i)² / Σ (n_i - 1) and σ_i = s |y_i| / sqrt(n_i).
// Assumes one relative scatter for every row (true of flow rates, whose scatter scales with Q).
// Rows with n_i < 2 add no degrees of freedom but get a σ. Throws InputError (naming `source`)
// when no row has n_i >= 2 or a value is not usable.
std::vector<double> PooledRelativeSigma(const std::vector<double>& y, const std::vector<double>& sd,
                                        const std::vector<double>& n_used, const std::string& source,
                                        double* pooled_relative_sd, int* pooled_dof);

// Fits the law. Input problems throw InputError (call CheckFitData first for file-aware messages);
// numerical failure is reported in the FitReport (converged = false), never thrown. A solve that
// stops at its starting values without a single step while the (scale-free) gradient there is
// not zero is not converged: termination "NO_PROGRESS" (Ceres' tolerances are absolute, so at
// large magnitudes it may declare convergence at the start).
FitReport FitLaw(const FitData& data, const FitOptions& options);

}  // namespace hopper::fit
