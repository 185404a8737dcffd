// Analysis: velocities from tracks (the block error itself: tests/core/block_error_test.cpp), the outlet
// flow rate against the analytic rate of the kinematic flow, and the whole chain rendered
// frames -> locate -> link -> velocities -> cg fields against cg fields of the exact truth.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <vector>

#include "cg/coarse_graining.hpp"
#include "exp/video/analyse.hpp"
#include "exp/video/link.hpp"
#include "exp/video/locate.hpp"
#include "exp/video/synthetic.hpp"
#include "test_util.hpp"
#include "video_test_util.hpp"

namespace hopper::video {
namespace {

constexpr double kMPerPx = 2e-3 / 12.0;
constexpr double kFps = 1000.0;

TEST(VelocityStage, ConstantVelocityTracksWithAGapGiveExactVelocities) {
  PixelScale s{kMPerPx, 0.0, 99.0, kFps};
  VelocityStage stage(s, 2);
  std::vector<TrackRows> out;
  for (int f = 0; f < 12; ++f) {
    Detections d;
    d.frame = f;
    d.Add(10.0 + 0.5 * f, 20.0 + 2.0 * f, 1, 1, 0);
    if (f != 4 && f != 5) d.Add(50.0 - 1.0 * f, 30.0, 1, 1, 1);  // gap of two frames
    for (auto& r : stage.Push(d)) out.push_back(r);
  }
  for (auto& r : stage.Flush()) out.push_back(r);
  ASSERT_EQ(out.size(), 12u);
  for (int f = 0; f < 12; ++f) {
    const TrackRows& r = out[f];
    EXPECT_EQ(r.frame, f);
    for (std::size_t i = 0; i < r.size(); ++i) {
      const double vx = r.track_id[i] == 0 ? 0.5 : -1.0, vy = r.track_id[i] == 0 ? 2.0 : 0.0;
      EXPECT_NEAR(r.vx_m_s[i], vx * kMPerPx * kFps, 1e-12);
      EXPECT_NEAR(r.vy_m_s[i], -vy * kMPerPx * kFps, 1e-12);  // y up in metres
      EXPECT_NEAR(r.y_m[i], (99.0 - r.y_px[i]) * kMPerPx, 1e-15);
    }
  }
}

TEST(OutletCounter, CountsTheAnalyticFlowRateOfTheKinematicFlow) {
  KinematicOptions k;
  k.width_px = 300;
  k.height_px = 200;
  k.v_outlet_px_frame = 3.0;
  KinematicFlow flow(k, hopper::test::Seed());
  const OutletLine line{150.0, 60.0, 240.0};
  OutletCounter counter(line, kFps, 2);
  const int frames = 300;
  for (int f = 0; f < frames; ++f) {
    const TruthFrame t = flow.At(f);
    Detections d;
    d.frame = f;
    for (std::size_t i = 0; i < t.size(); ++i) d.Add(t.x_px[i], t.y_px[i], 1, 1, t.id[i]);
    counter.Push(d);
  }
  const FlowRateResult r = counter.Result();
  int columns = 0;
  for (int c = 0; c < flow.columns(); ++c) columns += flow.ColumnX(c) >= line.x0_px && flow.ColumnX(c) <= line.x1_px;
  const double q_true = flow.FlowRatePerFrame(line.x0_px, line.x1_px) * kFps;
  // Each column's count differs from v T / s by less than one bead.
  EXPECT_NEAR(r.q_grains_s, q_true, columns / r.duration_s);
  EXPECT_GT(r.q_se_grains_s, 0.0);
  EXPECT_LT(r.q_se_grains_s, 0.1 * q_true);
  EXPECT_EQ(r.frames, frames);
}

// The whole chain on rendered frames. Truth fields: cg of the exact positions and velocities of
// the same frames with the same kernel; compared where the field is resolved (cells at least
// one kernel width inside the frame with packing fraction > 0.5).
TEST(Pipeline, TrackedVelocityFieldWithinOnePercentAndFewIdentitySwitches) {
  KinematicOptions k;
  k.width_px = 240;
  k.height_px = 168;
  k.v_outlet_px_frame = 3.0;  // 0.5 m/s at 1000 frames/s
  k.v_far_px_frame = 1.0;
  KinematicFlow flow(k, hopper::test::Seed());
  RenderOptions r;
  std::mt19937_64 rng(hopper::test::Seed() + 9);
  LocateOptions lo;
  LinkOptions link;
  link.bounds_px = cv::Rect2d(0, 0, k.width_px - 1, k.height_px - 1);
  Linker linker(link);
  const PixelScale scale{kMPerPx, 0.0, k.height_px - 1.0, kFps};
  VelocityStage stage(scale, link.memory_frames);
  cg::Options co;
  co.kernel = cg::KernelType::kLucy;
  co.width_m = 4e-3;
  co.block_snapshots = 5;
  co.grid = {scale.XToM(-0.5), scale.YToM(k.height_px - 0.5), 2e-3, 2e-3, static_cast<int>(k.width_px * kMPerPx / 2e-3),
             static_cast<int>(k.height_px * kMPerPx / 2e-3)};
  cg::TimeAveragedFields tracked(co), truth_fields(co);
  std::map<std::int64_t, std::int64_t> last_truth;
  std::int64_t links = 0, switches = 0;
  const int frames = 40;
  auto add_truth = [&](std::int64_t f) {
    const TruthFrame t = flow.At(static_cast<double>(f));
    TrackRows rows;
    rows.frame = f;
    for (std::size_t i = 0; i < t.size(); ++i) {
      rows.track_id.push_back(t.id[i]);
      rows.x_m.push_back(scale.XToM(t.x_px[i]));
      rows.y_m.push_back(scale.YToM(t.y_px[i]));
      rows.vx_m_s.push_back(t.vx_px_frame[i] * kMPerPx * kFps);
      rows.vy_m_s.push_back(-t.vy_px_frame[i] * kMPerPx * kFps);
    }
    AddToFields(rows, 2e-3, &truth_fields);
  };
  for (int f = 0; f < frames; ++f) {
    const cv::Mat frame = Render(flow, f, r, rng);
    Detections d = Locate(frame, lo);
    d.frame = f;
    std::vector<int> truth_index;
    const TruthFrame t = flow.At(f);
    test::Match(t, d, frame.size(), 0.0, 4.0, &truth_index);
    const Detections l = linker.Push(d);
    for (std::size_t i = 0; i < l.size(); ++i) {
      if (truth_index[i] < 0) continue;
      const std::int64_t id = t.id[truth_index[i]];
      auto it = last_truth.find(l.track_id[i]);
      if (it != last_truth.end()) {
        ++links;
        switches += it->second != id;
      }
      last_truth[l.track_id[i]] = id;
    }
    for (const TrackRows& rows : stage.Push(l)) {
      AddToFields(rows, 2e-3, &tracked);
      add_truth(rows.frame);
    }
  }
  for (const TrackRows& rows : stage.Flush()) {
    AddToFields(rows, 2e-3, &tracked);
    add_truth(rows.frame);
  }
  EXPECT_GT(links, 8000);
  EXPECT_LE(static_cast<double>(switches), 1e-3 * links);

  const cg::Fields a = tracked.Result(), b = truth_fields.Result();
  int compared = 0;
  double worst = 0.0;
  for (int iy = 0; iy < co.grid.ny; ++iy)
    for (int ix = 0; ix < co.grid.nx; ++ix) {
      const double x = co.grid.XCentre_m(ix), y = co.grid.YCentre_m(iy);
      const double x_lo = scale.XToM(0.0) + co.width_m, x_hi = scale.XToM(k.width_px - 1.0) - co.width_m;
      const double y_lo = scale.YToM(k.height_px - 1.0) + co.width_m, y_hi = scale.YToM(0.0) - co.width_m;
      if (x < x_lo || x > x_hi || y < y_lo || y > y_hi) continue;
      const std::size_t c = b.Index(ix, iy);
      if (b.packing_fraction[c] < 0.5) continue;
      ++compared;
      worst = std::max(worst, std::abs(a.vy_m_s[c] - b.vy_m_s[c]) / std::abs(b.vy_m_s[c]));
    }
  RecordProperty("switches", std::to_string(switches) + " of " + std::to_string(links));
  RecordProperty("worst_vy_relative_error", std::to_string(worst));
  RecordProperty("cells_compared", std::to_string(compared));
  EXPECT_GT(compared, 50);
  EXPECT_LE(worst, 0.01) << "worst relative error of v_y over " << compared << " cells";
}

}  // namespace
}  // namespace hopper::video
