// A settled pile comes to rest and stays there: no creep from the tangential springs or the
// plate friction (the maximum grain speed stays below a tiny bound over a long time and the
// grains do not drift). Also checks the observer hooks (OnStart / AfterStep / OnFinish, in
// registration order, RequestStop) that the measurements of the scene layer rely on.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

constexpr double kR = 1e-3, kRho = 7800.0;

// Largest grain speed seen after each step.
class MaxSpeed : public Observer {
 public:
  void AfterStep(Solver& s) override {
    const Particles& p = s.particles();
    for (std::size_t i = 0; i < p.size(); ++i) max_ = std::max(max_, std::hypot(p.vx_m_s[i], p.vy_m_s[i]));
  }
  double max_ = 0.0;
};

TEST(Rest, SettledPileStaysAtRest) {
  std::mt19937_64 rng(test::Seed());
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  World w;
  const int cols = 12, rows = 10;
  const double d = 2 * kR, width = (cols + 0.7) * d;
  for (int row = 0; row < rows; ++row)
    for (int col = 0; col < cols; ++col)
      w.particles.Add(1.1 * kR + col * 1.01 * d + 0.5 * kR * (row % 2), 1.1 * kR + row * 1.01 * d, kR, kRho,
                      0.05 * u(rng), 0.05 * u(rng));
  w.walls = {{0, 0, width, 0}, {0, 0, 0, 0.1}, {width, 0, width, 0.1}};
  SolverOptions o;
  o.gravity_y_m_s2 = -9.81;
  o.restitution = o.wall_restitution = 0.5;
  o.plate.enabled = true;
  o.plate.mu_p = 0.05;
  o.plate.normal_accel_m_s2 = 1.0;
  Solver s(std::move(w), o);
  ASSERT_TRUE(s.Run(150000).ok());  // 0.15 s: settled
  std::vector<double> x0 = s.particles().x_m, y0 = s.particles().y_m;
  std::vector<std::uint32_t> id0 = s.particles().id;
  MaxSpeed speed;
  s.AddObserver(&speed);
  for (int k = 0; k < 100000; ++k) ASSERT_TRUE(s.Step().ok());  // 0.1 s more
  EXPECT_LT(speed.max_, 1e-4) << "max speed over the last 0.1 s";
  const Particles& p = s.particles();
  double drift = 0.0;
  for (std::size_t k = 0; k < id0.size(); ++k) {
    const std::size_t i = s.IndexOfId(id0[k]);
    drift = std::max(drift, std::hypot(p.x_m[i] - x0[k], p.y_m[i] - y0[k]));
  }
  EXPECT_LT(drift, 1e-6) << "largest displacement over the last 0.1 s (m)";
  RecordProperty("max_speed_m_s", std::to_string(speed.max_));
  RecordProperty("max_drift_m", std::to_string(drift));
}

class Journal : public Observer {
 public:
  Journal(std::string name, std::vector<std::string>* log, int stop_at) : name_(name), log_(log), stop_at_(stop_at) {}
  void OnStart(Solver& s) override { log_->push_back(name_ + ":start@" + std::to_string(s.step())); }
  void AfterStep(Solver& s) override {
    log_->push_back(name_ + ":step@" + std::to_string(s.step()));
    if (s.step() == stop_at_) s.RequestStop("enough");
  }
  void OnFinish(Solver& s) override { log_->push_back(name_ + ":finish@" + std::to_string(s.step())); }

 private:
  std::string name_;
  std::vector<std::string>* log_;
  int stop_at_;
};

TEST(Rest, ObserversRunInOrderAndCanStopTheRun) {
  World w;
  w.particles.Add(0.0, 0.0, kR, kRho);
  Solver s(std::move(w), SolverOptions{});
  std::vector<std::string> log;
  Journal a("a", &log, 2), b("b", &log, -1);
  s.AddObserver(&a);
  s.AddObserver(&b);
  const StepStatus st = s.Run(10);
  EXPECT_EQ(st.code, StepCode::kStopped);
  EXPECT_NE(st.message.find("enough"), std::string::npos);
  const std::vector<std::string> expected = {"a:start@0", "b:start@0",  "a:step@1",    "b:step@1",
                                             "a:step@2",  "b:step@2",   "a:finish@2", "b:finish@2"};
  EXPECT_EQ(log, expected);
}

}  // namespace
}  // namespace hopper::sim
