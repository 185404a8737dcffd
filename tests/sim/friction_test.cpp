// Friction against analytic mechanics: a sphere on an incline (a wall segment) rolls with
// a = 5/7 g sinθ below the slip angle (tanθ < 7/2 μ), keeping a sticking spring that holds
// F_t = 2/7 m g sinθ across many neighbour-list rebuilds, and slides with a = g (sinθ − μ cosθ)
// above it; plate friction decelerates a sliding grain at μ_p g_n, holds a grain at rest below
// its threshold without creep, and lets it accelerate at g_in − μ_p g_n above it.
#include <gtest/gtest.h>

#include <cmath>

#include "core/units.hpp"
#include "sim/material.hpp"
#include "sim/solver.hpp"

namespace hopper::sim {
namespace {

constexpr double kR = 1e-3, kRho = 7800.0, kG = 9.81;

struct InclineRun {
  double acceleration_m_s2;
  double spring_force_N;  // S_t |δ_t| of the grain–incline contact at the end
  std::int64_t rebuilds;
};

// Incline through the origin going down in +x at angle θ; the grain starts at rest at the static
// overlap and the acceleration along the slope is measured between 5 ms and 20 ms.
InclineRun RollOrSlide(double theta, double mu, double skin_m) {
  const double m = SphereMass_kg(2 * kR, kRho);
  const double c = std::cos(theta), s = std::sin(theta);
  World w;
  const HertzMindlinParams gw = FromMaterial(1e9, 0.3, 0.5, mu);
  const double overlap = std::pow(3 * m * kG * c / (4 * gw.e_star_Pa * std::sqrt(kR)), 2.0 / 3.0);
  const double l = 0.01;  // start 10 mm down the slope
  w.particles.Add(l * c + (kR - overlap) * s, -l * s + (kR - overlap) * c, kR, kRho);
  w.walls.push_back({-0.05 * c, 0.05 * s, 0.1 * c, -0.1 * s});
  SolverOptions o;
  o.gravity_y_m_s2 = -kG;
  o.restitution = o.wall_restitution = 0.5;
  o.friction = o.wall_friction = mu;
  o.skin_m = skin_m;
  Solver solver(std::move(w), o);
  auto slope_speed = [&]() { return solver.particles().vx_m_s[0] * c - solver.particles().vy_m_s[0] * s; };
  for (int k = 0; k < 5000; ++k) EXPECT_TRUE(solver.Step().ok());
  const double v1 = slope_speed(), t1 = solver.time_s();
  for (int k = 0; k < 15000; ++k) EXPECT_TRUE(solver.Step().ok());
  const double v2 = slope_speed(), t2 = solver.time_s();
  const double a_n = std::sqrt(kR * overlap);
  const double s_t = 8 * gw.g_star_Pa * a_n;
  return {(v2 - v1) / (t2 - t1), s_t * std::fabs(solver.WallTangentialSpring_m(0, 0)), solver.rebuild_count()};
}

TEST(Friction, SphereRollsDownInclineBelowSlipAngle) {
  const double theta = DegToRad(15.0), mu = 0.1;  // tanθ = 0.268 < 7/2 μ = 0.35
  const InclineRun r = RollOrSlide(theta, mu, 0.0);
  EXPECT_NEAR(r.acceleration_m_s2 / (5.0 / 7.0 * kG * std::sin(theta)), 1.0, 2e-3);
}

// The rolling contact is a sticking contact: its spring holds the rolling friction
// F_t = 2/7 m g sinθ. With a tiny skin the list is rebuilt (and the grains re-sorted) dozens of
// times during the roll; the spring is carried across every rebuild by its key, so neither the
// force nor the acceleration changes.
TEST(Friction, StickingSpringSurvivesNeighbourListRebuilds) {
  const double theta = DegToRad(15.0), mu = 0.1, m = SphereMass_kg(2 * kR, kRho);
  const InclineRun r = RollOrSlide(theta, mu, 2e-6);
  EXPECT_GT(r.rebuilds, 50);
  EXPECT_NEAR(r.acceleration_m_s2 / (5.0 / 7.0 * kG * std::sin(theta)), 1.0, 2e-3);
  EXPECT_NEAR(r.spring_force_N / (2.0 / 7.0 * m * kG * std::sin(theta)), 1.0, 1e-2);
}

TEST(Friction, SphereSlidesDownInclineAboveSlipAngle) {
  const double theta = DegToRad(30.0), mu = 0.1;  // tanθ = 0.577 > 0.35
  const InclineRun r = RollOrSlide(theta, mu, 0.0);
  EXPECT_NEAR(r.acceleration_m_s2 / (kG * (std::sin(theta) - mu * std::cos(theta))), 1.0, 2e-3);
}

SolverOptions PlateOptions(double mu_p, double g_in) {
  SolverOptions o;
  o.plate.enabled = true;
  o.plate.mu_p = mu_p;
  o.plate.normal_accel_m_s2 = kG * std::cos(DegToRad(15.0));
  o.gravity_y_m_s2 = -g_in;
  return o;
}

TEST(Friction, PlateFrictionDeceleratesAtMuPGnAndStopsWithoutCreep) {
  World w;
  w.particles.Add(0.0, 0.0, kR, kRho, 0.04, 0.03);  // |v0| = 0.05 m/s
  const SolverOptions o = PlateOptions(0.2, 0.0);
  const double decel = 0.2 * o.plate.normal_accel_m_s2;
  Solver s(std::move(w), o);
  for (int k = 0; k < 10000; ++k) ASSERT_TRUE(s.Step().ok());
  const double speed = std::hypot(s.particles().vx_m_s[0], s.particles().vy_m_s[0]);
  EXPECT_NEAR(speed, 0.05 - decel * s.time_s(), 1e-9);
  EXPECT_NEAR(s.particles().vy_m_s[0] / s.particles().vx_m_s[0], 0.75, 1e-9);  // straight line
  // stops at t = |v0| / (μ_p g_n) = 21 ms and stays: no creep, no chatter
  for (int k = 0; k < 20000; ++k) ASSERT_TRUE(s.Step().ok());
  const double x_stop = s.particles().x_m[0], y_stop = s.particles().y_m[0];
  const double distance = 0.05 * 0.05 / (2 * decel);
  EXPECT_NEAR(std::hypot(x_stop, y_stop) / distance, 1.0, 1e-3);
  double max_speed = 0.0;
  for (int k = 0; k < 20000; ++k) {
    ASSERT_TRUE(s.Step().ok());
    max_speed = std::max(max_speed, std::hypot(s.particles().vx_m_s[0], s.particles().vy_m_s[0]));
  }
  EXPECT_LT(max_speed, 1e-9);
  EXPECT_LT(std::hypot(s.particles().x_m[0] - x_stop, s.particles().y_m[0] - y_stop), 1e-11);
}

TEST(Friction, PlateFrictionHoldsBelowThresholdAndSlidesAbove) {
  const double mu_p = 0.2;
  {
    World w;
    w.particles.Add(0.0, 0.0, kR, kRho);
    const SolverOptions o = PlateOptions(mu_p, 1.0);  // 1.0 < μ_p g_n = 1.894 m/s²
    Solver s(std::move(w), o);
    for (int k = 0; k < 50000; ++k) ASSERT_TRUE(s.Step().ok());
    // anchor stretch g_in / ω_p² ≈ 6e-11 m, then nothing moves
    EXPECT_LT(std::fabs(s.particles().y_m[0]), 1e-10);
    EXPECT_LT(std::fabs(s.particles().vy_m_s[0]), 1e-9);
  }
  {
    World w;
    w.particles.Add(0.0, 0.0, kR, kRho);
    const SolverOptions o = PlateOptions(mu_p, 3.0);
    Solver s(std::move(w), o);
    for (int k = 0; k < 2000; ++k) ASSERT_TRUE(s.Step().ok());
    const double v1 = s.particles().vy_m_s[0], t1 = s.time_s();
    for (int k = 0; k < 20000; ++k) ASSERT_TRUE(s.Step().ok());
    const double a = (s.particles().vy_m_s[0] - v1) / (s.time_s() - t1);
    EXPECT_NEAR(a, -(3.0 - mu_p * o.plate.normal_accel_m_s2), 1e-9);
  }
}

}  // namespace
}  // namespace hopper::sim
