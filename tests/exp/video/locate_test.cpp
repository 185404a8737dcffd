// Detection on rendered frames with exact truth (tests/exp/video): recall, precision and
// localisation error for both looks in dense touching packings (chain flow; triangular packings
// that touch or overlap as in DEM; a pile between empty areas as in a DEM clip), isolated beads
// on a non-square frame against their noise limit, 16-bit frames, and bad
// input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "core/error.hpp"
#include "exp/video/locate.hpp"
#include "exp/video/synthetic.hpp"
#include "test_util.hpp"
#include "video_test_util.hpp"

namespace hopper::video {
namespace {

// Requirements of the issue: recall and precision >= 99.5 %, RMS <= 0.1 px for ~12 px beads.
constexpr double kMinRecall = 0.995;
constexpr double kMinPrecision = 0.995;
constexpr double kMaxRmsPx = 0.1;
// Evaluation area: beads whose centre is at least 2 diameters inside the frame (the refinement
// window of a bead near the border is cut by the border; docs/video.md gives the border figures).
constexpr double kMarginDiameters = 2.0;

struct LookCase {
  Look look;
  double background;
};

class DenseLocate : public ::testing::TestWithParam<LookCase> {};

TEST_P(DenseLocate, RecallPrecisionAndRmsOnDenseFlow) {
  KinematicOptions k;
  k.width_px = 256;
  k.height_px = 176;  // non-square
  KinematicFlow flow(k, hopper::test::Seed());
  RenderOptions r;
  r.look = GetParam().look;
  r.background_level = GetParam().background;
  std::mt19937_64 rng(hopper::test::Seed() + 5);
  LocateOptions o;
  o.look = r.look;
  o.diameter_px = k.diameter_px;
  test::MatchStats total;
  for (int f = 0; f < 4; ++f) {
    const cv::Mat frame = Render(flow, f * 3.3, r, rng);
    const Detections d = Locate(frame, o);
    const test::MatchStats s = test::Match(flow.At(f * 3.3), d, frame.size(), kMarginDiameters * k.diameter_px, 0.4 * k.diameter_px);
    total.Pool(s);
    for (double c : d.confidence) {
      ASSERT_GE(c, 0.0);
      ASSERT_LE(c, 1.0);
    }
  }
  const double rms = total.rms_px;
  RecordProperty("rms_px", std::to_string(rms));
  RecordProperty("recall", std::to_string(total.recall()));
  RecordProperty("precision", std::to_string(total.precision()));
  EXPECT_GT(total.truth, 400);
  EXPECT_GE(total.recall(), kMinRecall) << total.matched << " of " << total.truth;
  EXPECT_GE(total.precision(), kMinPrecision) << total.matched_detections << " of " << total.detected;
  EXPECT_LE(total.precision(), 1.0);
  EXPECT_LE(rms, kMaxRmsPx);
}

INSTANTIATE_TEST_SUITE_P(Looks, DenseLocate,
                         ::testing::Values(LookCase{Look::kBackLit, 200.0}, LookCase{Look::kFrontLit, 40.0}),
                         [](const auto& info) { return std::string(ToString(info.param.look)); });

struct PackingCase {
  Look look;
  double spacing_d;  // centre distance / diameter
  int fit_sweeps;
};

class TriangularLocate : public ::testing::TestWithParam<PackingCase> {};

// DEM packings are nearly triangular: six neighbours touch (or overlap by a few per cent) each
// bead, the hardest case for the back-lit look, where every shadow merges with six others.
TEST_P(TriangularLocate, RecallPrecisionAndRmsOnTouchingPackings) {
  const PackingCase c = GetParam();
  constexpr double kD = 12.0;
  const cv::Size size(241, 193);
  RenderOptions r;
  r.look = c.look;
  r.background_level = c.look == Look::kBackLit ? 200.0 : 40.0;
  LocateOptions o;
  o.look = c.look;
  o.diameter_px = kD;
  o.fit_sweeps = c.fit_sweeps;
  std::mt19937_64 rng(hopper::test::Seed() + 11);
  test::MatchStats total;
  for (int f = 0; f < 3; ++f) {
    const TruthFrame truth = TriangularPacking(size, c.spacing_d * kD, 0.3, hopper::test::Seed() + f);
    const cv::Mat frame = RenderPositions(truth.x_px, truth.y_px, kD, size, r, rng);
    const test::MatchStats s = test::Match(truth, Locate(frame, o), size, kMarginDiameters * kD, 0.25 * kD);
    total.Pool(s);
  }
  const double rms = total.rms_px;
  RecordProperty("rms_px", std::to_string(rms));
  EXPECT_GT(total.truth, 300);
  EXPECT_GE(total.recall(), kMinRecall) << total.matched << " of " << total.truth;
  EXPECT_GE(total.precision(), kMinPrecision) << total.matched_detections << " of " << total.detected;
  EXPECT_LE(rms, kMaxRmsPx);
}

INSTANTIATE_TEST_SUITE_P(Packings, TriangularLocate,
                         ::testing::Values(PackingCase{Look::kBackLit, 1.0, 1}, PackingCase{Look::kBackLit, 0.98, 1},
                                           PackingCase{Look::kBackLit, 0.98, 2}, PackingCase{Look::kFrontLit, 1.0, 1},
                                           PackingCase{Look::kFrontLit, 0.98, 1}),
                         [](const auto& info) {
                           return std::string(ToString(info.param.look)) + (info.param.spacing_d < 1.0 ? "_overlapping" : "_touching") +
                                  "_sweeps" + std::to_string(info.param.fit_sweeps);
                         });

class PileLocate : public ::testing::TestWithParam<Look> {};

// The geometry of a DEM clip of the hopper: a dense pile (touching triangular packing) between
// two large empty areas of plate, 10 d above it (where the free surface is) and 10 d below (below
// the outlet). The brightness envelope falls from the beads' level to the plate's within one
// block at both edges; front-lit, I / B - box(I / B) made a bright band of false detections
// along them (precision 0.95 on this frame, 2703 of 51996 detections on the DEM clip).
TEST_P(PileLocate, NoFalseDetectionsNextToEmptyAreas) {
  constexpr double kD = 12.0;
  const cv::Size size(241, 361);
  RenderOptions r;
  r.look = GetParam();
  r.background_level = r.look == Look::kBackLit ? 200.0 : 40.0;
  LocateOptions o;
  o.look = r.look;
  o.diameter_px = kD;
  std::mt19937_64 rng(hopper::test::Seed() + 17);
  test::MatchStats total;
  for (int f = 0; f < 3; ++f) {
    const TruthFrame packing = TriangularPacking(size, kD, 0.3, hopper::test::Seed() + 31 * f);
    TruthFrame truth;
    for (std::size_t i = 0; i < packing.size(); ++i)
      if (packing.y_px[i] >= 10 * kD && packing.y_px[i] <= 20 * kD) {
        truth.id.push_back(packing.id[i]);
        truth.x_px.push_back(packing.x_px[i]);
        truth.y_px.push_back(packing.y_px[i]);
        truth.vx_px_frame.push_back(0.0);
        truth.vy_px_frame.push_back(0.0);
      }
    const cv::Mat frame = RenderPositions(truth.x_px, truth.y_px, kD, size, r, rng);
    const test::MatchStats s = test::Match(truth, Locate(frame, o), size, kMarginDiameters * kD, 0.25 * kD);
    total.Pool(s);
  }
  const double rms = total.rms_px;
  RecordProperty("rms_px", std::to_string(rms));
  RecordProperty("precision", std::to_string(total.precision()));
  EXPECT_GT(total.truth, 400);
  EXPECT_GE(total.recall(), kMinRecall) << total.matched << " of " << total.truth;
  EXPECT_GE(total.precision(), kMinPrecision) << total.matched_detections << " of " << total.detected;
  EXPECT_LE(rms, kMaxRmsPx);
}

INSTANTIATE_TEST_SUITE_P(Looks, PileLocate, ::testing::Values(Look::kBackLit, Look::kFrontLit),
                         [](const auto& info) { return std::string(ToString(info.param)); });

TEST(Locate, SecondSweepReducesTheBackLitErrorOnOverlappingBeads) {
  // The second Gauss-Newton sweep fits every bead against its neighbours' refined models: an
  // independent check that the first sweep's remaining error comes from the neighbours' starting
  // positions (it must shrink), not from the bead model.
  constexpr double kD = 12.0;
  const cv::Size size(241, 193);
  const TruthFrame truth = TriangularPacking(size, 0.98 * kD, 0.3, hopper::test::Seed());
  RenderOptions r;
  std::mt19937_64 rng(hopper::test::Seed() + 1);
  const cv::Mat frame = RenderPositions(truth.x_px, truth.y_px, kD, size, r, rng);
  LocateOptions o;
  o.diameter_px = kD;
  const test::MatchStats one = test::Match(truth, Locate(frame, o), size, 2.0 * kD, 0.25 * kD);
  o.fit_sweeps = 2;
  const test::MatchStats two = test::Match(truth, Locate(frame, o), size, 2.0 * kD, 0.25 * kD);
  EXPECT_EQ(one.matched, one.truth);
  EXPECT_EQ(two.matched, two.truth);
  EXPECT_LT(two.rms_px, 0.9 * one.rms_px) << one.rms_px << " -> " << two.rms_px;
}

// Noise-limited radial RMS error [px] of the front-lit spot centroid (locate.cpp: disc window of
// radius w = 2.5 spot sigma, fractional weights c_p = clamp(w + 0.5 - rho, 0, 1), baseline b =
// mean over the ring w + 0.5 <= rho < w + 1.5) for one bead rendered as synthetic.cpp does
// (dome shading, erf edge, Gaussian spot; illumination left out) with the renderer's noise
// var_p = read_noise^2 + shot_gain I_p. One centroid step errs per axis by
// sqrt(sum c_p^2 var_p x_p^2) / M, M = sum c_p (I_p - b); the iteration moves the window with the
// estimate, and a window off by delta returns kappa delta (kappa from the noise-free bead:
// the spot's tails and the dome are cut by the window), so the fixed point amplifies the error by
// 1 / (1 - kappa). For the defaults: 0.0149 px per axis, kappa = 0.24, radial 0.028 px.
double SpotCentroidNoiseRmsPx(const RenderOptions& o, double d) {
  const double r = 0.5 * d, spot_s = o.spot_sigma_fraction * d, w = 2.5 * spot_s;
  const double s_e = std::sqrt(o.psf_sigma_px * o.psf_sigma_px + 1.0 / 12.0);
  auto intensity = [&](double x, double y) {
    const double rho = std::hypot(x, y), u = std::min(1.0, rho / r);
    const double edge = 0.5 * std::erfc((rho - r) / (std::sqrt(2.0) * s_e));
    return o.background_level + edge * (o.disc_level * (0.55 + 0.45 * std::sqrt(1.0 - u * u)) - o.background_level) +
           o.spot_level * std::exp(-0.5 * rho * rho / (spot_s * spot_s));
  };
  // Window centred at (x0, 0) on a bead at the origin: returns the next window position and the
  // noise of one step along x.
  auto step = [&](double x0, double* sigma_x) {
    const int reach = static_cast<int>(w + 3.0);
    double ring = 0.0, ring_n = 0.0;
    for (int y = -reach; y <= reach; ++y)
      for (int x = -reach; x <= reach; ++x) {
        const double rho = std::hypot(x - x0, y);
        if (rho >= w + 0.5 && rho < w + 1.5) {
          ring += intensity(x, y);
          ring_n += 1.0;
        }
      }
    const double b = ring / ring_n;
    double mass = 0.0, mx = 0.0, var = 0.0;
    for (int y = -reach; y <= reach; ++y)
      for (int x = -reach; x <= reach; ++x) {
        const double dx = x - x0, c = std::clamp(w + 0.5 - std::hypot(dx, y), 0.0, 1.0);
        if (c <= 0.0) continue;
        const double v = intensity(x, y);
        mass += c * (v - b);
        mx += c * (v - b) * dx;
        var += c * c * (o.read_noise * o.read_noise + o.shot_gain * v) * dx * dx;
      }
    *sigma_x = std::sqrt(var) / mass;
    return x0 + mx / mass;
  };
  double sigma_x = 0.0, unused = 0.0;
  step(0.0, &sigma_x);
  const double kappa = (step(0.25, &unused) - step(-0.25, &unused)) / 0.5;
  return std::sqrt(2.0) * sigma_x / (1.0 - kappa);
}

TEST(Locate, IsolatedBeadsOnNonSquareFrameWithinTheNoiseLimit) {
  // Beads far apart: nothing but the bead's own symmetric profile and the noise enter the window.
  // Limits. Front-lit: the RMS over n beads of errors with radial RMS sigma_r (noise, computed
  // above) has E[rms^2] = sigma_r^2 and, r^2 being exponential, a relative standard deviation
  // 1 / sqrt(n) of rms^2; the limit is 4 of those above, plus in quadrature the systematic part
  // s0 measured on the same beads rendered without noise (illumination gradient, pixel sampling
  // of the window; 0.009-0.010 px, asserted <= 0.015 px): for n ~ 46 about 0.037 px (measured
  // 0.027-0.034 px over seeds 1-8). Back-lit (a fit over the whole edge, far more pixels):
  // 0.05 px, measured 0.013-0.017 px.
  const cv::Size size(301, 157);
  const TruthFrame truth = RandomPacking(size, 12.0, 30.0, 4.0, hopper::test::Seed());
  for (Look look : {Look::kBackLit, Look::kFrontLit}) {
    RenderOptions r;
    r.look = look;
    r.background_level = look == Look::kBackLit ? 200.0 : 40.0;
    std::mt19937_64 rng(hopper::test::Seed());
    const cv::Mat frame = RenderPositions(truth.x_px, truth.y_px, 12.0, size, r, rng);
    LocateOptions o;
    o.look = look;
    o.diameter_px = 12.0;
    const test::MatchStats s = test::Match(truth, Locate(frame, o), size, 12.0, 4.0);
    EXPECT_EQ(s.matched, s.truth) << ToString(look);
    EXPECT_EQ(s.detected, s.truth) << ToString(look);
    ASSERT_GT(s.matched, 30) << ToString(look);
    double limit = 0.05;
    if (look == Look::kFrontLit) {
      RenderOptions quiet = r;
      quiet.read_noise = 0.0;
      quiet.shot_gain = 0.0;
      const cv::Mat clean = RenderPositions(truth.x_px, truth.y_px, 12.0, size, quiet, rng);
      const double s0 = test::Match(truth, Locate(clean, o), size, 12.0, 4.0).rms_px;
      EXPECT_LE(s0, 0.015) << "systematic error without noise";
      const double sigma_r = SpotCentroidNoiseRmsPx(r, 12.0);
      EXPECT_NEAR(sigma_r, 0.028, 0.002);  // the figure quoted above
      limit = std::sqrt(sigma_r * sigma_r * (1.0 + 4.0 / std::sqrt(static_cast<double>(s.matched))) + s0 * s0);
    }
    RecordProperty(std::string("rms_px_") + ToString(look), std::to_string(s.rms_px));
    EXPECT_LE(s.rms_px, limit) << ToString(look);
  }
}

TEST(Locate, SixteenBitFramesGiveTheSamePositionsAsEightBit) {
  const cv::Size size(160, 120);
  const TruthFrame truth = RandomPacking(size, 12.0, 13.0, 0.4, hopper::test::Seed());
  RenderOptions r;
  r.read_noise = 0.0;
  r.shot_gain = 0.0;
  std::mt19937_64 rng(1);
  const cv::Mat f8 = RenderPositions(truth.x_px, truth.y_px, 12.0, size, r, rng);
  r.bit_depth = 16;
  const cv::Mat f16 = RenderPositions(truth.x_px, truth.y_px, 12.0, size, r, rng);
  ASSERT_EQ(f16.type(), CV_16UC1);
  LocateOptions o;
  const test::MatchStats s8 = test::Match(truth, Locate(f8, o), size, 24.0, 4.0);
  const test::MatchStats s16 = test::Match(truth, Locate(f16, o), size, 24.0, 4.0);
  EXPECT_EQ(s8.matched, s8.truth);
  EXPECT_EQ(s16.matched, s16.truth);
  EXPECT_LE(s16.rms_px, s8.rms_px + 0.01);  // finer quantisation never hurts
  EXPECT_LE(s16.rms_px, kMaxRmsPx);
}

TEST(Locate, EmptyFrameGivesNoDetections) {
  for (Look look : {Look::kBackLit, Look::kFrontLit}) {
    cv::Mat frame(100, 140, CV_8UC1, cv::Scalar(180));
    cv::Mat noise(frame.size(), CV_8UC1);
    cv::randn(noise, 0, 2);
    frame += noise;
    LocateOptions o;
    o.look = look;
    EXPECT_EQ(Locate(frame, o).size(), 0u) << ToString(look);
  }
}

TEST(Locate, MaskAndRoiRemoveDetections) {
  const cv::Size size(200, 120);
  const TruthFrame truth = RandomPacking(size, 12.0, 16.0, 1.0, hopper::test::Seed());
  RenderOptions r;
  std::mt19937_64 rng(2);
  const cv::Mat frame = RenderPositions(truth.x_px, truth.y_px, 12.0, size, r, rng);
  LocateOptions o;
  const Detections all = Locate(frame, o);
  o.mask = cv::Mat(size, CV_8UC1, cv::Scalar(0));
  o.mask(cv::Rect(0, 0, 100, 120)).setTo(255);
  const Detections left = Locate(frame, o);
  EXPECT_GT(left.size(), 0u);
  EXPECT_LT(left.size(), all.size());
  for (double x : left.x_px) EXPECT_LT(x, 100.5);
  o.mask = cv::Mat();
  o.roi = cv::Rect(100, 0, 100, 120);
  const Detections right = Locate(frame, o);
  for (double x : right.x_px) EXPECT_GT(x, 99.5);
  EXPECT_NEAR(static_cast<double>(left.size() + right.size()), static_cast<double>(all.size()), 2.0);
}

TEST(Locate, RejectsBadOptionsAndFrames) {
  LocateOptions o;
  o.diameter_px = 1.0;
  std::string why;
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("diameter_px = 1"), std::string::npos) << why;
  LocateOptions sweeps;
  sweeps.fit_sweeps = 0;
  EXPECT_FALSE(sweeps.Validate(&why));
  EXPECT_NE(why.find("fit_sweeps = 0"), std::string::npos) << why;
  EXPECT_THROW(Locate(cv::Mat(10, 10, CV_8UC1, cv::Scalar(0)), o), InputError);
  LocateOptions good;
  EXPECT_THROW(Locate(cv::Mat(), good), InputError);
  EXPECT_THROW(Locate(cv::Mat(20, 20, CV_8UC3, cv::Scalar(0, 0, 0)), good), InputError);
  EXPECT_THROW(Locate(cv::Mat(20, 20, CV_64FC1, cv::Scalar(0)), good), InputError);
}

TEST(Locate, WrongDiameterFindsFarFewerBeads) {
  KinematicOptions k;
  k.width_px = 200;
  k.height_px = 140;
  KinematicFlow flow(k, hopper::test::Seed());
  RenderOptions r;
  std::mt19937_64 rng(3);
  const cv::Mat frame = Render(flow, 0.0, r, rng);
  LocateOptions o;
  const std::size_t right = Locate(frame, o).size();
  o.diameter_px = 40.0;
  const std::size_t wrong = Locate(frame, o).size();
  EXPECT_LT(wrong, right / 4);
}

}  // namespace
}  // namespace hopper::video
