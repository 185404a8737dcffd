// Material mixing, Hertz contact duration and the time-step rule (see sim/material.hpp).
#include "sim/material.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>

#include <fmt/format.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_odeiv2.h>
#include <gsl/gsl_roots.h>

#include "core/error.hpp"

namespace hopper::sim {

const char* ToString(RestitutionMapping mapping) {
  return mapping == RestitutionMapping::kHertzExact ? "hertz_exact" : "linear_spring";
}

bool ParseRestitutionMapping(const std::string& keyword, RestitutionMapping* mapping) {
  if (keyword == "hertz_exact") {
    *mapping = RestitutionMapping::kHertzExact;
    return true;
  }
  if (keyword == "linear_spring") {
    *mapping = RestitutionMapping::kLinearSpring;
    return true;
  }
  return false;
}

namespace {

// x'' = −x^{3/2} − c x^{1/4} x' with c = sqrt(3/2) d (see material.hpp).
int DampedHertzRhs(double /*s*/, const double y[], double dydt[], void* params) {
  const double c = *static_cast<const double*>(params);
  const double x = y[0] > 0.0 ? y[0] : 0.0;
  double f = x * std::sqrt(x) + c * std::sqrt(std::sqrt(x)) * y[1];
  if (f < 0.0) f = 0.0;  // no cohesion
  dydt[0] = y[1];
  dydt[1] = -f;
  return GSL_SUCCESS;
}

double RestitutionFromDamping(double d) {
  if (d <= 0.0) return 1.0;
  double c = std::sqrt(1.5) * d;
  gsl_odeiv2_system system = {DampedHertzRhs, nullptr, 2, &c};
  gsl_odeiv2_driver* driver = gsl_odeiv2_driver_alloc_y_new(&system, gsl_odeiv2_step_rk8pd, 1e-4, 1e-12, 1e-12);
  double s = 0.0, y[2] = {0.0, 1.0};
  const double ds = 1e-3;  // dimensionless contact time is O(3)
  double e = 0.0;
  for (int k = 0; k < 200000; ++k) {
    const double prev_y[2] = {y[0], y[1]};
    const double prev_s = s;
    const int status = gsl_odeiv2_driver_apply(driver, &s, prev_s + ds, y);
    HOPPER_CHECK(status == GSL_SUCCESS) << "GSL ODE status " << status;
    const double force = (y[0] > 0.0 ? y[0] * std::sqrt(y[0]) + c * std::sqrt(std::sqrt(y[0])) * y[1] : -1.0);
    if (force <= 0.0 && y[1] < 0.0) {
      // The force vanished inside this interval: refine by bisection on the interval's start.
      double lo = 0.0, hi = ds;
      double ylo[2] = {prev_y[0], prev_y[1]};
      for (int it = 0; it < 60; ++it) {
        const double mid = 0.5 * (lo + hi);
        double yy[2] = {ylo[0], ylo[1]};
        double ss = prev_s + lo;
        gsl_odeiv2_driver_reset(driver);
        gsl_odeiv2_driver_apply(driver, &ss, prev_s + mid, yy);
        const double fm = yy[0] > 0.0 ? yy[0] * std::sqrt(yy[0]) + c * std::sqrt(std::sqrt(yy[0])) * yy[1] : -1.0;
        if (fm > 0.0) {
          lo = mid;
          ylo[0] = yy[0];
          ylo[1] = yy[1];
        } else {
          hi = mid;
          e = -yy[1];
        }
      }
      if (e == 0.0) e = -y[1];
      break;
    }
  }
  gsl_odeiv2_driver_free(driver);
  return e;
}

}  // namespace

double HertzRestitutionOfBeta(double beta) { return RestitutionFromDamping(-2.0 * kSqrtFiveSixths * beta); }

namespace {

double LinearSpringBeta(double restitution) {
  const double l = std::log(restitution);
  return l / std::sqrt(l * l + kKernelPi * kKernelPi);
}

double SolveHertzBeta(double restitution) {
  struct Target {
    double e;
  } target{restitution};
  gsl_function f;
  f.function = [](double beta, void* p) { return HertzRestitutionOfBeta(beta) - static_cast<Target*>(p)->e; };
  f.params = &target;
  // e(β) decreases monotonically from 1 at β = 0. The linear-spring β is not enough damping for
  // Hertz (it rebounds with more than e), so start the bracket there and widen it until e(lo) < e.
  double lo = LinearSpringBeta(restitution), hi = 0.0;
  for (int it = 0; it < 60 && HertzRestitutionOfBeta(lo) >= restitution; ++it) lo *= 1.5;
  // Not bracketed (e far below 1e-6: the computed e(beta) does not reach it): a status, not GSL's abort.
  if (HertzRestitutionOfBeta(lo) >= restitution)
    throw NumericalError(fmt::format("restitution {:.6g}: no Hertz damping found that gives so small a rebound "
                                     "(expected restitution >= 1e-6)", restitution));
  gsl_root_fsolver* solver = gsl_root_fsolver_alloc(gsl_root_fsolver_brent);
  gsl_root_fsolver_set(solver, &f, lo, hi);
  double beta = 0.5 * (lo + hi);
  for (int it = 0; it < 200; ++it) {
    gsl_root_fsolver_iterate(solver);
    beta = gsl_root_fsolver_root(solver);
    const double a = gsl_root_fsolver_x_lower(solver), b = gsl_root_fsolver_x_upper(solver);
    if (gsl_root_test_interval(a, b, 1e-13, 0.0) == GSL_SUCCESS) break;
  }
  gsl_root_fsolver_free(solver);
  return beta;
}

}  // namespace

double HertzBetaForRestitution(double restitution) {
  HOPPER_CHECK(restitution > 0.0 && restitution <= 1.0) << "e = " << restitution;
  if (restitution >= 1.0) return 0.0;
  static std::mutex mutex;
  static std::map<double, double> solved;  // e → β
  std::lock_guard<std::mutex> lock(mutex);
  auto it = solved.find(restitution);
  if (it == solved.end()) it = solved.emplace(restitution, SolveHertzBeta(restitution)).first;
  return it->second;
}

double DampingBeta(double restitution, RestitutionMapping mapping) {
  return mapping == RestitutionMapping::kHertzExact ? HertzBetaForRestitution(restitution)
                                                    : LinearSpringBeta(restitution);
}

HertzMindlinParams FromMaterials(const Material& a, const Material& b, double restitution, double mu,
                                 RestitutionMapping mapping) {
  HertzMindlinParams p;
  const double inv_e = (1.0 - a.poisson_ratio * a.poisson_ratio) / a.youngs_modulus_Pa +
                       (1.0 - b.poisson_ratio * b.poisson_ratio) / b.youngs_modulus_Pa;
  const double inv_g = 2.0 * (2.0 - a.poisson_ratio) * (1.0 + a.poisson_ratio) / a.youngs_modulus_Pa +
                       2.0 * (2.0 - b.poisson_ratio) * (1.0 + b.poisson_ratio) / b.youngs_modulus_Pa;
  p.e_star_Pa = 1.0 / inv_e;
  p.g_star_Pa = 1.0 / inv_g;
  p.beta = DampingBeta(restitution, mapping);
  p.mu = mu;
  p.restitution = restitution;
  p.tangential_ratio = std::sqrt(4.0 * p.g_star_Pa / p.e_star_Pa);
  return p;
}

HertzMindlinParams FromMaterial(double youngs_modulus_Pa, double poisson_ratio, double restitution, double mu,
                                RestitutionMapping mapping) {
  const Material m{youngs_modulus_Pa, poisson_ratio};
  return FromMaterials(m, m, restitution, mu, mapping);
}

double HertzMaxOverlap_m(const HertzMindlinParams& p, double r_star_m, double m_star_kg, double impact_speed_m_s) {
  // ½ m* v² = ∫ 4/3 E* √R* δ^{3/2} dδ = 8/15 E* √R* δ_max^{5/2}
  return std::pow(15.0 * m_star_kg * impact_speed_m_s * impact_speed_m_s / (16.0 * p.e_star_Pa * std::sqrt(r_star_m)),
                  0.4);
}

double HertzContactTime_s(const HertzMindlinParams& p, double r_star_m, double m_star_kg, double impact_speed_m_s) {
  return kHertzDurationConstant * HertzMaxOverlap_m(p, r_star_m, m_star_kg, impact_speed_m_s) / impact_speed_m_s;
}

double DampedStabilityLimit(double zeta) { return 2.0 * (std::sqrt(1.0 + zeta * zeta) - zeta); }

namespace {

// The bound of one kind of contact (see material.hpp), for steps_per_contact steps per contact.
double ContactStepBound_s(const HertzMindlinParams& p, double r_star_m, double m_star_kg, double v, bool tangential,
                          double steps_per_contact) {
  const double resolution = HertzContactTime_s(p, r_star_m, m_star_kg, v) / steps_per_contact;
  const double delta_max = HertzMaxOverlap_m(p, r_star_m, m_star_kg, v);
  const double omega_n = std::sqrt(2.0 * p.e_star_Pa * std::sqrt(r_star_m * delta_max) / m_star_kg);
  const double zeta_n = -kSqrtFiveSixths * p.beta;
  double omega_dt = DampedStabilityLimit(zeta_n) / omega_n;
  if (tangential) {
    const double sqrt_seven_halves = std::sqrt(3.5);  // m_t = 2/7 m*
    omega_dt = std::min(omega_dt, DampedStabilityLimit(sqrt_seven_halves * zeta_n) /
                                      (p.tangential_ratio * sqrt_seven_halves * omega_n));
  }
  const double stability = kDampedStabilityFraction * omega_dt * (kStepsPerContact / steps_per_contact);
  return std::min(resolution, stability);
}

}  // namespace

double StableTimeStep_s(const HertzMindlinParams& gg, const HertzMindlinParams* gw, double r_min_m, double m_min_kg,
                        double impact_speed_m_s, bool tangential, double steps_per_contact) {
  double dt = ContactStepBound_s(gg, 0.5 * r_min_m, 0.5 * m_min_kg, impact_speed_m_s, tangential, steps_per_contact);
  if (gw != nullptr)
    dt = std::min(dt, ContactStepBound_s(*gw, r_min_m, m_min_kg, impact_speed_m_s, tangential, steps_per_contact));
  return dt;
}

bool ValidateMaterial(const Material& m, const std::string& name, std::string* why) {
  if (!(m.youngs_modulus_Pa > 0.0) || !std::isfinite(m.youngs_modulus_Pa)) {
    *why = fmt::format("{}.youngs_modulus_Pa = {} violates 0 < E < inf", name, m.youngs_modulus_Pa);
    return false;
  }
  if (!(m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5)) {
    *why = fmt::format("{}.poisson_ratio = {} violates -1 < nu < 0.5", name, m.poisson_ratio);
    return false;
  }
  return true;
}

bool ValidateContact(double restitution, double mu, const std::string& name, std::string* why) {
  if (!(restitution > 0.0 && restitution <= 1.0)) {
    *why = fmt::format("{} restitution = {} violates 0 < e <= 1", name, restitution);
    return false;
  }
  if (!(mu >= 0.0) || !std::isfinite(mu)) {
    *why = fmt::format("{} friction = {} violates 0 <= mu < inf", name, mu);
    return false;
  }
  return true;
}

}  // namespace hopper::sim
