// Several bead populations in one back-lit frame (exp/video/populations.hpp) and beads crossed by
// a dark line, on rendered frames with exact truth: a bidisperse chain flow of large opaque and
// small glass (lens look) beads must be found per population with recall and precision >= 99.5 %
// and RMS <= 0.1 px, each bead with its own population's label; a dark line and a dark frame edge
// give no false detection of either population; [[population]] tables read with file:line
// errors; tracks never change population.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <fmt/format.h>

#include "core/config.hpp"
#include "core/error.hpp"
#include "exp/video/frame_source.hpp"
#include "exp/video/populations.hpp"
#include "exp/video/synthetic.hpp"
#include "exp/video/tracking.hpp"
#include "bead_model.hpp"  // detail::VisibleFraction (exp/video/src)
#include "test_util.hpp"

namespace hopper::video {
namespace {

std::vector<Population> LargeOpaqueSmallGlass() {
  Population large, small;
  large.name = "large";
  large.diameter_px = 12.0;
  small.name = "small";
  small.diameter_px = 8.0;
  small.look = BeadLook::kGlass;
  return {large, small};
}

// Detections and truth of one population (truth rows of `population`, detections labelled so).
TruthMatch MatchPopulation(const MixedTruth& t, const Detections& d, std::uint8_t population, cv::Size size, double margin, double max_d) {
  TruthFrame truth;
  for (std::size_t i = 0; i < t.beads.size(); ++i)
    if (t.population[i] == population) {
      truth.id.push_back(t.beads.id[i]);
      truth.x_px.push_back(t.beads.x_px[i]);
      truth.y_px.push_back(t.beads.y_px[i]);
    }
  std::vector<double> x, y;
  for (std::size_t i = 0; i < d.size(); ++i)
    if (d.population.empty() ? population == 0 : d.population[i] == population) {
      x.push_back(d.x_px[i]);
      y.push_back(d.y_px[i]);
    }
  return MatchToTruth(truth, x, y, size, margin, max_d);
}

MixedFlow BidisperseFlow(cv::Size size, std::uint64_t seed) {
  MixedFlowOptions m;
  m.kinematic.width_px = size.width;
  m.kinematic.height_px = size.height;
  m.kinematic.v_outlet_px_frame = 3.0;
  m.diameters_px = {12.0, 8.0};
  m.fractions = {0.6, 0.4};
  return MixedFlow(m, seed);
}

TEST(Populations, BidisperseFlowFoundPerPopulationWithItsLabel) {
  const cv::Size size(200, 150);
  const std::uint64_t seed = hopper::test::Seed();
  const MixedFlow flow = BidisperseFlow(size, seed);
  LocateOptions o;
  o.populations = LargeOpaqueSmallGlass();
  o.diameter_px = 12.0;
  RenderOptions render;
  std::mt19937_64 rng(seed + 5);
  TruthMatch per[2];
  for (int f = 0; f < 4; ++f) {
    const MixedTruth t = flow.At(f * 3.0);
    const Detections d = Locate(RenderMixed(t, {0, 1}, size, render, rng), o);
    ASSERT_EQ(d.population.size(), d.size());
    for (std::uint8_t p = 0; p < 2; ++p) per[p].Add(MatchPopulation(t, d, p, size, 12.0, 0.25 * o.populations[p].diameter_px));
  }
  for (int p = 0; p < 2; ++p) {
    const TruthMatch& m = per[p];
    SCOPED_TRACE(o.populations[p].name);
    ASSERT_GT(m.truth, 150);
    const double recall = static_cast<double>(m.matched) / m.truth;
    const double precision = static_cast<double>(m.detections - m.unmatched_detections) / m.detections;
    EXPECT_GE(recall, 0.995) << m.matched << " of " << m.truth;
    EXPECT_GE(precision, 0.995) << m.unmatched_detections << " false of " << m.detections;
    EXPECT_LE(m.rms_px(), 0.1);
    RecordProperty(o.populations[p].name + "_rms_px", std::to_string(m.rms_px()));
  }
}

// What one diameter does on that flow (the configuration before populations): the glass beads
// are not found as what they are.
TEST(Populations, OneDiameterMissesTheSmallGlassBeads) {
  const cv::Size size(200, 150);
  const std::uint64_t seed = hopper::test::Seed();
  const MixedFlow flow = BidisperseFlow(size, seed);
  LocateOptions o;
  o.diameter_px = 12.0;
  RenderOptions render;
  std::mt19937_64 rng(seed + 5);
  const MixedTruth t = flow.At(0.0);
  const Detections d = Locate(RenderMixed(t, {0, 1}, size, render, rng), o);
  const TruthMatch small = MatchPopulation(t, d, 1, size, 12.0, 2.0);  // every detection is labelled 0
  EXPECT_EQ(small.matched, 0);
}

// The bidisperse flow under a 3 px dark line as dark as a bead and a dark band of 5 px along the
// left border (a water line, a plate edge): no false detection of either population, and the
// opaque beads clear of both (8 px) all found.
TEST(Populations, NoFalseDetectionOnADarkLineOrEdge) {
  const cv::Size size(200, 150);
  const std::uint64_t seed = hopper::test::Seed();
  const MixedFlow flow = BidisperseFlow(size, seed);
  LocateOptions o;
  o.populations = LargeOpaqueSmallGlass();
  o.diameter_px = 12.0;
  RenderOptions render;
  DarkLine line;
  line.x0_px = 0.0;
  line.x1_px = size.width;
  line.y0_px = line.y1_px = 70.0;
  DarkLine edge;
  edge.x0_px = edge.x1_px = -0.5;
  edge.y1_px = size.height;
  edge.width_px = 10.0;
  render.dark_lines = {line, edge};
  std::mt19937_64 rng(seed + 7);
  std::int64_t rejected = 0;
  for (int f = 0; f < 3; ++f) {
    const MixedTruth all = flow.At(f * 3.0);
    const Detections d = Locate(RenderMixed(all, {0, 1}, size, render, rng), o);
    rejected += d.rejected_misfit;
    for (std::uint8_t p = 0; p < 2; ++p) {
      constexpr double kClear = 8.0;
      MixedTruth clear;  // beads kClear px clear of the line and the edge band
      for (std::size_t i = 0; i < all.beads.size(); ++i)
        if (std::abs(all.beads.y_px[i] - 70.0) >= 0.5 * all.diameter_px[i] + 1.5 + kClear && all.beads.x_px[i] >= 5.0 + 0.5 * all.diameter_px[i] + kClear) {
          clear.beads.id.push_back(all.beads.id[i]);
          clear.beads.x_px.push_back(all.beads.x_px[i]);
          clear.beads.y_px.push_back(all.beads.y_px[i]);
          clear.population.push_back(all.population[i]);
        }
      const TruthMatch found = MatchPopulation(clear, d, p, size, 12.0, 0.25 * o.populations[p].diameter_px);
      const TruthMatch any = MatchPopulation(all, d, p, size, 0.0, 0.25 * o.populations[p].diameter_px);
      SCOPED_TRACE(o.populations[p].name);
      // Known limit (docs/video.md): with the line in the frame, ~10 % of the glass beads clear of
      // it are lost (none without it, none with the edge alone): those touching a bead crossed by
      // the line, whose fit the line spoils (misfit 0.2-0.6 even without the cut); the opaque ones
      // are all found.
      if (p == 0)
        EXPECT_EQ(found.matched, found.truth) << "beads clear of the line";
      else
        EXPECT_GE(found.matched, 0.85 * found.truth) << "glass beads clear of the line";
      RecordProperty(fmt::format("frame{}_{}_found", f, o.populations[p].name), fmt::format("{}/{}", found.matched, found.truth));
      EXPECT_EQ(any.unmatched_detections, 0) << "false detections";
    }
  }
  EXPECT_GE(rejected, 10) << "the line and the edge are found as candidates and rejected";
}

// Beads whose disc crosses the frame border with at least 45 % of it inside, per population:
// found (matched within d/4 to a detection of their own population), flagged partial, their
// error; and detections within d of the border that match no bead of their population within d/4.
struct BorderCount {
  int truth[2] = {0, 0}, found[2] = {0, 0}, flagged[2] = {0, 0}, false_near[2] = {0, 0};
  double sum_sq_px[2] = {0.0, 0.0};
  double rms_px(int p) const { return found[p] > 0 ? std::sqrt(sum_sq_px[p] / found[p]) : 0.0; }
};

bool WithinOfBorder(double x, double y, double distance, cv::Size size) {
  return x < distance || y < distance || x > size.width - 1 - distance || y > size.height - 1 - distance;
}

void CountBorderBeads(const MixedTruth& t, const Detections& d, const std::vector<Population>& pops, cv::Size size, BorderCount* c) {
  for (std::uint8_t p = 0; p < 2; ++p) {
    const double dia = pops[p].diameter_px;
    for (std::size_t i = 0; i < t.beads.size(); ++i) {
      const double x = t.beads.x_px[i], y = t.beads.y_px[i];
      if (t.population[i] != p || !WithinOfBorder(x, y, 0.5 * dia, size) || detail::VisibleFraction(x, y, 0.5 * dia, size) < 0.45) continue;
      ++c->truth[p];
      int best = -1;
      double best_d = 0.25 * dia;
      for (std::size_t k = 0; k < d.size(); ++k) {
        const double e = std::hypot(d.x_px[k] - x, d.y_px[k] - y);
        if (d.population[k] == p && e < best_d) {
          best_d = e;
          best = static_cast<int>(k);
        }
      }
      if (best < 0) continue;
      ++c->found[p];
      c->flagged[p] += d.partial[best];
      c->sum_sq_px[p] += best_d * best_d;
    }
    for (std::size_t k = 0; k < d.size(); ++k) {
      if (d.population[k] != p || !WithinOfBorder(d.x_px[k], d.y_px[k], dia, size)) continue;
      bool match = false;
      for (std::size_t i = 0; i < t.beads.size(); ++i)
        match = match || (t.population[i] == p && std::hypot(t.beads.x_px[i] - d.x_px[k], t.beads.y_px[i] - d.y_px[k]) < 0.25 * dia);
      c->false_near[p] += !match;
    }
  }
}

// Beads cut by the frame border, found with their own population's label and flagged partial,
// over 3 seeds x 4 frames of the bidisperse flow. Fixed seeds 1-3 (not HOPPER_TEST_SEED): the
// glass beads' recall depends on where the chains fall against the walls, and these seeds put a
// column of touching glass beads with their centre 2.8 px inside the right edge (seed 3): 78 of
// 122 were found before the border groups (docs/video.md, "Known limits"). The 4 false glass
// detections are opaque beads with less than 45 % of their disc inside, found as the smaller
// glass bead (as before: no new ones).
TEST(Populations, BorderCutBeadsFoundAndFlaggedPartial) {
  const cv::Size size(200, 150);
  LocateOptions o;
  o.populations = LargeOpaqueSmallGlass();
  o.diameter_px = 12.0;
  BorderCount c;
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    const MixedFlow flow = BidisperseFlow(size, seed);
    RenderOptions render;
    std::mt19937_64 rng(seed + 5);
    for (int f = 0; f < 4; ++f) {
      const MixedTruth t = flow.At(f * 3.0);
      CountBorderBeads(t, Locate(RenderMixed(t, {0, 1}, size, render, rng), o), o.populations, size, &c);
    }
  }
  for (int p = 0; p < 2; ++p) {
    SCOPED_TRACE(o.populations[p].name);
    ASSERT_GT(c.truth[p], 100);
    RecordProperty(o.populations[p].name + "_border_found", fmt::format("{}/{}", c.found[p], c.truth[p]));
    EXPECT_EQ(c.flagged[p], c.found[p]) << "found border-cut beads flagged partial";
    EXPECT_LE(c.rms_px(p), 0.1);
  }
  EXPECT_EQ(c.found[0], c.truth[0]) << "opaque border-cut beads";
  EXPECT_GE(c.found[1], 0.95 * c.truth[1]) << "glass border-cut beads: " << c.found[1] << " of " << c.truth[1];
  EXPECT_EQ(c.false_near[0], 0) << "false opaque detections within d of the border";
  EXPECT_LE(c.false_near[1], 4) << "false glass detections within d of the border";
}

// A bead of the other population at the same place is a new track, never the continuation.
TEST(PopulationLinker, TracksNeverChangePopulation) {
  LinkOptions lo;
  lo.search_radius_px = 5.0;
  PopulationLinker linker(lo, 2);
  Detections a;
  a.frame = 0;
  a.Add(10.0, 10.0, 1.0, 1.0);
  a.Add(40.0, 10.0, 1.0, 1.0);
  a.population = {0, 1};
  const Detections la = linker.Push(a);
  Detections b;
  b.frame = 1;
  b.Add(11.0, 10.0, 1.0, 1.0);  // near the first, but of population 1
  b.Add(41.0, 10.0, 1.0, 1.0);  // near the second, of population 1: its continuation
  b.population = {1, 1};
  const Detections lb = linker.Push(b);
  EXPECT_NE(lb.track_id[0], la.track_id[0]);
  EXPECT_EQ(lb.track_id[1], la.track_id[1]);
  for (const Detections* d : {&la, &lb})
    for (std::size_t i = 0; i < d->size(); ++i) EXPECT_EQ(d->track_id[i] % 2, d->population[i]);
  EXPECT_EQ(linker.stats().tracks_started, 3);
}

// [[population]] tables of track.toml: read, defaulted, and errors naming file:line and key.
class PopulationConfig : public ::testing::Test {
 protected:
  void SetUp() override {
    const cv::Mat frame(40, 60, CV_8UC1, cv::Scalar(128));
    FrameSink sink(dir_ / "frames", "png", frame.size(), 100.0);
    sink.Write(frame);
  }
  TrackOptions Read(const std::string& tables, const std::string& detect = "") {
    FrameSource source(dir_ / "frames");
    const std::string text = "[video]\nfps = 500\n[scale]\nmm_per_px = 0.1667\n[detect]\nlook = \"backlit\"\n" + detect + tables;
    return ReadTrackOptions(ConfigFile::FromString(text, dir_ / "t.toml"), source);
  }
  void ExpectError(const std::string& tables, const std::vector<std::string>& parts, const std::string& detect = "") {
    try {
      Read(tables, detect);
      ADD_FAILURE() << "no error for " << tables << detect;
    } catch (const InputError& e) {
      for (const std::string& p : parts) EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what() << "\nmissing: " << p;
    }
  }
  hopper::test::ScratchDir dir_{"video_population_config"};
};

const char* kTwo =
    "[[population]]\nname = \"large\"\ndiameter_px = 12\n"
    "[[population]]\nname = \"small\"\ndiameter_px = 8\nlook = \"glass\"\ncentre_fraction = 0.5\n";

TEST_F(PopulationConfig, TwoPopulationsRead) {
  const TrackOptions o = Read(kTwo);
  ASSERT_EQ(o.locate.populations.size(), 2u);
  EXPECT_EQ(o.locate.populations[0].name, "large");
  EXPECT_EQ(o.locate.populations[0].look, BeadLook::kOpaque);
  EXPECT_EQ(o.locate.populations[1].look, BeadLook::kGlass);
  EXPECT_DOUBLE_EQ(o.locate.populations[1].centre_fraction, 0.5);
  EXPECT_DOUBLE_EQ(o.locate.populations[1].ring_transmission, Population().ring_transmission);
  EXPECT_DOUBLE_EQ(o.locate.diameter_px, 12.0);  // the largest: the envelope's block
  EXPECT_NEAR(o.locate.populations[1].diameter_m, 8 * 0.1667e-3, 1e-9);  // from the scale
  EXPECT_NEAR(o.bead_diameter_m, 12 * 0.1667e-3, 1e-9);
}

TEST_F(PopulationConfig, ErrorsNameFileLineAndKey) {
  ExpectError(kTwo, {"t.toml:7", "detect.diameter_px", "[[population]]"}, "diameter_px = 12\n");
  ExpectError("[[population]]\nname = \"a\"\ndiameter_px = 12\n[[population]]\nname = \"a\"\ndiameter_px = 8\n",
              {"t.toml:11", "two populations are named \"a\""});
  ExpectError("[[population]]\nname = \"a\"\ndiameter_px = 12\nlook = \"lens\"\n", {"t.toml:10", "population[0].look", "glass"});
  ExpectError("[[population]]\nname = \"a\"\ndiameter_px = 12\ncentre_fraction = 0.4\n",
              {"t.toml:10", "population[0].centre_fraction", "look = \"glass\""});
  ExpectError("[[population]]\nname = \"a\"\ndiameter_px = 2\n", {"t.toml:9", "population[0].diameter_px", "3 <= diameter_px"});
  ExpectError("[[population]]\nname = \"a\"\ndiameter_px = 12\ndiameter_mm = 4\n",
              {"t.toml:10", "population \"a\"", "diameter_mm = 4", "within 25 %"});
  ExpectError("[[population]]\nname = \"a\"\ndiameter_px = 12\nwidth = 3\n", {"t.toml:10", "population[0].width"});
  ExpectError("", {"t.toml:7", "detect.diameter_px = [ 12, 8 ] is a list", "[[population]]"}, "diameter_px = [12, 8]\n");
}

}  // namespace
}  // namespace hopper::video
