// Linking: the reference (brute force) and fast (grid) candidate searches under one typed
// suite; the assignment against exhaustive enumeration; constant-velocity "steppers" with known
// identities and gaps; dense chain flow at the speeds of the source experiment (identity
// switches <= 0.1 % of the links) from exact and from noisy positions.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <numeric>
#include <functional>
#include <random>
#include <set>

#include <fmt/format.h>

#include "core/error.hpp"
#include "exp/video/link.hpp"
#include "exp/video/locate.hpp"
#include "exp/video/synthetic.hpp"
#include "test_util.hpp"
#include "video_test_util.hpp"

namespace hopper::video {
namespace {

// Allowed identity switches as a fraction of all links (requirement of the issue).
constexpr double kMaxSwitchFraction = 1e-3;

struct Brute {
  static constexpr CandidateSearch kSearch = CandidateSearch::kBruteForce;
};
struct Grid {
  static constexpr CandidateSearch kSearch = CandidateSearch::kGrid;
};

template <typename T>
class LinkerTest : public ::testing::Test {
 protected:
  LinkOptions Options() const {
    LinkOptions o;
    o.search = T::kSearch;
    return o;
  }
};
using Searches = ::testing::Types<Brute, Grid>;
TYPED_TEST_SUITE(LinkerTest, Searches);

TYPED_TEST(LinkerTest, FindWithinMatchesTheDefinition) {
  std::mt19937_64 rng(hopper::test::Seed());
  std::uniform_real_distribution<double> u(-50.0, 250.0);
  std::vector<double> qx(300), qy(300), px(500), py(500);
  for (auto* v : {&qx, &qy, &px, &py})
    for (double& x : *v) x = u(rng);
  const double radius = 13.0;
  const auto got = FindWithin(qx, qy, px, py, radius, TypeParam::kSearch);
  for (std::size_t i = 0; i < qx.size(); ++i) {
    std::vector<int> expected;
    for (std::size_t j = 0; j < px.size(); ++j)
      if (std::hypot(px[j] - qx[i], py[j] - qy[i]) <= radius) expected.push_back(static_cast<int>(j));
    ASSERT_EQ(got[i], expected) << "query " << i;
  }
}

TYPED_TEST(LinkerTest, SteppersKeepTheirIdentitiesAcrossGaps) {
  // Ten beads on a line moving at different constant velocities (first displacement within
  // the search radius: no velocity is known yet); bead 3 is missing in frames
  // 5 and 6 (bridged with memory 2), bead 7 in frames 4-7 (longer than memory: a new track).
  LinkOptions o = this->Options();
  o.search_radius_px = 4.0;
  o.memory_frames = 2;
  Linker linker(o);
  std::map<int, std::set<std::int64_t>> ids;  // true bead -> track ids seen
  for (int f = 0; f < 20; ++f) {
    Detections d;
    d.frame = f;
    std::vector<int> truth;
    for (int b = 0; b < 10; ++b) {
      if (b == 3 && (f == 5 || f == 6)) continue;
      if (b == 7 && f >= 4 && f <= 7) continue;
      d.Add(20.0 + 30.0 * b + 0.3 * b * f, 50.0 + (b % 3) * 1.0 * f, 1.0, 1.0);
      truth.push_back(b);
    }
    const Detections linked = linker.Push(d);
    for (std::size_t i = 0; i < linked.size(); ++i) ids[truth[i]].insert(linked.track_id[i]);
  }
  for (int b = 0; b < 10; ++b) EXPECT_EQ(ids[b].size(), b == 7 ? 2u : 1u) << "bead " << b;
  EXPECT_EQ(linker.stats().gap_links, 1);
  EXPECT_EQ(linker.stats().tracks_started, 11);
}

TYPED_TEST(LinkerTest, CompetingCandidatesAreAssignedGlobally) {
  // Two tracks, two detections: the greedy nearest choice for track 0 would steal track 1's
  // detection; the global assignment does not.
  LinkOptions o = this->Options();
  o.search_radius_px = 5.0;
  o.neighbour_velocity_radius_px = 0.0;
  Linker linker(o);
  Detections a;
  a.frame = 0;
  a.Add(0.0, 0.0, 1, 1);
  a.Add(3.0, 0.0, 1, 1);
  const Detections la = linker.Push(a);
  Detections b;
  b.frame = 1;
  b.Add(1.6, 0.0, 1, 1);   // nearest to both; best for track 0 overall? no: see costs
  b.Add(-1.0, 0.0, 1, 1);  // only reachable by track 0
  const Detections lb = linker.Push(b);
  // Costs: t0->d0 2.56, t0->d1 1.0, t1->d0 1.96, t1->d1 16. Optimum: t0->d1, t1->d0 (2.96).
  EXPECT_EQ(lb.track_id[1], la.track_id[0]);
  EXPECT_EQ(lb.track_id[0], la.track_id[1]);
}

TYPED_TEST(LinkerTest, DenseChainFlowAtSourceSpeedsHasAlmostNoIdentitySwitches) {
  // 2 mm beads at 12 px (0.1667 mm/px); outlet speed 0.5 m/s at 1000 frames/s (3 px/frame) and
  // 0.3 m/s at 500 frames/s (3.6 px/frame); positions with 0.05 px localisation noise.
  struct Case {
    double v_m_s, fps;
  };
  for (const Case c : {Case{0.5, 1000.0}, Case{0.3, 500.0}}) {
    KinematicOptions k;
    k.width_px = 240;
    k.height_px = 200;
    const double px_per_frame = c.v_m_s * 1e3 / (2.0 / 12.0) / c.fps;
    k.v_outlet_px_frame = px_per_frame;
    k.v_far_px_frame = 0.1 * px_per_frame;
    KinematicFlow flow(k, hopper::test::Seed());
    std::mt19937_64 rng(hopper::test::Seed() + 1);
    std::normal_distribution<double> noise(0.0, 0.05);
    LinkOptions o = this->Options();
    o.search_radius_px = 6.0;
    o.bounds_px = cv::Rect2d(0, 0, k.width_px - 1, k.height_px - 1);
    Linker linker(o);
    std::map<std::int64_t, std::int64_t> last_truth;  // track id -> true id at its last point
    std::int64_t links = 0, switches = 0;
    for (int f = 0; f < 60; ++f) {
      const TruthFrame t = flow.At(f);
      Detections d;
      d.frame = f;
      std::vector<std::int64_t> truth_id;
      for (std::size_t i = 0; i < t.size(); ++i) {
        if (t.x_px[i] < 6 || t.y_px[i] < 6 || t.x_px[i] > k.width_px - 7 || t.y_px[i] > k.height_px - 7) continue;
        d.Add(t.x_px[i] + noise(rng), t.y_px[i] + noise(rng), 1, 1);
        truth_id.push_back(t.id[i]);
      }
      const Detections l = linker.Push(d);
      for (std::size_t i = 0; i < l.size(); ++i) {
        auto it = last_truth.find(l.track_id[i]);
        if (it != last_truth.end()) {
          ++links;
          if (it->second != truth_id[i]) ++switches;
        }
        last_truth[l.track_id[i]] = truth_id[i];
      }
    }
    EXPECT_GT(links, 10000);
    EXPECT_LE(static_cast<double>(switches), kMaxSwitchFraction * links) << c.v_m_s << " m/s at " << c.fps << " frames/s";
    ::testing::Test::RecordProperty(fmt::format("switches_{}m_s_{}fps", c.v_m_s, c.fps), fmt::format("{} of {}", switches, links));
  }
}

TEST(Assignment, MatchesExhaustiveSearchOnSmallProblems) {
  std::mt19937_64 rng(hopper::test::Seed());
  std::uniform_real_distribution<double> u(0.0, 10.0);
  std::bernoulli_distribution gated(0.6);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 1 + trial % 4, m = 1 + (trial / 4) % 4;
    const double none = 6.0;
    std::vector<double> cost(n * m);
    for (double& c : cost) c = gated(rng) ? u(rng) : 1e18;
    const std::vector<int> got = SolveAssignment(cost, n, m, none);
    auto total = [&](const std::vector<int>& a) {
      double t = 0.0;
      std::vector<char> used(m, 0);
      for (int i = 0; i < n; ++i) {
        if (a[i] < 0) {
          t += none;
        } else {
          if (used[a[i]] || cost[i * m + a[i]] >= 1e18) return 1e30;
          used[a[i]] = 1;
          t += cost[i * m + a[i]];
        }
      }
      for (int j = 0; j < m; ++j)
        if (!used[j]) t += none;
      return t;
    };
    // Exhaustive: every row picks a column or -1.
    double best = 1e30;
    std::vector<int> a(n, -1);
    std::function<void(int)> rec = [&](int i) {
      if (i == n) {
        best = std::min(best, total(a));
        return;
      }
      for (int j = -1; j < m; ++j) {
        a[i] = j;
        rec(i + 1);
      }
    };
    rec(0);
    EXPECT_NEAR(total(got), best, 1e-9) << "trial " << trial;
  }
}

TEST(Linker, RejectsBadOptions) {
  LinkOptions o;
  o.search_radius_px = -1.0;
  EXPECT_THROW(Linker{o}, InputError);
  o.search_radius_px = 3.0;
  o.memory_frames = -2;
  std::string why;
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("memory_frames = -2"), std::string::npos);
}

TEST(Linker, BatchEqualsStreaming) {
  std::vector<Detections> frames(5);
  for (int f = 0; f < 5; ++f) {
    frames[f].frame = f;
    for (int b = 0; b < 4; ++b) frames[f].Add(10.0 * b + 0.3 * f, 5.0 + f, 1, 1);
  }
  LinkStats stats;
  const auto batch = LinkBatch(frames, LinkOptions{}, &stats);
  Linker linker{LinkOptions{}};
  for (int f = 0; f < 5; ++f) EXPECT_EQ(linker.Push(frames[f]).track_id, batch[f].track_id);
  EXPECT_EQ(stats.links, 16);
}

}  // namespace
}  // namespace hopper::video
