// Velocities from tracks, outlet crossings with their blocking uncertainty, and the feed of
// tracked grains into cg/ (see exp/video/analyse.hpp).
#include "exp/video/analyse.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/block_error.hpp"
#include "core/error.hpp"
#include "core/units.hpp"
#include "track_fields.hpp"

namespace hopper::video {

bool PixelScale::Validate(std::string* why) const {
  if (!(m_per_px > 0.0 && m_per_px < 1.0)) {
    *why = fmt::format("pixel scale {} mm/px violates 0 < mm_per_px < 1000", m_per_px * 1e3);
    return false;
  }
  if (!(fps > 0.0 && fps < 1e7)) {
    *why = fmt::format("frame rate {} frames/s violates 0 < fps < 1e7", fps);
    return false;
  }
  return true;
}

VelocityStage::VelocityStage(const PixelScale& scale, int memory_frames)
    : scale_(scale), window_(static_cast<std::size_t>(std::max(0, memory_frames)) + 2) {}

std::vector<TrackRows> VelocityStage::Push(const Detections& linked) {
  HOPPER_CHECK(frames_.empty() || linked.frame > frames_.back().frame) << "frames out of order";
  frames_.push_back(linked);
  std::unordered_map<std::int64_t, int> idx;
  idx.reserve(linked.size() * 2);
  for (std::size_t i = 0; i < linked.size(); ++i) idx[linked.track_id[i]] = static_cast<int>(i);
  index_.push_back(std::move(idx));
  std::vector<TrackRows> out;
  // Frame k is complete when window_ frames after it are known (the next point of a track is at
  // most memory + 1 frames away); window_ released frames are kept as history.
  while (pending_ + window_ < frames_.size()) out.push_back(Complete(pending_++));
  while (pending_ > window_) {
    frames_.pop_front();
    index_.pop_front();
    --pending_;
  }
  return out;
}

std::vector<TrackRows> VelocityStage::Flush() {
  std::vector<TrackRows> out;
  while (pending_ < frames_.size()) out.push_back(Complete(pending_++));
  frames_.clear();
  index_.clear();
  pending_ = 0;
  return out;
}

TrackRows VelocityStage::Complete(std::size_t k) const {
  const Detections& f = frames_[k];
  TrackRows rows;
  rows.frame = f.frame;
  rows.time_s = f.frame / scale_.fps;
  const std::size_t n = f.size();
  rows.track_id = f.track_id;
  rows.x_px = f.x_px;
  rows.y_px = f.y_px;
  rows.confidence = f.confidence;
  rows.misfit = f.misfit;
  rows.partial = f.partial;
  rows.population = f.population;
  rows.rejected_misfit = f.rejected_misfit;
  // Detections built by hand (tests, other stages) may leave these columns empty.
  rows.misfit.resize(n, std::numeric_limits<double>::quiet_NaN());
  rows.partial.resize(n, 0);
  rows.population.resize(n, 0);
  rows.x_m.resize(n);
  rows.y_m.resize(n);
  rows.vx_m_s.assign(n, std::numeric_limits<double>::quiet_NaN());
  rows.vy_m_s.assign(n, std::numeric_limits<double>::quiet_NaN());
  const std::size_t lo = k >= window_ ? k - window_ : 0;
  const std::size_t hi = std::min(frames_.size() - 1, k + window_);
  for (std::size_t i = 0; i < n; ++i) {
    rows.x_m[i] = scale_.XToM(f.x_px[i]);
    rows.y_m[i] = scale_.YToM(f.y_px[i]);
    const std::int64_t id = f.track_id[i];
    int before = -1, after = -1;
    std::size_t kb = 0, ka = 0;
    for (std::size_t j = k; j-- > lo;) {
      auto it = index_[j].find(id);
      if (it != index_[j].end()) {
        before = it->second;
        kb = j;
        break;
      }
    }
    for (std::size_t j = k + 1; j <= hi; ++j) {
      auto it = index_[j].find(id);
      if (it != index_[j].end()) {
        after = it->second;
        ka = j;
        break;
      }
    }
    double x0 = f.x_px[i], y0 = f.y_px[i], x1 = x0, y1 = y0;
    std::int64_t f0 = f.frame, f1 = f.frame;
    if (before >= 0) {
      x0 = frames_[kb].x_px[before];
      y0 = frames_[kb].y_px[before];
      f0 = frames_[kb].frame;
    }
    if (after >= 0) {
      x1 = frames_[ka].x_px[after];
      y1 = frames_[ka].y_px[after];
      f1 = frames_[ka].frame;
    }
    if (f1 > f0) {
      const double dt_s = (f1 - f0) / scale_.fps;
      rows.vx_m_s[i] = (x1 - x0) * scale_.m_per_px / dt_s;
      rows.vy_m_s[i] = -(y1 - y0) * scale_.m_per_px / dt_s;  // y up in metres
    }
  }
  return rows;
}

OutletCounter::OutletCounter(const OutletLine& line, double fps, int memory_frames)
    : line_(line), crossing_{line.y_px, line.x0_px, line.x1_px, /*downstream_below=*/false}, fps_(fps), memory_(memory_frames) {}

void OutletCounter::Push(const Detections& linked) {
  if (counts_.empty()) first_frame_ = linked.frame;
  last_frame_ = linked.frame;
  std::int64_t count = 0;
  for (std::size_t i = 0; i < linked.size(); ++i) {
    const double x = linked.x_px[i], y = linked.y_px[i];
    auto it = last_.find(linked.track_id[i]);
    if (it != last_.end()) {
      const Last& p = it->second;
      count += crossing_.Crossing(p.x, p.y, x, y);  // net: down +1, back up -1 (core/crossing_line.hpp)
      it->second = {x, y, linked.frame};
    } else {
      last_.emplace(linked.track_id[i], Last{x, y, linked.frame});
    }
  }
  // Forget tracks that can no longer continue (bounded memory).
  for (auto it = last_.begin(); it != last_.end();)
    it = (linked.frame - it->second.frame > memory_ + 1) ? last_.erase(it) : std::next(it);
  counts_.push_back(count);
}

FlowRateResult OutletCounter::Result() const {
  FlowRateResult r;
  r.counts_per_frame = counts_;
  r.frames = static_cast<std::int64_t>(counts_.size());
  // The first frame cannot record crossings (no earlier point).
  const std::int64_t usable = std::max<std::int64_t>(0, r.frames - 1);
  r.duration_s = usable / fps_;
  for (std::int64_t c : counts_) r.crossings += c;
  if (usable == 0) return r;  // too_short
  r.window_start_s = first_frame_ / fps_;
  r.window_end_s = last_frame_ / fps_;
  r.status = r.crossings > 0 ? ResultStatus::kSteady : ResultStatus::kNoFlow;
  r.q_grains_s = r.crossings / r.duration_s;
  std::vector<double> rate(counts_.begin() + 1, counts_.end());
  for (double& x : rate) x *= fps_;
  const double poisson = std::sqrt(static_cast<double>(std::max<std::int64_t>(r.crossings, 1))) / r.duration_s;
  r.q_se_grains_s = poisson;
  r.q_se_method = "poisson";
  r.q_se_dof = std::numeric_limits<double>::quiet_NaN();
  if (rate.size() >= kBlockingMinValues) {
    const BlockingResult b = BlockingStandardError(rate);
    r.block_frames = static_cast<int>(b.block_length());
    const double se = b.StandardErrorOfAll(rate.size());
    if (se > poisson) r.q_se_grains_s = se, r.q_se_method = "blocking", r.q_se_dof = b.Dof();
  }
  return r;
}

FlowRate FlowRateResult::Block() const {
  return MakeFlowRate(status, q_grains_s, q_se_grains_s, q_se_dof, q_se_method, window_start_s, window_end_s,
                      std::numeric_limits<double>::quiet_NaN());
}

namespace detail {

void AddTrackedBeadsToFields(const TrackRows& rows, const std::function<bool(std::size_t)>& keep,
                             const std::function<double(std::size_t)>& radius_m, cg::TimeAveragedFields* fields) {
  std::vector<double> x, y, vx, vy, radius;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (!keep(i) || !std::isfinite(rows.vx_m_s[i]) || !std::isfinite(rows.vy_m_s[i])) continue;
    x.push_back(rows.x_m[i]);
    y.push_back(rows.y_m[i]);
    vx.push_back(rows.vx_m_s[i]);
    vy.push_back(rows.vy_m_s[i]);
    radius.push_back(radius_m(i));
  }
  const std::vector<double> mass(x.size(), 1.0);
  cg::Particles p;
  p.x_m = x.data();
  p.y_m = y.data();
  p.vx_m_s = vx.data();
  p.vy_m_s = vy.data();
  p.radius_m = radius.data();
  p.mass_kg = mass.data();
  p.n = x.size();
  fields->Add(p, nullptr);
}

}  // namespace detail

void AddToFields(const TrackRows& rows, double diameter_m, cg::TimeAveragedFields* fields) {
  detail::AddTrackedBeadsToFields(
      rows, [](std::size_t) { return true; }, [&](std::size_t) { return 0.5 * diameter_m; }, fields);
}

}  // namespace hopper::video
