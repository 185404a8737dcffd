// Detection of things that are not beads and of beads cut by the frame border (tests/exp/video):
// rendered back-lit frames with exact truth. A dark line (a water or free-surface line, a plate
// edge, a scratch) and a dark frame edge must give no detection while every bead is still found
// (the detector's goodness of fit, LocateOptions::max_misfit); beads whose disc is cut by the
// border are fitted with its visible part, their centre possibly outside the frame, and flagged
// partial (LocateOptions::min_visible).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include <fmt/format.h>

#include "exp/video/locate.hpp"
#include "exp/video/synthetic.hpp"
#include "test_util.hpp"
#include "video_test_util.hpp"

namespace hopper::video {
namespace {

constexpr double kD = 12.0;

// A gapped triangular packing (spacing 1.05 d, +-0.3 px offsets) over the frame, with no bead
// within `clear_px` of the horizontal line y = line_y_px nor within edge_px + clear_px of the
// left border; the line and the dark left edge drawn when `dark`.
struct Scene {
  TruthFrame truth;
  RenderOptions render;
};
Scene DarkLineScene(cv::Size size, double line_y_px, double edge_px, bool dark, std::uint64_t seed, double line_w = 3.0, double line_t = 0.15, double edge_t = 0.15) {
  Scene s;
  const TruthFrame all = TriangularPacking(size, 1.05 * kD, 0.3, seed);
  const double r = 0.5 * kD, clear = 2.0;
  for (std::size_t i = 0; i < all.size(); ++i) {
    if (std::abs(all.y_px[i] - line_y_px) < r + 1.5 + clear || all.x_px[i] < edge_px + r + clear) continue;
    if (all.x_px[i] > size.width - 1 - r || all.y_px[i] < r || all.y_px[i] > size.height - 1 - r) continue;  // whole beads only
    s.truth.id.push_back(all.id[i]);
    s.truth.x_px.push_back(all.x_px[i]);
    s.truth.y_px.push_back(all.y_px[i]);
  }
  if (dark) {
    DarkLine line;  // 3 px, as dark as a bead
    line.x0_px = 0.0;
    line.x1_px = size.width;
    line.y0_px = line.y1_px = line_y_px;
    line.width_px = line_w;
    line.transmission = line_t;
    DarkLine edge;  // a band of edge_px along the left border
    edge.x0_px = edge.x1_px = -0.5;
    edge.y0_px = 0.0;
    edge.y1_px = size.height;
    edge.width_px = 2.0 * edge_px;
    edge.transmission = edge_t;
    s.render.dark_lines = {line, edge};
  }
  return s;
}

// The frame of the issue: a 3 px dark line across the packing (as dark as a bead) and a dark band
// of 5 px along the left border; every other case varies the line's width and darkness (a
// scratch of 1.5 px, a shadow of 6-12 px as wide as a bead, an opaque line) and the edge's.
struct DarkCase {
  double line_width_px, line_transmission, edge_px, edge_transmission;
};
class RejectNonBeads : public ::testing::TestWithParam<DarkCase> {};

TEST_P(RejectNonBeads, NoFalseDetectionAndEveryBeadFound) {
  const DarkCase c = GetParam();
  const cv::Size size(240, 180);
  const std::uint64_t seed = hopper::test::Seed();
  std::int64_t rejected = 0;
  for (const bool dark : {false, true}) {
    const Scene s = DarkLineScene(size, 90.0, c.edge_px, dark, seed, c.line_width_px, c.line_transmission, c.edge_transmission);
    std::mt19937_64 rng(seed + 11);
    const cv::Mat frame = RenderPositions(s.truth.x_px, s.truth.y_px, kD, size, s.render, rng);
    LocateOptions o;
    o.diameter_px = kD;
    const Detections d = Locate(frame, o);
    const test::MatchStats m = test::Match(s.truth, d, size, 0.0, 0.3 * kD);
    EXPECT_GT(m.truth, 200);
    EXPECT_EQ(m.matched, m.truth) << (dark ? "with" : "without") << " the dark line and edge";
    EXPECT_EQ(m.matched_detections, m.detected) << (dark ? "with" : "without") << " the dark line and edge: false detections";
    EXPECT_LE(m.rms_px, 0.05);
    if (dark) rejected = d.rejected_misfit;
    else EXPECT_EQ(d.rejected_misfit, 0);
    // Every detection fits (the cut is doubled within a support of the border).
    for (std::size_t i = 0; i < d.size(); ++i) EXPECT_LE(d.misfit[i], 0.2) << "at (" << d.x_px[i] << ", " << d.y_px[i] << ")";
  }
  // The line and the edge were found as candidates and rejected by the fit, not missed.
  EXPECT_GE(rejected, 10);
  // Without the cut they are detections (the threshold on the signal cannot remove them).
  const Scene s = DarkLineScene(size, 90.0, c.edge_px, true, seed, c.line_width_px, c.line_transmission, c.edge_transmission);
  std::mt19937_64 rng(seed + 11);
  const cv::Mat frame = RenderPositions(s.truth.x_px, s.truth.y_px, kD, size, s.render, rng);
  LocateOptions off;
  off.diameter_px = kD;
  off.max_misfit = 0.0;
  const Detections d = Locate(frame, off);
  const test::MatchStats m = test::Match(s.truth, d, size, 0.0, 0.3 * kD);
  EXPECT_GE(m.detected - m.matched_detections, 10) << "no false detection even without the cut: the scene tests nothing";
  EXPECT_EQ(d.rejected_misfit, 0);
}

INSTANTIATE_TEST_SUITE_P(Cases, RejectNonBeads,
                         ::testing::Values(DarkCase{3, 0.15, 5, 0.15}, DarkCase{1.5, 0.3, 8, 0.15}, DarkCase{6, 0.3, 10, 0.05},
                                           DarkCase{8, 0.5, 3, 0.15}, DarkCase{12, 0.15, 14, 0.15}, DarkCase{4, 0.0, 6, 0.0}),
                         [](const auto& info) {
                           return fmt::format("line{}px_edge{}px", static_cast<int>(info.param.line_width_px * 10),
                                              static_cast<int>(info.param.edge_px));
                         });

// Beads crossed by a dark line (a scratch or a water line over the bead layer): a gapped
// triangular packing with a horizontal and a slanted 3 px line as dark as a bead straight across
// it. The line adds to the optical density of the beads under it, and without a model of the line
// they are rejected with it; LocateOptions::model_dark_bands models it as a band (position,
// angle, width, darkness) beside the beads. LocateUnderDarkLines: two such frames, the crossed
// beads and those clear of the lines matched to their truth (`false_detections`: detections of
// no true bead).
struct CrossedStats {
  test::MatchStats crossed, clear;
  std::int64_t crossed_truth = 0, false_detections = 0, rejected = 0;
};
CrossedStats LocateUnderDarkLines(bool model_dark_bands) {
  CrossedStats out;
  test::MatchStats& crossed = out.crossed;
  test::MatchStats& clear = out.clear;
  std::int64_t& crossed_truth = out.crossed_truth;
  const cv::Size size(240, 180);
  const double r = 0.5 * kD;
  for (int frame_index = 0; frame_index < 2; ++frame_index) {
    const std::uint64_t seed = hopper::test::Seed() + 101 * frame_index;
    const TruthFrame all = TriangularPacking(size, 1.05 * kD, 0.3, seed);
    RenderOptions render;
    DarkLine flat;  // horizontal, 3 px, transmission 0.15 (as dark as a bead)
    flat.x0_px = 0.0;
    flat.x1_px = size.width;
    flat.y0_px = flat.y1_px = 55.3 + 3.0 * frame_index;
    DarkLine slanted = flat;  // about 6 degrees
    slanted.y0_px = 118.0;
    slanted.y1_px = 143.0 - 4.0 * frame_index;
    render.dark_lines = {flat, slanted};
    // Distance of a point to each line.
    auto distance = [&](const DarkLine& l, double x, double y) {
      const double len = std::hypot(l.x1_px - l.x0_px, l.y1_px - l.y0_px);
      return std::abs((x - l.x0_px) * (l.y1_px - l.y0_px) - (y - l.y0_px) * (l.x1_px - l.x0_px)) / len;
    };
    TruthFrame near, far;
    for (std::size_t i = 0; i < all.size(); ++i) {
      const double x = all.x_px[i], y = all.y_px[i];
      if (x < r || y < r || x > size.width - 1 - r || y > size.height - 1 - r) continue;  // whole beads only
      // Crossed: the bead's disc reaches the line (r + half its width + the blur).
      const bool on = distance(flat, x, y) < r + 2.5 || distance(slanted, x, y) < r + 2.5;
      TruthFrame& t = on ? near : far;
      t.id.push_back(all.id[i]);
      t.x_px.push_back(x);
      t.y_px.push_back(y);
    }
    TruthFrame both = far;
    both.id.insert(both.id.end(), near.id.begin(), near.id.end());
    both.x_px.insert(both.x_px.end(), near.x_px.begin(), near.x_px.end());
    both.y_px.insert(both.y_px.end(), near.y_px.begin(), near.y_px.end());
    std::mt19937_64 rng(seed + 7);
    const cv::Mat image = RenderPositions(both.x_px, both.y_px, kD, size, render, rng);
    LocateOptions o;
    o.diameter_px = kD;
    o.model_dark_bands = model_dark_bands;
    const Detections d = Locate(image, o);
    const test::MatchStats m = test::Match(both, d, size, 0.0, 0.3 * kD);
    out.false_detections += m.detected - m.matched_detections;
    out.rejected += d.rejected_misfit;
    std::vector<int> index;
    test::Match(both, d, size, 0.0, 0.3 * kD, &index);
    Detections on_line, off_line;
    for (std::size_t i = 0; i < d.size(); ++i) {
      const bool on = index[i] >= static_cast<int>(far.size());
      (on ? on_line : off_line).Add(d.x_px[i], d.y_px[i], d.signal[i], d.confidence[i]);
    }
    crossed.Pool(test::Match(near, on_line, size, 0.0, 0.3 * kD));
    clear.Pool(test::Match(far, off_line, size, 0.0, 0.3 * kD));
    crossed_truth += static_cast<std::int64_t>(near.size());
  }
  return out;
}

// What the dark-band step (LocateOptions::model_dark_bands, experimental) reaches today: most
// crossed beads kept, no false detection; without it nearly all are lost.
TEST(CrossedBeads, BandStepKeepsMostWithoutFalseDetections) {
  const CrossedStats off = LocateUnderDarkLines(false);
  EXPECT_GE(off.crossed_truth, 60);
  EXPECT_LE(off.crossed.recall(), 0.2) << "the lines no longer spoil the crossed beads: the scene tests nothing";
  EXPECT_GE(off.rejected, 20) << "the lines were not seen as candidates: the scene tests nothing";
  EXPECT_EQ(off.false_detections, 0);
  const CrossedStats on = LocateUnderDarkLines(true);
  RecordProperty("crossed_recall", std::to_string(on.crossed.recall()));
  RecordProperty("crossed_rms_px", std::to_string(on.crossed.rms_px));
  EXPECT_GE(on.crossed.recall(), 0.7) << on.crossed.matched << " of " << on.crossed.truth << " crossed beads found";
  EXPECT_EQ(on.false_detections, 0) << "the lines gave detections";
  EXPECT_GE(on.clear.recall(), off.clear.recall());
}

// The goal of the dark-band step, not reached yet (docs/video.md): disabled, run with
// --gtest_also_run_disabled_tests.
TEST(CrossedBeads, DISABLED_FoundUnderADarkLine) {
  const CrossedStats s = LocateUnderDarkLines(true);
  EXPECT_GE(s.crossed.recall(), 0.99) << s.crossed.matched << " of " << s.crossed.truth << " crossed beads found";
  EXPECT_LE(s.crossed.rms_px, 0.1) << "crossed beads";
  EXPECT_GE(s.clear.recall(), 0.995) << s.clear.matched << " of " << s.clear.truth << " beads clear of the lines found";
  EXPECT_LE(s.clear.rms_px, 0.05) << "beads clear of the lines";
  EXPECT_EQ(s.false_detections, 0);
}

// Beads cut by the frame border: isolated beads (spacing 1.5 d) along all four borders, with
// centres from 0.07 d outside to d inside the frame (at least 40 % of the disc visible, above the
// default min_visible of 35 %), fitted with the visible part of their disc.
TEST(PartialBeads, FoundFlaggedAndWithBoundedError) {
  const cv::Size size(203, 167);
  std::mt19937_64 place(hopper::test::Seed());
  std::uniform_real_distribution<double> offset(-0.07 * kD, kD), along(0.0, 1.0);
  TruthFrame t;
  auto add = [&](double x, double y) {
    t.id.push_back(static_cast<std::int64_t>(t.id.size()));
    t.x_px.push_back(x);
    t.y_px.push_back(y);
  };
  for (double u = 2.0 * kD; u < size.width - 2.0 * kD; u += 1.5 * kD) {
    add(u + along(place), -0.5 + offset(place));
    add(u + along(place), size.height - 0.5 - offset(place));
  }
  for (double v = 2.0 * kD; v < size.height - 2.0 * kD; v += 1.5 * kD) {
    add(-0.5 + offset(place), v + along(place));
    add(size.width - 0.5 - offset(place), v + along(place));
  }
  RenderOptions r;
  std::mt19937_64 rng(hopper::test::Seed() + 3);
  const cv::Mat frame = RenderPositions(t.x_px, t.y_px, kD, size, r, rng);
  LocateOptions o;
  o.diameter_px = kD;
  const Detections d = Locate(frame, o);
  std::vector<int> index;
  const test::MatchStats m = test::Match(t, d, size, -kD, 0.3 * kD, &index);
  EXPECT_EQ(m.matched, m.truth);
  EXPECT_EQ(m.matched_detections, static_cast<std::int64_t>(d.size())) << "false detections";
  for (std::size_t j = 0; j < t.size(); ++j)
    if (std::find(index.begin(), index.end(), static_cast<int>(j)) == index.end()) ADD_FAILURE() << "missed bead at " << t.x_px[j] << ", " << t.y_px[j];
  for (std::size_t i = 0; i < d.size(); ++i) if (index[i] < 0) ADD_FAILURE() << "false at " << d.x_px[i] << ", " << d.y_px[i] << " misfit " << d.misfit[i];
  double worst = 0.0, sum2 = 0.0;
  int cut = 0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    const int j = index[i];
    ASSERT_GE(j, 0);
    const double e = std::hypot(d.x_px[i] - t.x_px[j], d.y_px[i] - t.y_px[j]);
    worst = std::max(worst, e);
    sum2 += e * e;
    // The disc of radius d/2 crosses the border [-0.5, size - 0.5] exactly when flagged.
    const double inside = std::min({t.x_px[j] + 0.5, t.y_px[j] + 0.5, size.width - 0.5 - t.x_px[j], size.height - 0.5 - t.y_px[j]});
    if (std::abs(inside - 0.5 * kD) > 0.5) {
      EXPECT_EQ(d.partial[i], inside < 0.5 * kD ? 1 : 0) << "bead at " << t.x_px[j] << ", " << t.y_px[j];
    }
    cut += d.partial[i];
  }
  RecordProperty("rms_px", std::to_string(std::sqrt(sum2 / d.size())));
  EXPECT_GT(cut, 10);
  EXPECT_LE(worst, 0.25) << "largest position error of a bead cut by the border";
  EXPECT_LE(std::sqrt(sum2 / d.size()), 0.1);
}

TEST(PartialBeads, TooLittleInsideIsNotABead) {
  // Centres 0.2 d outside: a quarter of the disc in the frame, less than min_visible (35 %).
  const cv::Size size(120, 90);
  const std::vector<double> x = {-0.5 - 0.2 * kD, 60.0}, y = {45.0, -0.5 - 0.2 * kD};
  RenderOptions r;
  std::mt19937_64 rng(5);
  LocateOptions o;
  o.diameter_px = kD;
  EXPECT_EQ(Locate(RenderPositions(x, y, kD, size, r, rng), o).size(), 0u);
  o.min_visible = 0.15;
  EXPECT_EQ(Locate(RenderPositions(x, y, kD, size, r, rng), o).size(), 2u);
}

}  // namespace
}  // namespace hopper::video
