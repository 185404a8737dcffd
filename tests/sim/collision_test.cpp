// Binary collisions through the full solver against analytic results: head-on restitution of
// grain–grain and grain–wall impacts, the Hertz contact duration, the rebound of the
// The linear-spring mapping (docs/model.md) against an independent GSL integration, oblique impacts in
// the sliding (Coulomb-limited, exact) and sticking (Mindlin) regimes, free fall, the static
// overlap of a grain resting on a wall, and energy conservation of an elastic gas.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <tuple>

#include <gsl/gsl_errno.h>
#include <gsl/gsl_odeiv2.h>

#include "core/units.hpp"
#include "sim/material.hpp"
#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

constexpr double kR = 1e-3, kRho = 7800.0;

struct Impact {
  double restitution = 0.0;  // normal rebound speed / approach speed
  double duration_s = 0.0;   // time with overlap > 0
  double vx_after = 0.0, omega_after = 0.0;
};

SolverOptions ImpactOptions(double e, double mu, double dt) {
  SolverOptions o;
  o.time_step_s = dt;
  o.restitution = o.wall_restitution = e;
  o.friction = o.wall_friction = mu;
  if (mu == 0.0) o.contact_model = "hertz_frictionless";
  return o;
}

// Grain 0 falls on the wall y = 0 with velocity (vt, −vn), or hits grain 1 head-on (wall = false).
Impact RunImpact(bool wall, double e, double mu, double vn, double vt, double dt,
                 RestitutionMapping mapping = RestitutionMapping::kHertzExact) {
  World w;
  if (wall) {
    w.particles.Add(0.0, kR + 2e-6, kR, kRho, vt, -vn);
    w.walls.push_back({-0.05, 0.0, 0.05, 0.0});
  } else {
    w.particles.Add(-kR - 1e-6, 0.0, kR, kRho, 0.5 * vn, 0.0);
    w.particles.Add(kR + 1e-6, 0.0, kR, kRho, -0.5 * vn, 0.0);
  }
  SolverOptions o = ImpactOptions(e, mu, dt);
  o.restitution_mapping = mapping;
  Solver s(std::move(w), o);
  Impact out;
  int touching_steps = 0;
  bool started = false;
  for (int k = 0; k < 2000000; ++k) {
    EXPECT_TRUE(s.Step().ok());
    const bool touching = s.max_overlap_m() > 0.0;
    if (touching) {
      started = true;
      ++touching_steps;
    } else if (started) {
      break;
    }
  }
  const Particles& p = s.particles();
  if (wall) {
    out.restitution = p.vy_m_s[0] / vn;
    out.vx_after = p.vx_m_s[0];
    out.omega_after = p.omega_rad_s[0];
  } else {
    out.restitution = (p.vx_m_s[s.IndexOfId(1)] - p.vx_m_s[s.IndexOfId(0)]) / vn;
  }
  out.duration_s = touching_steps * dt;
  return out;
}

class HeadOn : public ::testing::TestWithParam<std::tuple<double, bool>> {};

TEST_P(HeadOn, RecoversRestitutionWithinOnePercent) {
  const auto [e, wall] = GetParam();
  const Impact i = RunImpact(wall, e, 0.5, 0.5, 0.0, 2e-7);
  EXPECT_NEAR(i.restitution / e, 1.0, 0.01) << "e = " << e << (wall ? " grain-wall" : " grain-grain");
}

INSTANTIATE_TEST_SUITE_P(Restitution, HeadOn,
                         ::testing::Combine(::testing::Values(0.3, 0.6, 0.9, 0.99), ::testing::Bool()));

// Elastic (e = 1) and nearly elastic (e = 0.99) impacts last the Hertz time within 2 %.
TEST(Collision, HertzContactDurationWithinTwoPercent) {
  const double m = SphereMass_kg(2 * kR, kRho), v = 0.5;
  const HertzMindlinParams gg = FromMaterial(1e9, 0.3, 1.0, 0.5);
  for (double e : {1.0, 0.99}) {
    const Impact pair = RunImpact(false, e, 0.0, v, 0.0, 2e-7);
    EXPECT_NEAR(pair.duration_s / HertzContactTime_s(gg, kR / 2, m / 2, v), 1.0, 0.02) << e;
    const Impact wall = RunImpact(true, e, 0.0, v, 0.0, 2e-7);
    EXPECT_NEAR(wall.duration_s / HertzContactTime_s(gg, kR, m, v), 1.0, 0.02) << e;
  }
}

// With the linear-spring mapping (docs/model.md) the solver's rebound equals the restitution of the
// damped Hertz ODE integrated independently by GSL (rk8pd), not the requested e.
TEST(Collision, LinearSpringMappingReboundMatchesGslIntegration) {
  for (double e : {0.3, 0.6, 0.9}) {
    const Impact i = RunImpact(true, e, 0.0, 0.5, 0.0, 2e-7, RestitutionMapping::kLinearSpring);
    EXPECT_NEAR(i.restitution, HertzRestitutionOfBeta(DampingBeta(e, RestitutionMapping::kLinearSpring)), 1e-3) << e;
  }
}

// Oblique impact on a wall, rigid-body limit of Mindlin theory (Maw, Barber & Fawcett 1976): for
// ψ = v_t0 / (7/2 μ (1 + e) v_n0) > 1 the contact slides throughout, the tangential impulse is
// exactly μ times the normal impulse: v_x' = v_x0 − μ (1 + e') v_n0 and ω' r = −5/2 μ (1 + e') v_n0.
TEST(Collision, ObliqueImpactSlidingRegimeIsCoulombLimited) {
  const double mu = 0.3, e = 0.8, vn = 0.5;
  for (double psi : {1.5, 3.0, 8.0}) {
    const double vt = psi * 3.5 * mu * (1 + e) * vn;
    const Impact i = RunImpact(true, e, mu, vn, vt, 2e-7);
    const double impulse = (1 + i.restitution) * vn;  // normal impulse per unit mass
    EXPECT_NEAR(i.vx_after, vt - mu * impulse, 1e-9 * vt) << psi;
    EXPECT_NEAR(i.omega_after * kR, -2.5 * mu * impulse, 1e-9 * vt) << psi;
  }
}

// For small incidence (ψ ≪ 1) the contact sticks (Mindlin regime): the tangential impulse is
// below the Coulomb value and the contact point's tangential velocity follows the no-slip
// Hertz–Mindlin equations
//   m δ'' = −(2/3 S_n δ + γ_n δ'),   (2/7) m x'' = −S_t x − γ_t x',   S ∝ sqrt(R δ),
// integrated here independently with GSL rk8pd (x' is the contact-point velocity; the contact
// ends when the normal force vanishes). Their ratio v_cp'/v_cp0 does not depend on ψ.
struct NoSlipParams {
  HertzMindlinParams p;
  double m;
};
int NoSlipRhs(double, const double y[], double dydt[], void* params) {
  const auto* q = static_cast<const NoSlipParams*>(params);
  const double d = y[0] > 0 ? y[0] : 0;
  const double a = std::sqrt(kR * d);
  const double s_n = 2 * q->p.e_star_Pa * a, s_t = 8 * q->p.g_star_Pa * a;
  const double gamma_n = -2 * std::sqrt(5.0 / 6.0) * q->p.beta * std::sqrt(s_n * q->m);
  const double gamma_t = -2 * std::sqrt(5.0 / 6.0) * q->p.beta * std::sqrt(s_t * q->m);
  dydt[0] = y[1];
  dydt[1] = -(2.0 / 3.0 * s_n * d + gamma_n * y[1]) / q->m;
  dydt[2] = y[3];
  dydt[3] = -3.5 * (s_t * y[2] + gamma_t * y[3]) / q->m;
  return GSL_SUCCESS;
}
double NoSlipContactPointRatio(const HertzMindlinParams& p, double m, double vn) {
  NoSlipParams q{p, m};
  gsl_odeiv2_system sys = {NoSlipRhs, nullptr, 4, &q};
  gsl_odeiv2_driver* d = gsl_odeiv2_driver_alloc_y_new(&sys, gsl_odeiv2_step_rk8pd, 1e-9, 1e-13, 1e-13);
  double t = 0, y[4] = {0, vn, 0, 1.0};
  const double dt = 1e-8;
  for (int k = 0; k < 100000; ++k) {
    gsl_odeiv2_driver_apply(d, &t, t + dt, y);
    const double dd = y[0] > 0 ? y[0] : 0;
    const double s_n = 2 * p.e_star_Pa * std::sqrt(kR * dd);
    const double f_n = 2.0 / 3.0 * s_n * dd - 2 * std::sqrt(5.0 / 6.0) * p.beta * std::sqrt(s_n * m) * y[1];
    if (y[1] < 0 && f_n <= 0) break;
  }
  gsl_odeiv2_driver_free(d);
  return y[3];
}

TEST(Collision, ObliqueImpactStickingRegimeFollowsNoSlipMindlin) {
  const double mu = 0.3, e = 0.8, vn = 0.5, m = SphereMass_kg(2 * kR, kRho);
  SolverOptions o = ImpactOptions(e, mu, 2e-7);
  const HertzMindlinParams gw = FromMaterials(o.grain_material, o.wall_material, e, mu);
  const double expected = NoSlipContactPointRatio(gw, m, vn);
  for (double psi : {0.02, 0.05}) {
    const double vt = psi * 3.5 * mu * (1 + e) * vn;
    const Impact i = RunImpact(true, e, mu, vn, vt, 2e-7);
    const double coulomb = mu * (1 + i.restitution) * vn;
    EXPECT_LT(vt - i.vx_after, 0.95 * coulomb) << psi;
    const double ratio = (i.vx_after + i.omega_after * kR) / vt;  // v + ω × r at the contact point
    EXPECT_NEAR(ratio, expected, 0.03) << "psi = " << psi << ", GSL no-slip ratio " << expected;
  }
  // Coulomb-only friction would stop the contact point (ratio 0) or keep it sliding (ratio 1):
  // the spring makes it an elastic rebound in between
  EXPECT_GT(std::fabs(expected), 0.05);
  EXPECT_LT(std::fabs(expected), 0.95);
}

// Constant force: velocity Verlet is exact, x = x0 + v0 t + ½ g t².
TEST(Collision, FreeFallMatchesHalfGTSquared) {
  World w;
  w.particles.Add(0.01, 0.02, kR, kRho, 0.1, 0.2);
  SolverOptions o;
  o.gravity_x_m_s2 = 0.5;
  o.gravity_y_m_s2 = -9.81;
  Solver s(std::move(w), o);
  for (int k = 0; k < 10000; ++k) ASSERT_TRUE(s.Step().ok());
  const double t = s.time_s();
  EXPECT_NEAR(s.particles().x_m[0], 0.01 + 0.1 * t + 0.25 * t * t, 1e-13);
  EXPECT_NEAR(s.particles().y_m[0], 0.02 + 0.2 * t - 0.5 * 9.81 * t * t, 1e-13);
  EXPECT_NEAR(s.particles().vy_m_s[0], 0.2 - 9.81 * t, 1e-12);
}

// At rest on a wall: m g = 4/3 E* sqrt(R) δ^{3/2}, E* mixing grain and wall materials.
TEST(Collision, StaticOverlapOnWallMatchesClosedForm) {
  World w;
  const double m = SphereMass_kg(2 * kR, kRho), g = 9.81;
  w.particles.Add(0.0, kR + 1e-6, kR, kRho);
  w.walls.push_back({-0.01, 0.0, 0.01, 0.0});
  SolverOptions o;
  o.gravity_y_m_s2 = -g;
  o.wall_material = {70e9, 0.22};
  o.restitution = o.wall_restitution = 0.3;
  Solver s(std::move(w), o);
  for (int k = 0; k < 50000; ++k) ASSERT_TRUE(s.Step().ok());
  const HertzMindlinParams gw = FromMaterials(o.grain_material, o.wall_material, 0.3, 0.5);
  const double expected = std::pow(3 * m * g / (4 * gw.e_star_Pa * std::sqrt(kR)), 2.0 / 3.0);
  EXPECT_NEAR((kR - s.particles().y_m[0]) / expected, 1.0, 1e-6);
  EXPECT_LT(std::fabs(s.particles().vy_m_s[0]), 1e-9);
}

// e = 1, μ = 0: a dense elastic gas in a box keeps its energy (kinetic + Hertz elastic,
// 8/15 E* sqrt(R*) δ^{5/2} per contact) over more than 10⁴ collisions.
TEST(Collision, ElasticGasConservesEnergy) {
  std::mt19937_64 rng(test::Seed());
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  World w;
  const double box = 0.0216;
  for (int a = 0; a < 10; ++a)
    for (int b = 0; b < 10; ++b) w.particles.Add(0.0012 + a * 0.00213, 0.0012 + b * 0.00213, kR, kRho, u(rng), u(rng));
  w.walls = {{0, 0, box, 0}, {box, 0, box, box}, {box, box, 0, box}, {0, box, 0, 0}};
  SolverOptions o = ImpactOptions(1.0, 0.0, 2.5e-7);
  o.impact_speed_m_s = 3.0;
  Solver s(std::move(w), o);
  const HertzMindlinParams gg = FromMaterial(1e9, 0.3, 1.0, 0.0);
  const HertzMindlinParams gw = FromMaterials(o.grain_material, o.wall_material, 1.0, 0.0);
  auto energy = [&]() {
    double u_el = 0.0;
    for (const ContactRecord& c : s.contacts()) {
      const double r_star = c.is_wall() ? kR : kR / 2;
      const double e_star = c.is_wall() ? gw.e_star_Pa : gg.e_star_Pa;
      u_el += 8.0 / 15.0 * e_star * std::sqrt(r_star) * std::pow(c.overlap_m, 2.5);
    }
    return s.KineticEnergy_J() + u_el;
  };
  s.RequestContacts();
  ASSERT_TRUE(s.Step().ok());
  const double e0 = energy();
  long collisions = 0;
  int previous = 0;
  for (int k = 0; k < 1000000 && collisions < 10000; ++k) {
    ASSERT_TRUE(s.Step().ok());
    if (k % 4 == 0) {
      int total = 0;
      for (int c : s.ContactsPerGrain()) total += c;
      if (total > previous) collisions += total - previous;
      previous = total;
    }
  }
  EXPECT_GE(collisions, 10000);
  s.RequestContacts();
  ASSERT_TRUE(s.Step().ok());
  const double drift = std::fabs(energy() - e0) / e0;
  EXPECT_LT(drift, 1e-5) << collisions << " collisions";
  RecordProperty("relative_energy_drift", std::to_string(drift));
  RecordProperty("collisions", std::to_string(collisions));
}

}  // namespace
}  // namespace hopper::sim
