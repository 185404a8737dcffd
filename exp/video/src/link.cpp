// Linking with velocity-aware prediction, gating and a global one-to-one assignment
// (see exp/video/link.hpp). The Hungarian algorithm follows Kuhn (1955) / Munkres (1957) in the
// O(n^3) potentials form (Jonker-Volgenant style shortest augmenting paths).
#include "exp/video/link.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "core/error.hpp"
#include "core/log.hpp"

namespace hopper::video {

bool LinkOptions::Validate(std::string* why) const {
  if (!(search_radius_px > 0.0 && search_radius_px < 1e4)) {
    *why = fmt::format("link.search_radius_px = {} violates 0 < search_radius_px < 1e4", search_radius_px);
    return false;
  }
  if (memory_frames < 0 || memory_frames > 1000) {
    *why = fmt::format("link.memory_frames = {} violates 0 <= memory_frames <= 1000", memory_frames);
    return false;
  }
  if (!(neighbour_velocity_radius_px >= 0.0)) {
    *why = fmt::format("link.neighbour_velocity_radius_px = {} violates >= 0", neighbour_velocity_radius_px);
    return false;
  }
  if (!std::isfinite(prior_vx_px_frame) || !std::isfinite(prior_vy_px_frame)) {
    *why = "link.prior_velocity_px_frame must be finite";
    return false;
  }
  return true;
}

std::vector<std::vector<int>> FindWithin(const std::vector<double>& qx, const std::vector<double>& qy,
                                         const std::vector<double>& px, const std::vector<double>& py, double radius,
                                         CandidateSearch search) {
  const double r2 = radius * radius;
  std::vector<std::vector<int>> out(qx.size());
  if (search == CandidateSearch::kBruteForce || px.empty()) {
    for (std::size_t i = 0; i < qx.size(); ++i)
      for (std::size_t j = 0; j < px.size(); ++j) {
        const double dx = px[j] - qx[i], dy = py[j] - qy[i];
        if (dx * dx + dy * dy <= r2) out[i].push_back(static_cast<int>(j));
      }
    return out;
  }
  // Uniform grid of cell size `radius` over the bounding box of the points.
  const double x0 = *std::min_element(px.begin(), px.end()), y0 = *std::min_element(py.begin(), py.end());
  const double x1 = *std::max_element(px.begin(), px.end()), y1 = *std::max_element(py.begin(), py.end());
  const int nx = std::max(1, static_cast<int>((x1 - x0) / radius) + 1), ny = std::max(1, static_cast<int>((y1 - y0) / radius) + 1);
  std::vector<int> head(static_cast<std::size_t>(nx) * ny + 1, 0), order(px.size());
  auto cell_of = [&](double x, double y, int* cx, int* cy) {
    *cx = static_cast<int>(std::floor((x - x0) / radius));
    *cy = static_cast<int>(std::floor((y - y0) / radius));
  };
  // Counting sort of the points by cell (CSR layout, so points stay in increasing index order).
  std::vector<int> cell(px.size());
  for (std::size_t j = 0; j < px.size(); ++j) {
    int cx, cy;
    cell_of(px[j], py[j], &cx, &cy);
    cx = std::clamp(cx, 0, nx - 1);
    cy = std::clamp(cy, 0, ny - 1);
    cell[j] = cy * nx + cx;
    ++head[cell[j] + 1];
  }
  std::partial_sum(head.begin(), head.end(), head.begin());
  std::vector<int> fill(head.begin(), head.end() - 1);
  for (std::size_t j = 0; j < px.size(); ++j) order[fill[cell[j]]++] = static_cast<int>(j);
  for (std::size_t i = 0; i < qx.size(); ++i) {
    int cx, cy;
    cell_of(qx[i], qy[i], &cx, &cy);
    for (int yy = std::max(0, cy - 1); yy <= std::min(ny - 1, cy + 1); ++yy)
      for (int xx = std::max(0, cx - 1); xx <= std::min(nx - 1, cx + 1); ++xx) {
        const int c = yy * nx + xx;
        for (int k = head[c]; k < head[c + 1]; ++k) {
          const int j = order[k];
          const double dx = px[j] - qx[i], dy = py[j] - qy[i];
          if (dx * dx + dy * dy <= r2) out[i].push_back(j);
        }
      }
    std::sort(out[i].begin(), out[i].end());
  }
  return out;
}

std::vector<int> SolveAssignment(const std::vector<double>& cost, int n, int m, double unassigned_cost) {
  // Square problem of size N = n + m: rows 0..n-1 real, n..n+m-1 dummies (a column left
  // unassigned); columns 0..m-1 real, m..m+n-1 dummies (a row left unassigned).
  const int size = n + m;
  const double kForbidden = 1e18;
  auto c = [&](int i, int j) -> double {
    if (i < n && j < m) return cost[static_cast<std::size_t>(i) * m + j];
    if (i < n) return (j - m == i) ? unassigned_cost : kForbidden;
    if (j < m) return (i - n == j) ? unassigned_cost : kForbidden;
    return 0.0;
  };
  // Potentials u, v; p[j] = row matched to column j (1-based, 0 = none).
  std::vector<double> u(size + 1, 0.0), v(size + 1, 0.0);
  std::vector<int> p(size + 1, 0), way(size + 1, 0);
  for (int i = 1; i <= size; ++i) {
    p[0] = i;
    int j0 = 0;
    std::vector<double> minv(size + 1, std::numeric_limits<double>::infinity());
    std::vector<char> used(size + 1, 0);
    do {
      used[j0] = 1;
      const int i0 = p[j0];
      double delta = std::numeric_limits<double>::infinity();
      int j1 = 0;
      for (int j = 1; j <= size; ++j) {
        if (used[j]) continue;
        const double cur = c(i0 - 1, j - 1) - u[i0] - v[j];
        if (cur < minv[j]) {
          minv[j] = cur;
          way[j] = j0;
        }
        if (minv[j] < delta) {
          delta = minv[j];
          j1 = j;
        }
      }
      for (int j = 0; j <= size; ++j) {
        if (used[j]) {
          u[p[j]] += delta;
          v[j] -= delta;
        } else {
          minv[j] -= delta;
        }
      }
      j0 = j1;
    } while (p[j0] != 0);
    do {
      const int j1 = way[j0];
      p[j0] = p[j1];
      j0 = j1;
    } while (j0 != 0);
  }
  std::vector<int> row_to_col(n, -1);
  for (int j = 1; j <= m; ++j)
    if (p[j] >= 1 && p[j] <= n && c(p[j] - 1, j - 1) < kForbidden) row_to_col[p[j] - 1] = j - 1;
  return row_to_col;
}

Linker::Linker(const LinkOptions& options) : options_(options) {
  std::string why;
  if (!options_.Validate(&why)) throw InputError(why);
}

namespace {

// Connected components of the bipartite gating graph (union-find over the nt tracks and nd
// detections): per component its tracks (those with a candidate) and its detections.
struct GatingComponents {
  std::vector<std::vector<int>> tracks, detections;
};

GatingComponents FindGatingComponents(const std::vector<std::vector<int>>& candidates, std::size_t nd) {
  const std::size_t nt = candidates.size();
  std::vector<int> parent(nt + nd);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  };
  for (std::size_t i = 0; i < nt; ++i)
    for (int j : candidates[i]) {
      const int a = find(static_cast<int>(i)), b = find(static_cast<int>(nt) + j);
      if (a != b) parent[a] = b;
    }
  GatingComponents out;
  out.tracks.resize(nt + nd);
  out.detections.resize(nt + nd);
  for (std::size_t i = 0; i < nt; ++i)
    if (!candidates[i].empty()) out.tracks[find(static_cast<int>(i))].push_back(static_cast<int>(i));
  for (std::size_t j = 0; j < nd; ++j) out.detections[find(static_cast<int>(nt + j))].push_back(static_cast<int>(j));
  return out;
}

// The greedy fallback for components too large for the exact assignment: the shortest gated
// pairs first. `cost` is the n x m matrix of the component (1e18: not gated).
void AssignGreedily(const std::vector<double>& cost, const std::vector<int>& ts, const std::vector<int>& ds, std::vector<int>* track_to_det) {
  const int n = static_cast<int>(ts.size()), m = static_cast<int>(ds.size());
  std::vector<std::pair<double, std::pair<int, int>>> pairs;
  for (int a = 0; a < n; ++a)
    for (int b = 0; b < m; ++b)
      if (cost[static_cast<std::size_t>(a) * m + b] < 1e18) pairs.push_back({cost[static_cast<std::size_t>(a) * m + b], {a, b}});
  std::sort(pairs.begin(), pairs.end());
  std::vector<char> ut(n, 0), ud(m, 0);
  for (const auto& [cst, ab] : pairs)
    if (!ut[ab.first] && !ud[ab.second]) {
      ut[ab.first] = ud[ab.second] = 1;
      (*track_to_det)[ts[ab.first]] = ds[ab.second];
    }
}

// The global one-to-one assignment of predicted tracks (px, py) to the detections of `frame`:
// per connected component of the gating graph, the minimum sum of squared distances with "no
// link" at radius^2 (Hungarian, or greedy beyond Linker::kMaxExact nodes, counted in
// *large_components). Returns for each track its detection or -1.
std::vector<int> AssignTracksToDetections(const std::vector<double>& px, const std::vector<double>& py, const Detections& frame,
                                          const std::vector<std::vector<int>>& candidates, double search_radius_px,
                                          std::int64_t* large_components) {
  const std::size_t nt = px.size(), nd = frame.size();
  const GatingComponents components = FindGatingComponents(candidates, nd);
  const double r2 = search_radius_px * search_radius_px;
  std::vector<int> track_to_det(nt, -1);
  for (std::size_t c = 0; c < nt + nd; ++c) {
    const auto& ts = components.tracks[c];
    const auto& ds = components.detections[c];
    if (ts.empty() || ds.empty()) continue;
    if (ts.size() == 1 && ds.size() == 1) {
      track_to_det[ts[0]] = ds[0];
      continue;
    }
    const int n = static_cast<int>(ts.size()), m = static_cast<int>(ds.size());
    std::vector<double> cost(static_cast<std::size_t>(n) * m, 1e18);
    std::vector<int> local(nd, -1);
    for (int b = 0; b < m; ++b) local[ds[b]] = b;
    for (int a = 0; a < n; ++a)
      for (int j : candidates[ts[a]]) {
        const double dx = frame.x_px[j] - px[ts[a]], dy = frame.y_px[j] - py[ts[a]];
        cost[static_cast<std::size_t>(a) * m + local[j]] = dx * dx + dy * dy;
      }
    if (n + m <= Linker::kMaxExact) {
      const std::vector<int> match = SolveAssignment(cost, n, m, r2);
      for (int a = 0; a < n; ++a)
        if (match[a] >= 0) track_to_det[ts[a]] = ds[match[a]];
    } else {
      ++*large_components;
      AssignGreedily(cost, ts, ds, &track_to_det);
    }
  }
  return track_to_det;
}

}  // namespace

void Linker::PredictPositions(std::int64_t frame, std::vector<double>* px, std::vector<double>* py) const {
  const std::size_t nt = tracks_.size();
  px->assign(nt, 0.0);
  py->assign(nt, 0.0);
  std::vector<double> vx_known, vy_known, x_known, y_known;
  for (const Track& t : tracks_)
    if (t.has_velocity) {
      x_known.push_back(t.x);
      y_known.push_back(t.y);
      vx_known.push_back(t.vx);
      vy_known.push_back(t.vy);
    }
  std::vector<double> qx, qy;
  std::vector<std::size_t> which;
  for (std::size_t i = 0; i < nt; ++i)
    if (!tracks_[i].has_velocity && options_.neighbour_velocity_radius_px > 0) {
      qx.push_back(tracks_[i].x);
      qy.push_back(tracks_[i].y);
      which.push_back(i);
    }
  std::vector<double> vx(nt), vy(nt);
  for (std::size_t i = 0; i < nt; ++i) {
    vx[i] = tracks_[i].has_velocity ? tracks_[i].vx : options_.prior_vx_px_frame;
    vy[i] = tracks_[i].has_velocity ? tracks_[i].vy : options_.prior_vy_px_frame;
  }
  if (!qx.empty() && !x_known.empty()) {
    const auto near = FindWithin(qx, qy, x_known, y_known, options_.neighbour_velocity_radius_px, options_.search);
    for (std::size_t k = 0; k < which.size(); ++k) {
      if (near[k].empty()) continue;
      double sx = 0.0, sy = 0.0;
      for (int j : near[k]) {
        sx += vx_known[j];
        sy += vy_known[j];
      }
      vx[which[k]] = sx / near[k].size();
      vy[which[k]] = sy / near[k].size();
    }
  }
  for (std::size_t i = 0; i < nt; ++i) {
    const double gap = static_cast<double>(frame - tracks_[i].last_frame);
    (*px)[i] = tracks_[i].x + vx[i] * gap;
    (*py)[i] = tracks_[i].y + vy[i] * gap;
  }
}

void Linker::UpdateTracks(const Detections& frame, const std::vector<double>& px, const std::vector<double>& py,
                          const std::vector<int>& track_to_det, Detections* out) {
  const std::size_t nt = tracks_.size(), nd = frame.size();
  std::vector<char> det_used(nd, 0);
  std::vector<Track> kept;
  kept.reserve(nt + nd);
  for (std::size_t i = 0; i < nt; ++i) {
    Track t = tracks_[i];
    const int j = track_to_det[i];
    if (j >= 0) {
      const double gap = static_cast<double>(frame.frame - t.last_frame);
      if (gap > 1) ++stats_.gap_links;
      t.vx = (frame.x_px[j] - t.x) / gap;
      t.vy = (frame.y_px[j] - t.y) / gap;
      t.has_velocity = true;
      t.x = frame.x_px[j];
      t.y = frame.y_px[j];
      t.last_frame = frame.frame;
      out->track_id[j] = t.id;
      det_used[j] = 1;
      ++stats_.links;
      kept.push_back(t);
      continue;
    }
    const bool left = options_.bounds_px.area() > 0 && !options_.bounds_px.contains(cv::Point2d(px[i], py[i]));
    if (left || frame.frame - t.last_frame > options_.memory_frames) {
      ended_.push_back(t.id);
      ++stats_.tracks_ended;
    } else {
      kept.push_back(t);
    }
  }
  for (std::size_t j = 0; j < nd; ++j) {
    if (det_used[j]) continue;
    Track t{next_id_++, frame.x_px[j], frame.y_px[j], 0.0, 0.0, frame.frame, false};
    out->track_id[j] = t.id;
    ++stats_.tracks_started;
    kept.push_back(t);
  }
  tracks_.swap(kept);
}

Detections Linker::Push(const Detections& frame) {
  HOPPER_CHECK(frame.frame > last_frame_) << "frames must be pushed in increasing order: " << frame.frame << " after " << last_frame_;
  last_frame_ = frame.frame;
  ended_.clear();
  ++stats_.frames;
  Detections out = frame;
  out.track_id.assign(frame.size(), -1);
  // 1. Predictions x_last + v (f - f_last); tracks without a velocity borrow their neighbours'.
  std::vector<double> px, py;
  PredictPositions(frame.frame, &px, &py);
  // 2. Gating at the search radius, 3. the one-to-one assignment per connected component.
  const auto candidates = FindWithin(px, py, frame.x_px, frame.y_px, options_.search_radius_px, options_.search);
  const std::vector<int> track_to_det =
      AssignTracksToDetections(px, py, frame, candidates, options_.search_radius_px, &stats_.large_components);
  // 4. Linked tracks move on, lost ones end (memory, or the prediction left the bounds), the
  // detections left over start tracks.
  UpdateTracks(frame, px, py, track_to_det, &out);
  return out;
}

std::vector<Detections> LinkBatch(const std::vector<Detections>& frames, const LinkOptions& options, LinkStats* stats) {
  Linker linker(options);
  std::vector<Detections> out;
  out.reserve(frames.size());
  for (const Detections& f : frames) out.push_back(linker.Push(f));
  if (stats) *stats = linker.stats();
  return out;
}

}  // namespace hopper::video
