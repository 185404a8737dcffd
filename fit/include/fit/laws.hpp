// The flow laws of docs/fitting.md as Ceres residual functors, one functor per law.
//
// Units are those the lab uses, stated in every name: outlet width D and half-width R in mm,
// baffle length W_B in mm, grain diameter d in mm, in-plane gravity g* in m/s², flow rate Q in
// grains/s. Every law has exactly three parameters, each its own Ceres parameter block of size 1,
// so that any one of them can be held constant (Beverloo's exponent, the width law's Q0) and
// bounded on its own:
//
//   Beverloo (2D)   Q = C sqrt(g*) (D - k d)^n                 n = 3/2 unless freed
//                   C in grains s^-1 (m s^-2)^-1/2 mm^-n, k dimensionless (k >= 0)
//   Janda           Q = C' sqrt(g*) (1 - a1 exp(-R/a2)) R^{3/2}   R = D/2
//                   C' in grains s^-1 (m s^-2)^-1/2 mm^-3/2, a1 dimensionless, a2 in mm (a2 > 0)
//   saturating      y = y0 (1 + b1 exp(-W_B/(b2 d)))
//                   y0 in the unit of y, b1 and b2 dimensionless (b2 > 0); it is the width law
//                   (Q0, β1, β2), the outlet-centre velocity law (v0, γ1, γ2) and the transition
//                   height law (H0, λ1, λ2).
//
// Each residual is (model - measured) / sigma, sigma being the standard error of the measured
// value (1 for an unweighted fit), so the sum of squared residuals is χ².
//
// References: W. A. Beverloo, H. A. Leniger, J. van de Velde, Chem. Eng. Sci. 15, 260 (1961)
// (2D form with exponent 3/2: e.g. C. Mankoc et al., Granular Matter 9, 407 (2007));
// A. Janda, I. Zuriguel, D. Maza, Phys. Rev. Lett. 108, 248001 (2012);
// the width law: docs/fitting.md and the source study's lab values Q0 = 477 s^-1, β1 = 0.29, β2 = 1.3.
//
// The usual mistakes: writing the 3D exponent 5/2 for a quasi-2D hopper; using g = 9.8 m/s²
// instead of the in-plane g* = 9.8 sin 15° = 2.536 m/s²; mixing R and D in Janda's law (the
// law uses the half-width R); letting D - k d become negative (the Beverloo functor then returns
// false, which Ceres treats as a step that cannot be evaluated, never NaN).
//
//   auto* cost = new ceres::AutoDiffCostFunction<hopper::fit::BeverlooResidual, 1, 1, 1, 1>(
//       new hopper::fit::BeverlooResidual(18.0, 2.0, 2.536, 477.0, 5.0));
//   problem.AddResidualBlock(cost, nullptr, &c, &k, &n);
#pragma once

#include <ceres/ceres.h>

#include <array>
#include <cmath>
#include <string>
#include <string_view>

namespace hopper::fit {

// The laws `hopper fit` knows. kWidth, kVelocity and kHeight share the saturating form.
enum class Law { kBeverloo, kJanda, kWidth, kVelocity, kHeight };

const char* ToString(Law law);
// Accepts "beverloo", "janda", "width", "velocity", "height"; false for anything else.
bool ParseLaw(std::string_view text, Law* law);
// "beverloo|janda|width|velocity|height", for help texts and error messages.
const char* LawSpellings();

// Static description of a law: parameter names and units, the equation, the default columns.
struct LawInfo {
  Law law;
  const char* equation;
  std::array<const char*, 3> parameter_names;
  std::array<const char*, 3> parameter_units;  // "y" stands for the unit of the fitted quantity
  const char* x_name;                          // D_mm or W_B_mm
  const char* default_x_column;
  const char* default_y_column;
  const char* default_sigma_column;
  const char* default_y_unit;
};
const LawInfo& GetLawInfo(Law law);

// Beverloo's law in 2D: Q = C sqrt(g*) (D - k d)^n. Parameters: C, k, n.
struct BeverlooResidual {
  BeverlooResidual(double outlet_mm, double grain_mm, double g_star_m_s2, double rate_grains_per_s,
                   double sigma_grains_per_s)
      : outlet_mm_(outlet_mm),
        grain_mm_(grain_mm),
        g_star_m_s2_(g_star_m_s2),
        rate_grains_per_s_(rate_grains_per_s),
        sigma_grains_per_s_(sigma_grains_per_s) {}

  template <typename T>
  static bool Model(const T& c, const T& k, const T& n, double outlet_mm, double grain_mm, double g_star_m_s2,
                    T* rate) {
    const T free_width_mm = outlet_mm - k * grain_mm;
    if (!(free_width_mm > 0.0)) return false;  // D <= k d: the law cannot be evaluated
    using std::pow;
    using std::sqrt;
    *rate = c * sqrt(g_star_m_s2) * pow(free_width_mm, n);
    return true;
  }

  template <typename T>
  bool operator()(const T* c, const T* k, const T* n, T* residual) const {
    T rate;
    if (!Model(c[0], k[0], n[0], outlet_mm_, grain_mm_, g_star_m_s2_, &rate)) return false;
    residual[0] = (rate - rate_grains_per_s_) / sigma_grains_per_s_;
    return true;
  }

  const double outlet_mm_;
  const double grain_mm_;
  const double g_star_m_s2_;
  const double rate_grains_per_s_;
  const double sigma_grains_per_s_;
};

// Janda et al. (2012): Q = C' sqrt(g*) (1 - a1 exp(-R/a2)) R^{3/2}, R = D/2. Parameters: C', a1, a2.
struct JandaResidual {
  JandaResidual(double outlet_mm, double g_star_m_s2, double rate_grains_per_s, double sigma_grains_per_s)
      : outlet_mm_(outlet_mm),
        g_star_m_s2_(g_star_m_s2),
        rate_grains_per_s_(rate_grains_per_s),
        sigma_grains_per_s_(sigma_grains_per_s) {}

  template <typename T>
  static bool Model(const T& c, const T& a1, const T& a2_mm, double outlet_mm, double g_star_m_s2, T* rate) {
    if (!(a2_mm > 0.0)) return false;
    using std::exp;
    const double half_width_mm = 0.5 * outlet_mm;
    *rate = c * std::sqrt(g_star_m_s2) * (1.0 - a1 * exp(-half_width_mm / a2_mm)) * std::pow(half_width_mm, 1.5);
    return true;
  }

  template <typename T>
  bool operator()(const T* c, const T* a1, const T* a2_mm, T* residual) const {
    T rate;
    if (!Model(c[0], a1[0], a2_mm[0], outlet_mm_, g_star_m_s2_, &rate)) return false;
    residual[0] = (rate - rate_grains_per_s_) / sigma_grains_per_s_;
    return true;
  }

  const double outlet_mm_;
  const double g_star_m_s2_;
  const double rate_grains_per_s_;
  const double sigma_grains_per_s_;
};

// Saturating exponential in the baffle length: y = y0 (1 + b1 exp(-W_B/(b2 d))).
// Parameters: y0 (unit of y), b1, b2 (dimensionless). The width law when y = Q.
struct SaturatingResidual {
  SaturatingResidual(double baffle_mm, double grain_mm, double value, double sigma)
      : baffle_mm_(baffle_mm), grain_mm_(grain_mm), value_(value), sigma_(sigma) {}

  template <typename T>
  static bool Model(const T& y0, const T& b1, const T& b2, double baffle_mm, double grain_mm, T* value) {
    if (!(b2 > 0.0)) return false;
    using std::exp;
    *value = y0 * (1.0 + b1 * exp(-baffle_mm / (b2 * grain_mm)));
    return true;
  }

  template <typename T>
  bool operator()(const T* y0, const T* b1, const T* b2, T* residual) const {
    T value;
    if (!Model(y0[0], b1[0], b2[0], baffle_mm_, grain_mm_, &value)) return false;
    residual[0] = (value - value_) / sigma_;
    return true;
  }

  const double baffle_mm_;
  const double grain_mm_;
  const double value_;  // measured y, in its own unit
  const double sigma_;  // standard error of y, same unit
};

// The model of `law` at one point, for plain doubles (x is D_mm or W_B_mm). Returns false where
// the law cannot be evaluated (D <= k d, a2 <= 0, b2 <= 0).
bool EvaluateLaw(Law law, const std::array<double, 3>& p, double x, double grain_mm, double g_star_m_s2, double* y);

// A new autodiff cost function (owned by the caller or a ceres::Problem) for one data point.
ceres::CostFunction* MakeCostFunction(Law law, double x, double grain_mm, double g_star_m_s2, double y, double sigma);

}  // namespace hopper::fit
