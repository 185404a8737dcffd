// Motion blur of DEM trajectories (exp/video/trajectory_source.hpp PositionAt / ExposureTimes,
// exp/video/synthetic.hpp RenderExposure) against analytic truth:
//   - the interpolation rule: cubic Hermite on stored positions and velocities is exact for motion
//     at constant acceleration; a re-injected grain (a jump) is moved linearly from the nearer
//     frame and never drawn in between; no neighbour frame: linear along the current velocity;
//   - a bead at constant velocity v renders to the analytic streak: the time average of the bead
//     over the exposure T. Its darkness D = 1 - I / background (back-lit, no noise, uniform light)
//     has its centroid at the position at mid-exposure, its plateau at (1 - transmission) d / L
//     (L = v T: the fraction of the exposure a pixel on the axis is covered), its end ramps
//     reaching zero at +-(L + d) / 2 along the motion, and second moments that differ along and
//     across the motion by the variance of the sampled positions, L^2 (n^2 - 1) / (12 n^2);
//   - under constant acceleration a the streak centroid moves by a T^2 (n^2 - 1) / (24 n^2) from
//     the mid-exposure position (the mean of the sampled positions), which only the Hermite rule
//     reproduces;
//   - zero exposure reproduces the unblurred render exactly.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include <cmath>
#include <random>
#include <vector>

#include "exp/video/synthetic.hpp"
#include "exp/video/trajectory_source.hpp"
#include "test_util.hpp"

namespace hopper::video {
namespace {

constexpr double kMmPerPx = 1.0 / 6.0;
constexpr double kS_m = kMmPerPx * 1e-3;  // metres per pixel

// Grains moving as p(t) = p0 + v0 (t - t0) + a (t - t0)^2 / 2 (exact), one TrajectoryFrame per time.
struct Motion {
  std::vector<double> x0, y0, vx0, vy0, ax, ay;
  double t0 = 0.0;
  TrajectoryFrame At(double t, std::int64_t index = 0) const {
    TrajectoryFrame f;
    f.index = index;
    f.time_s = t;
    const double dt = t - t0;
    for (std::size_t i = 0; i < x0.size(); ++i) {
      f.x_m.push_back(x0[i] + vx0[i] * dt + 0.5 * ax[i] * dt * dt);
      f.y_m.push_back(y0[i] + vy0[i] * dt + 0.5 * ay[i] * dt * dt);
      f.vx_m_s.push_back(vx0[i] + ax[i] * dt);
      f.vy_m_s.push_back(vy0[i] + ay[i] * dt);
    }
    return f;
  }
};

TEST(TrajectoryBlur, HermiteIsExactForConstantAccelerationAndJumpsMoveFromTheNearerFrame) {
  Motion m;
  m.t0 = 0.1;
  // Grain 0: thrown and falling (g* = 2.536 m/s^2 down, a sideways push); grain 1: uniform motion.
  m.x0 = {0.010, 0.020}, m.y0 = {0.030, 0.015};
  m.vx0 = {0.05, -0.12}, m.vy0 = {-0.20, 0.07};
  m.ax = {0.30, 0.0}, m.ay = {-2.536, 0.0};
  const std::vector<double> radius(2, 1e-3);
  const double h = 0.005;  // coarse frames: 5 ms
  const TrajectoryFrame a = m.At(0.1), b = m.At(0.1 + h), c = m.At(0.1 + 2 * h);
  for (int j = 0; j <= 40; ++j) {
    const double t = 0.1 + 2 * h * j / 40.0;
    const TrajectoryFrame p = PositionAt(&a, b, &c, t, radius);
    const TrajectoryFrame exact = m.At(t);
    for (std::size_t i = 0; i < 2; ++i) {
      EXPECT_NEAR(p.x_m[i], exact.x_m[i], 1e-15) << "t = " << t << " grain " << i;
      EXPECT_NEAR(p.y_m[i], exact.y_m[i], 1e-15) << "t = " << t << " grain " << i;
    }
  }
  // At the stored time: the stored frame itself.
  const TrajectoryFrame at_b = PositionAt(&a, b, &c, b.time_s, radius);
  EXPECT_EQ(at_b.x_m, b.x_m);
  EXPECT_EQ(at_b.y_m, b.y_m);
  // No neighbour on a side: linear along the current frame's velocity.
  const double t_early = b.time_s - 0.3 * h;
  const TrajectoryFrame lin = PositionAt(nullptr, b, &c, t_early, radius);
  EXPECT_DOUBLE_EQ(lin.x_m[0], b.x_m[0] + b.vx_m_s[0] * (t_early - b.time_s));
  EXPECT_DOUBLE_EQ(lin.y_m[0], b.y_m[0] + b.vy_m_s[0] * (t_early - b.time_s));

  // Grain 0 leaves through the outlet between b and c and is re-injected at the top (y = 0.099 m);
  // grain 1 keeps moving smoothly and must still be interpolated exactly.
  TrajectoryFrame c_jump = c;
  c_jump.y_m[0] = 0.099;
  c_jump.vy_m_s[0] = -0.01;
  for (int j = 1; j < 20; ++j) {
    const double t = b.time_s + h * j / 20.0;
    const TrajectoryFrame p = PositionAt(&a, b, &c_jump, t, radius);
    const bool nearer_b = t - b.time_s <= c.time_s - t;
    const double expected = nearer_b ? b.y_m[0] + b.vy_m_s[0] * (t - b.time_s) : 0.099 - 0.01 * (t - c.time_s);
    EXPECT_NEAR(p.y_m[0], expected, 1e-15) << "t = " << t;
    EXPECT_TRUE(p.y_m[0] < 0.04 || p.y_m[0] > 0.09) << "drawn between the outlet and the top at t = " << t;
    EXPECT_NEAR(p.y_m[1], m.At(t).y_m[1], 1e-15);
  }
  // A grain missing (NaN) in the next frame is a jump too: finite while nearer the current frame.
  TrajectoryFrame c_nan = c;
  c_nan.x_m[1] = std::nan("");
  const TrajectoryFrame p = PositionAt(&a, b, &c_nan, b.time_s + 0.2 * h, radius);
  EXPECT_DOUBLE_EQ(p.x_m[1], b.x_m[1] + b.vx_m_s[1] * 0.2 * h);
}

TEST(TrajectoryBlur, ExposureInstantsAreSymmetricMidpoints) {
  const std::vector<double> t = ExposureTimes(2.0, 0.004, 8);
  ASSERT_EQ(t.size(), 8u);
  double mean = 0.0;
  for (double x : t) mean += x / 8.0;
  EXPECT_NEAR(mean, 2.0, 1e-15);
  EXPECT_NEAR(t.front(), 2.0 - 0.002 + 0.00025, 1e-15);  // midpoint of the first of 8 slices of 0.5 ms
  for (std::size_t j = 1; j < t.size(); ++j) EXPECT_NEAR(t[j] - t[j - 1], 0.0005, 1e-15);
  EXPECT_EQ(ExposureTimes(2.0, 0.004, 1), std::vector<double>{2.0});
  EXPECT_EQ(ExposureSamples(0.0), 1);
  EXPECT_EQ(ExposureSamples(0.4), 1);
  EXPECT_EQ(ExposureSamples(3.0), 6);  // 3 px of travel in steps of 1/2 px
  EXPECT_EQ(ExposureSamples(1e4), kMaxExposureSamples);
}

// Renders one exposure of `m` centred on t_mid (frames at t_mid - h, t_mid, t_mid + h), back-lit,
// 16 bit, without noise and with uniform illumination, so that D = 1 - I / background is the
// analytic darkness; returns D and the true (mid-exposure) pixel position of grain 0.
struct Blurred {
  cv::Mat darkness;  // CV_64F
  double x_px = 0.0, y_px = 0.0;
  int samples = 0;
};
Blurred RenderBlurred(const Motion& m, double t_mid, double h, double exposure_s, const std::vector<double>& radius, cv::Size size,
                      const PixelMapping& map, RenderOptions r) {
  const TrajectoryFrame prev = m.At(t_mid - h, 0), cur = m.At(t_mid, 1), next = m.At(t_mid + h, 2);
  std::vector<double> d_px;
  const TruthFrame truth = ToPixels(cur, radius, map, h, size, &d_px);
  Blurred out;
  out.x_px = truth.x_px.at(0);
  out.y_px = truth.y_px.at(0);
  out.samples = ExposureSamples(std::hypot(cur.vx_m_s[0], cur.vy_m_s[0]) * exposure_s / kS_m);
  std::vector<BeadsAt> instants;
  for (const double t : ExposureTimes(t_mid, exposure_s, out.samples)) {
    BeadsAt b;
    const TruthFrame p = ToPixels(PositionAt(&prev, cur, &next, t, radius), radius, map, h, size, &b.diameters_px);
    b.x_px = p.x_px;
    b.y_px = p.y_px;
    instants.push_back(b);
  }
  std::mt19937_64 rng(1);
  const cv::Mat frame = RenderExposure(instants, size, r, rng);
  frame.convertTo(out.darkness, CV_64F, -1.0 / (r.background_level * 257.0), 1.0);
  return out;
}

RenderOptions Clean() {
  RenderOptions r;
  r.look = Look::kBackLit;
  r.bit_depth = 16;
  r.read_noise = 0.0;
  r.shot_gain = 0.0;
  r.illumination_gradient = 0.0;
  r.illumination_vignette = 0.0;
  return r;
}

struct Moments {
  double sum = 0.0, cx = 0.0, cy = 0.0, vxx = 0.0, vyy = 0.0, vxy = 0.0;
};
Moments MomentsOf(const cv::Mat& d) {
  Moments m;
  for (int y = 0; y < d.rows; ++y)
    for (int x = 0; x < d.cols; ++x) {
      const double w = d.at<double>(y, x);
      m.sum += w, m.cx += w * x, m.cy += w * y;
    }
  m.cx /= m.sum, m.cy /= m.sum;
  for (int y = 0; y < d.rows; ++y)
    for (int x = 0; x < d.cols; ++x) {
      const double w = d.at<double>(y, x) / m.sum;
      m.vxx += w * (x - m.cx) * (x - m.cx), m.vyy += w * (y - m.cy) * (y - m.cy), m.vxy += w * (x - m.cx) * (y - m.cy);
    }
  return m;
}

TEST(TrajectoryBlur, ConstantVelocityGivesTheAnalyticStreak) {
  // d = 10 px (r = 0.833 mm at 1/6 mm/px); v = 0.5 m/s to the right for T = 5 ms: L = 15 px.
  const std::vector<double> radius = {10.0 * kS_m / 2.0};
  const double v = 0.5, exposure = 0.005, h = 0.005;
  const double L = v * exposure / kS_m, d = 10.0;
  ASSERT_NEAR(L, 15.0, 1e-9);
  Motion m;
  m.x0 = {40.37 * kS_m}, m.y0 = {0.0}, m.vx0 = {v}, m.vy0 = {0.0}, m.ax = {0.0}, m.ay = {0.0};
  const PixelMapping map{kMmPerPx, 0.0, 30.0 * kS_m};  // the bead's row is pixel row 30 exactly
  const RenderOptions r = Clean();
  const Blurred b = RenderBlurred(m, 0.0, h, exposure, radius, cv::Size(81, 61), map, r);
  EXPECT_EQ(b.samples, 30);
  ASSERT_NEAR(b.y_px, 30.0, 1e-9);
  const Moments mo = MomentsOf(b.darkness);
  // Centroid at mid-exposure (16-bit rounding leaves < 1e-3 px).
  EXPECT_NEAR(mo.cx, b.x_px, 2e-3);
  EXPECT_NEAR(mo.cy, b.y_px, 2e-3);
  // Plateau on the axis: covered d / L of the exposure.
  const double plateau = (1.0 - r.transmission) * d / L;
  const int row = 30, centre = static_cast<int>(std::lround(b.x_px));
  EXPECT_NEAR(b.darkness.at<double>(row, centre), plateau, 0.005 * plateau);
  // End ramps (linear from (L - d)/2 to (L + d)/2 from the centre): fit the 25..75 % part of
  // each and extrapolate to zero; their distance is the streak length L + d.
  double ends[2];
  for (int side = 0; side < 2; ++side) {
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    int n = 0;
    for (int x = 0; x < b.darkness.cols; ++x) {
      const double u = x - b.x_px, value = b.darkness.at<double>(row, x) / plateau;
      if ((side == 0) != (u < 0) || value < 0.25 || value > 0.75) continue;
      sx += u, sy += value, sxx += u * u, sxy += u * value, ++n;
    }
    ASSERT_GE(n, 4);
    const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx), intercept = (sy - slope * sx) / n;
    ends[side] = -intercept / slope;
    EXPECT_NEAR(std::abs(slope), 1.0 / d, 0.02 / d) << "side " << side;  // the ramp falls from 1 to 0 over d
  }
  EXPECT_NEAR(ends[1] - ends[0], L + d, 0.1);
  EXPECT_NEAR(0.5 * (ends[0] + ends[1]), 0.0, 0.05);
  // Across the motion the streak is one bead wide: no spread in y beyond the bead's own.
  const Blurred still = RenderBlurred(m, 0.0, h, 0.0, radius, cv::Size(81, 61), map, r);
  EXPECT_NEAR(mo.vyy, MomentsOf(still.darkness).vyy, 0.005);
  RecordProperty("streak_length_px", std::to_string(ends[1] - ends[0]));
}

TEST(TrajectoryBlur, StreakAlongAnyDirectionHasTheSampledVarianceAlongTheMotion) {
  const std::vector<double> radius = {12.0 * kS_m / 2.0};
  const double angle = 35.0 * M_PI / 180.0, speed = 0.4, exposure = 0.004;  // L = 9.6 px
  Motion m;
  m.x0 = {0.0071}, m.y0 = {0.0043}, m.vx0 = {speed * std::cos(angle)}, m.vy0 = {speed * std::sin(angle)}, m.ax = {0.0}, m.ay = {0.0};
  m.t0 = 0.25;
  const PixelMapping map{kMmPerPx, 0.0, 0.0090};
  const Blurred b = RenderBlurred(m, 0.25, 0.005, exposure, radius, cv::Size(90, 80), map, Clean());
  const Blurred still = RenderBlurred(m, 0.25, 0.005, 0.0, radius, cv::Size(90, 80), map, Clean());
  const Moments mo = MomentsOf(b.darkness), ms = MomentsOf(still.darkness);
  EXPECT_NEAR(mo.cx, b.x_px, 2e-3);
  EXPECT_NEAR(mo.cy, b.y_px, 2e-3);
  // Principal axes of the second moments: along the motion (y down in pixels: the angle flips).
  const double lambda_max = 0.5 * (mo.vxx + mo.vyy) + std::sqrt(0.25 * (mo.vxx - mo.vyy) * (mo.vxx - mo.vyy) + mo.vxy * mo.vxy);
  const double lambda_min = mo.vxx + mo.vyy - lambda_max;
  const double axis = 0.5 * std::atan2(2 * mo.vxy, mo.vxx - mo.vyy);
  EXPECT_NEAR(axis, -angle, 0.2 * M_PI / 180.0);
  const double L = speed * exposure / kS_m;
  const int n = b.samples;
  const double sampled_variance = L * L * (n * n - 1.0) / (12.0 * n * n);
  EXPECT_NEAR(lambda_max - lambda_min, sampled_variance, 0.005 * sampled_variance);
  EXPECT_NEAR(lambda_min, 0.5 * (ms.vxx + ms.vyy), 0.005);  // across: the still bead's spread
  // Length along the motion recovered from the moments: L + d.
  const double length = std::sqrt(12.0 * (lambda_max - lambda_min) * n * n / (n * n - 1.0)) + 12.0;
  EXPECT_NEAR(length, L + 12.0, 0.05);
}

TEST(TrajectoryBlur, UnderConstantAccelerationTheCentroidIsTheMeanSampledPosition) {
  // A strongly accelerated bead (a = 100 m/s^2 down) seen with an exposure equal to the frame
  // interval: the mean sampled position is p(t_mid) + a T^2 (n^2 - 1) / (24 n^2), 0.4 px here; a
  // linear rule between frames would put it at p(t_mid).
  const std::vector<double> radius = {12.0 * kS_m / 2.0};
  const double a = 100.0, exposure = 0.004, h = 0.004;
  Motion m;
  m.x0 = {0.0080}, m.y0 = {0.0080}, m.vx0 = {0.0}, m.vy0 = {-0.5}, m.ax = {0.0}, m.ay = {-a};
  m.t0 = 0.0;
  const PixelMapping map{kMmPerPx, 0.0, 0.0150};
  const Blurred b = RenderBlurred(m, 0.0, h, exposure, radius, cv::Size(100, 110), map, Clean());
  const int n = b.samples;
  const double shift_px = a * exposure * exposure * (n * n - 1.0) / (24.0 * n * n) / kS_m;  // downward in pixels
  ASSERT_GT(shift_px, 0.35);
  const Moments mo = MomentsOf(b.darkness);
  EXPECT_NEAR(mo.cx, b.x_px, 2e-3);
  EXPECT_NEAR(mo.cy, b.y_px + shift_px, 5e-3);
}

TEST(TrajectoryBlur, ZeroExposureReproducesTheUnblurredRenderExactly) {
  Motion m;
  std::mt19937_64 g(hopper::test::Seed());
  std::uniform_real_distribution<double> u(0.002, 0.018), v(-0.3, 0.3);
  for (int i = 0; i < 40; ++i) {
    m.x0.push_back(u(g)), m.y0.push_back(u(g)), m.vx0.push_back(v(g)), m.vy0.push_back(v(g));
    m.ax.push_back(0.0), m.ay.push_back(-2.536);
  }
  const std::vector<double> radius(40, 1e-3);
  const TrajectoryFrame prev = m.At(-0.002), cur = m.At(0.0), next = m.At(0.002);
  const PixelMapping map{kMmPerPx, 0.0, 0.020};
  const cv::Size size(121, 121);
  for (const Look look : {Look::kBackLit, Look::kFrontLit}) {
    RenderOptions r;  // noise, illumination and all
    r.look = look;
    std::vector<double> d_px;
    const TruthFrame t = ToPixels(cur, radius, map, 0.002, size, &d_px);
    std::mt19937_64 rng_a(7), rng_b(7);
    const cv::Mat unblurred = RenderPositions(t.x_px, t.y_px, d_px, size, r, rng_a);
    std::vector<BeadsAt> instants;
    for (const double ts : ExposureTimes(0.0, 0.0, ExposureSamples(0.0))) {
      BeadsAt b;
      const TruthFrame p = ToPixels(PositionAt(&prev, cur, &next, ts, radius), radius, map, 0.002, size, &b.diameters_px);
      b.x_px = p.x_px;
      b.y_px = p.y_px;
      instants.push_back(b);
    }
    const cv::Mat blurred = RenderExposure(instants, size, r, rng_b);
    EXPECT_EQ(cv::countNonZero(unblurred != blurred), 0) << ToString(look);
  }
}

}  // namespace
}  // namespace hopper::video
