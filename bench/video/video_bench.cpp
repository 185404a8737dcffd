// Throughput of the video pipeline on rendered full-size frames (1280 x 800 px): bead detection
// (both looks; back-lit with 1 or 2 fit sweeps), linking, and locate + link + velocities as run
// by `hopper track` (decoding and HDF5 writing excluded; docs/video.md has the end-to-end
// figures). Items = frames, so "items_per_second" is frames/s. Bead diameter 18 px gives ~3000
// beads per frame; 12 px ~6800. BM_LocateAccuracy gives recall, precision and RMS error against
// the exact truth on the kinematic chain flow and on triangular packings that touch or overlap
// (DEM-like).
//
//   build-*/bench/video/bench_video --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>
#include <omp.h>
#include <opencv2/core/utility.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <random>
#include <vector>

#include "core/machine.hpp"
#include "exp/video/analyse.hpp"
#include "exp/video/link.hpp"
#include "exp/video/locate.hpp"
#include "exp/video/synthetic.hpp"
#include "exp/video/tracking.hpp"

namespace hopper::video {
namespace {

constexpr int kFrames = 16;

struct Clip {
  std::vector<cv::Mat> frames;
  double beads = 0.0;
};

const Clip& GetClip(Look look, double diameter_px) {
  static std::map<std::pair<int, int>, Clip> cache;
  Clip& c = cache[{static_cast<int>(look), static_cast<int>(diameter_px)}];
  if (!c.frames.empty()) return c;
  KinematicOptions k;
  k.width_px = 1280;
  k.height_px = 800;
  k.diameter_px = diameter_px;
  k.v_outlet_px_frame = 0.25 * diameter_px;
  k.v_far_px_frame = 0.02 * diameter_px;
  KinematicFlow flow(k, 1);
  RenderOptions r;
  r.look = look;
  if (look == Look::kFrontLit) r.background_level = 40.0;
  std::mt19937_64 rng(2);
  for (int f = 0; f < kFrames; ++f) {
    c.frames.push_back(Render(flow, f, r, rng));
    c.beads += static_cast<double>(flow.At(f).size()) / kFrames;
  }
  return c;
}

void BM_Locate(benchmark::State& state) {
  const Look look = state.range(0) == 0 ? Look::kBackLit : Look::kFrontLit;
  const double d = static_cast<double>(state.range(1));
  const Clip& clip = GetClip(look, d);
  LocateOptions o;
  o.look = look;
  o.diameter_px = d;
  o.fit_sweeps = static_cast<int>(state.range(2));
  LocateWorkspace ws;
  std::size_t found = 0;
  int f = 0;
  for (auto _ : state) {
    const Detections det = Locate(clip.frames[f++ % kFrames], o, &ws);
    found += det.size();
    benchmark::DoNotOptimize(det.x_px.data());
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["beads"] = static_cast<double>(found) / state.iterations();
}
BENCHMARK(BM_Locate)
    ->ArgNames({"look", "d", "sweeps"})
    ->Args({0, 18, 1})
    ->Args({0, 18, 2})
    ->Args({1, 18, 1})
    ->Args({0, 12, 1})
    ->Args({1, 12, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Locate + link + velocities as RunTracking runs them: batches of 2 x threads frames located in
// parallel (OpenMP), linked in order, the linking of batch k - 1 done by one thread while the
// others locate batch k (decoding and HDF5 writing excluded). Also reports the CPU time of the
// process per frame (all threads), which the load of a shared machine changes little.
void BM_Pipeline(benchmark::State& state) {
  const Look look = state.range(0) == 0 ? Look::kBackLit : Look::kFrontLit;
  const double d = static_cast<double>(state.range(1));
  const int threads = static_cast<int>(state.range(2));
  const Clip& clip = GetClip(look, d);
  LocateOptions o;
  o.look = look;
  o.diameter_px = d;
  const int batch = 2 * threads;
  std::vector<LocateWorkspace> workspaces(threads);
  const int opencv_threads = cv::getNumThreads();
  cv::setNumThreads(0);
  const double cpu0 = ProcessCpuSeconds();
  for (auto _ : state) {
    LinkOptions lo;
    lo.search_radius_px = 0.5 * d;
    lo.bounds_px = cv::Rect2d(0, 0, 1279, 799);
    Linker linker(lo);
    VelocityStage stage(PixelScale{1e-4, 0.0, 799.0, 1000.0}, lo.memory_frames);
    std::vector<Detections> located(kFrames);
    std::size_t rows = 0;
    auto link = [&](int from, int to) {
      for (int f = from; f < to; ++f)
        for (const TrackRows& r : stage.Push(linker.Push(located[f]))) rows += r.size();
    };
    for (int b0 = 0; b0 < kFrames + batch; b0 += batch) {
      const int b1 = std::min(kFrames, b0 + batch);  // empty after the last batch: link only
#pragma omp parallel num_threads(threads)
      {
#pragma omp single nowait
        link(std::max(0, b0 - batch), std::min(b0, kFrames));
#pragma omp for schedule(dynamic, 1)
        for (int f = b0; f < b1; ++f) {
          located[f] = Locate(clip.frames[f], o, &workspaces[omp_get_thread_num()]);
          located[f].frame = f;
        }
      }
    }
    for (const TrackRows& r : stage.Flush()) rows += r.size();
    benchmark::DoNotOptimize(rows);
  }
  const double cpu = ProcessCpuSeconds() - cpu0;
  cv::setNumThreads(opencv_threads);
  state.SetItemsProcessed(state.iterations() * kFrames);
  state.counters["beads"] = clip.beads;
  state.counters["cpu_ms_per_frame"] = 1e3 * cpu / static_cast<double>(state.iterations() * kFrames);
}
BENCHMARK(BM_Pipeline)
    ->Args({0, 18, 1})
    ->Args({0, 18, 2})
    ->Args({1, 18, 2})
    ->Args({0, 12, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Accuracy figures on the full-size frames (counters, not speed): recall, precision and RMS
// localisation error against the exact truth, over beads at least 2 d inside the frame ("_in")
// and over all beads at least d/2 inside ("_all"). Scene 0: kinematic chain flow; 1: triangular
// packing, touching (spacing d); 2: overlapping (spacing 0.98 d, as soft DEM grains).
void BM_LocateAccuracy(benchmark::State& state) {
  const Look look = state.range(0) == 0 ? Look::kBackLit : Look::kFrontLit;
  const double d = static_cast<double>(state.range(1));
  const int scene = static_cast<int>(state.range(2));
  KinematicOptions k;
  k.width_px = 1280;
  k.height_px = 800;
  k.diameter_px = d;
  KinematicFlow flow(k, 11);
  RenderOptions r;
  r.look = look;
  if (look == Look::kFrontLit) r.background_level = 40.0;
  std::mt19937_64 rng(12);
  LocateOptions o;
  o.look = look;
  o.diameter_px = d;
  o.fit_sweeps = static_cast<int>(state.range(3));
  const cv::Size size(1280, 800);
  double stats[2][4] = {};  // [area][truth, detected, matched, squared error]
  for (auto _ : state) {
    for (int f = 0; f < 4; ++f) {
      const TruthFrame t = scene == 0 ? flow.At(7.3 * f) : TriangularPacking(size, (scene == 1 ? 1.0 : 0.98) * d, 0.3, 20 + f);
      const cv::Mat frame = scene == 0 ? Render(flow, 7.3 * f, r, rng) : RenderPositions(t.x_px, t.y_px, d, size, r, rng);
      const Detections det = Locate(frame, o);
      const auto near = FindWithin(det.x_px, det.y_px, t.x_px, t.y_px, 0.4 * d, CandidateSearch::kGrid);
      for (int a = 0; a < 2; ++a) {
        const double m = a == 0 ? 2.0 * d : 0.5 * d;
        auto in = [&](double x, double y) { return x >= m && y >= m && x <= 1279 - m && y <= 799 - m; };
        for (std::size_t j = 0; j < t.size(); ++j) stats[a][0] += in(t.x_px[j], t.y_px[j]);
        for (std::size_t i = 0; i < det.size(); ++i) {
          if (!in(det.x_px[i], det.y_px[i])) continue;
          stats[a][1] += 1;
          double best = 1e9;
          for (int j : near[i]) best = std::min(best, std::hypot(det.x_px[i] - t.x_px[j], det.y_px[i] - t.y_px[j]));
          if (best < 1e9) {
            stats[a][2] += 1;
            stats[a][3] += best * best;
          }
        }
      }
    }
  }
  state.counters["recall_in"] = stats[0][2] / stats[0][0];
  state.counters["precision_in"] = stats[0][2] / stats[0][1];
  state.counters["rms_px_in"] = std::sqrt(stats[0][3] / stats[0][2]);
  state.counters["recall_all"] = stats[1][2] / stats[1][0];
  state.counters["precision_all"] = stats[1][2] / stats[1][1];
  state.counters["rms_px_all"] = std::sqrt(stats[1][3] / stats[1][2]);
  state.counters["beads"] = stats[1][0] / (4.0 * state.iterations());
}
BENCHMARK(BM_LocateAccuracy)
    ->ArgNames({"look", "d", "scene", "sweeps"})
    ->Args({0, 12, 0, 1})
    ->Args({1, 12, 0, 1})
    ->Args({0, 18, 0, 1})
    ->Args({1, 18, 0, 1})
    ->Args({0, 12, 1, 1})
    ->Args({0, 12, 2, 1})
    ->Args({0, 12, 2, 2})
    ->Args({1, 12, 1, 1})
    ->Args({1, 12, 2, 1})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

void BM_Link(benchmark::State& state) {
  const CandidateSearch search = state.range(0) == 0 ? CandidateSearch::kGrid : CandidateSearch::kBruteForce;
  KinematicOptions k;
  k.width_px = 1280;
  k.height_px = 800;
  k.diameter_px = 18.0;
  k.v_outlet_px_frame = 4.0;
  KinematicFlow flow(k, 1);
  std::vector<Detections> frames(kFrames);
  for (int f = 0; f < kFrames; ++f) {
    const TruthFrame t = flow.At(f);
    frames[f].frame = f;
    for (std::size_t i = 0; i < t.size(); ++i) frames[f].Add(t.x_px[i], t.y_px[i], 1, 1);
  }
  for (auto _ : state) {
    LinkOptions lo;
    lo.search = search;
    lo.search_radius_px = 9.0;
    Linker linker(lo);
    for (const Detections& d : frames) benchmark::DoNotOptimize(linker.Push(d).track_id.data());
  }
  state.SetItemsProcessed(state.iterations() * kFrames);
  state.counters["beads"] = static_cast<double>(frames[0].size());
}
BENCHMARK(BM_Link)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace hopper::video

BENCHMARK_MAIN();
