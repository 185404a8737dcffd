// Stability and safety of the engine: statuses (not exceptions) naming step and grain for
// non-finite values, excessive overlap and a grain leaving the domain; the refusal of a time
// step above the stable bound (with the bound in the message) and its explicit override;
// option validation messages; and fast grains that hit a baffle tip or a corner without
// tunnelling through it.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.hpp"
#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

constexpr double kR = 1e-3, kRho = 7800.0;

TEST(Safety, NonFiniteVelocityStopsWithStatusNamingStepAndGrain) {
  World w;
  w.particles.Add(0.0, 0.0, kR, kRho);
  w.particles.Add(0.01, 0.0, kR, kRho);
  Solver s(std::move(w), SolverOptions{});
  for (int k = 0; k < 10; ++k) ASSERT_TRUE(s.Step().ok());
  s.MoveGrain(s.IndexOfId(1), 0.01, 0.0, std::numeric_limits<double>::quiet_NaN(), 0.0);
  const StepStatus st = s.Step();
  EXPECT_EQ(st.code, StepCode::kNonFinite);
  EXPECT_EQ(st.grain_id, 1u);
  EXPECT_EQ(st.step, 11);
  EXPECT_NE(st.message.find("step 11: grain 1"), std::string::npos) << st.message;
}

TEST(Safety, ExcessiveOverlapStopsWithStatus) {
  World w;
  w.particles.Add(0.0, 0.0, kR, kRho);
  w.particles.Add(1.7 * kR, 0.0, kR, kRho);  // overlap 0.3 r
  SolverOptions o;
  o.max_overlap_fraction = 0.1;
  Solver s(std::move(w), o);
  const StepStatus st = s.Step();
  EXPECT_EQ(st.code, StepCode::kExcessiveOverlap);
  EXPECT_NEAR(st.value, 0.3, 0.01);
  EXPECT_NE(st.message.find("step 1: grain 0 overlaps by 0.29"), std::string::npos) << st.message;
  EXPECT_STREQ(ToString(st.code), "excessive_overlap");
}

TEST(Safety, GrainLeavingTheDomainStopsWithStatus) {
  World w;
  w.particles.Add(0.0, 0.0, kR, kRho, 0.0, 0.0);
  w.particles.Add(0.01, 0.0, kR, kRho, 1.0, 0.0);
  SolverOptions o;
  o.domain = {-0.02, 0.012, -0.02, 0.02};
  Solver s(std::move(w), o);
  const StepStatus st = s.Run(10000);
  EXPECT_EQ(st.code, StepCode::kEscaped);
  EXPECT_EQ(st.grain_id, 1u);
  EXPECT_NEAR(st.step, 2001, 1);  // 2 mm at 1 m/s
  EXPECT_NE(st.message.find("left the domain"), std::string::npos) << st.message;
}

TEST(Safety, RefusesTimeStepAboveStableBoundUnlessAllowed) {
  World w;
  w.particles.Add(0.0, 0.0, kR, kRho);
  SolverOptions o;
  o.time_step_s = 5e-6;
  try {
    Solver s(w, o);
    FAIL() << "no error";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("time_step_s = 5e-06 exceeds the stable bound 1.274e-06 s"), std::string::npos) << m;
  }
  o.allow_large_time_step = true;
  test::LogCapture log;
  Solver s(w, o);
  EXPECT_TRUE(log.Contains("exceeds the stable bound"));
  EXPECT_NEAR(s.stable_time_step_s(), 1.274e-6, 0.001e-6);
}

TEST(Safety, InvalidOptionsNameKeyValueAndRule) {
  World w;
  w.particles.Add(0.0, 0.0, kR, kRho);
  auto message = [&](SolverOptions o) {
    try {
      Solver s(w, o);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  SolverOptions o;
  o.restitution = 1.3;
  EXPECT_NE(message(o).find("grain-grain restitution = 1.3 violates 0 < e <= 1"), std::string::npos) << message(o);
  o = SolverOptions{};
  o.contact_model = "hooke";
  EXPECT_NE(message(o).find("contact_model = \"hooke\" is not one of: hertz_mindlin, hertz_frictionless"),
            std::string::npos);
  o = SolverOptions{};
  o.threads = 0;
  EXPECT_NE(message(o).find("threads = 0 violates threads >= 1"), std::string::npos);
  o = SolverOptions{};
  o.contact_model = "hertz_frictionless";
  EXPECT_NE(message(o).find("needs friction = 0"), std::string::npos);
  o = SolverOptions{};
  o.domain = {0.01, 0.02, 0.0, 0.1};
  EXPECT_NE(message(o).find("outside the domain"), std::string::npos);
}

// Smallest distance from the grain centre to any wall over a run, and the final state.
struct Pass {
  double min_distance_m = 1e300;
  double x, y, vx, vy;
  bool ok = true;
};
Pass Shoot(std::vector<Wall> walls, double x, double y, double vx, double vy, int steps) {
  World w;
  w.particles.Add(x, y, kR, kRho, vx, vy);
  w.walls = walls;
  SolverOptions o;
  o.impact_speed_m_s = 5.0;
  o.time_step_s = 5e-7;
  Solver s(std::move(w), o);
  Pass out;
  for (int k = 0; k < steps; ++k) {
    out.ok = out.ok && s.Step().ok();
    for (const Wall& wall : walls) {
      double cx, cy;
      ClosestPointOnWall(wall, s.particles().x_m[0], s.particles().y_m[0], &cx, &cy);
      out.min_distance_m = std::min(out.min_distance_m, std::hypot(s.particles().x_m[0] - cx, s.particles().y_m[0] - cy));
    }
  }
  out.x = s.particles().x_m[0];
  out.y = s.particles().y_m[0];
  out.vx = s.particles().vx_m_s[0];
  out.vy = s.particles().vy_m_s[0];
  return out;
}

// 5 m/s straight at the rounded end of a thin baffle (a segment ending at the origin).
TEST(Safety, FastGrainAtBaffleTipDoesNotTunnel) {
  const std::vector<Wall> baffle = {{-0.05, 0.0, 0.0, 0.0}};
  const Pass head_on = Shoot(baffle, 0.003, 0.0, -5.0, 0.0, 4000);
  EXPECT_TRUE(head_on.ok);
  EXPECT_GT(head_on.min_distance_m, 0.9 * kR);
  EXPECT_GT(head_on.x, kR);
  EXPECT_GT(head_on.vx, 0.0);  // bounced back off the tip
  // off-centre hit on the tip: deflected upwards, never through the baffle
  const Pass grazing = Shoot(baffle, 0.003, 0.5 * kR, -5.0, 0.0, 6000);
  EXPECT_TRUE(grazing.ok);
  EXPECT_GT(grazing.min_distance_m, 0.9 * kR);
  EXPECT_GT(grazing.vy, 0.5);
  EXPECT_GT(grazing.y, 0.0);
}

TEST(Safety, FastGrainAtCornersDoesNotTunnel) {
  // concave corner of a box, hit along the diagonal
  const std::vector<Wall> box = {{0.0, 0.0, 0.05, 0.0}, {0.0, 0.0, 0.0, 0.05}};
  const Pass concave = Shoot(box, 0.004, 0.004, -3.5, -3.5, 6000);
  EXPECT_TRUE(concave.ok);
  EXPECT_GT(concave.min_distance_m, 0.9 * kR);
  EXPECT_GT(concave.vx, 0.0);
  EXPECT_GT(concave.vy, 0.0);
  // convex corner of an L-shaped baffle, hit on the outside along the diagonal
  const std::vector<Wall> l_shape = {{0.0, 0.0, 0.02, 0.0}, {0.0, 0.0, 0.0, 0.02}};
  const Pass convex = Shoot(l_shape, -0.003, -0.003, 3.5, 3.5, 6000);
  EXPECT_TRUE(convex.ok);
  EXPECT_GT(convex.min_distance_m, 0.9 * kR);
  EXPECT_LT(convex.vx, 0.0);
  EXPECT_LT(convex.vy, 0.0);
}

}  // namespace
}  // namespace hopper::sim
