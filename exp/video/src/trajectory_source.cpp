// Streaming reader of H5MD DEM trajectories, the metres -> pixels mapping and the positions
// between stored frames used for motion blur (equations and layout in
// exp/video/include/exp/video/trajectory_source.hpp).
#include "exp/video/trajectory_source.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>

#include "core/error.hpp"
#include "core/h5md.hpp"

namespace hopper::video {
namespace {

// Shape of a dataset (InputError naming file and dataset if it cannot be opened).
std::vector<hsize_t> Shape(const H5File& file, const std::string& dataset) {
  const hid_t d = H5Dopen2(file.id(), dataset.c_str(), H5P_DEFAULT);
  if (d < 0) throw InputError(fmt::format("{}: cannot open dataset {}", file.path(), dataset));
  const hid_t space = H5Dget_space(d);
  const int rank = H5Sget_simple_extent_ndims(space);
  std::vector<hsize_t> dims(std::max(rank, 0));
  if (rank > 0) H5Sget_simple_extent_dims(space, dims.data(), nullptr);
  H5Sclose(space);
  H5Dclose(d);
  return dims;
}

}  // namespace

TrajectorySource::TrajectorySource(const std::string& path) : file_(H5File::OpenRead(path)) {
  const hid_t f = file_.id();
  if (!H5Exists(f, h5md::kRoot))
    throw InputError(fmt::format("{}: not an H5MD trajectory (no {} group; expected the output of hopper sim)", path, h5md::kRoot));
  for (const char* name : {h5md::kPositionValue, h5md::kPositionTime, h5md::kRadius})
    if (!H5Exists(f, name)) throw InputError(fmt::format("{}: H5MD dataset {} is missing", path, name));
  h5md::CheckUnit(f, path, h5md::kPositionValue, h5md::kLengthUnits);
  h5md::CheckUnit(f, path, h5md::kPositionTime, h5md::kTimeUnits);
  h5md::CheckUnit(f, path, h5md::kRadius, h5md::kLengthUnits);
  const std::vector<hsize_t> shape = Shape(file_, h5md::kPositionValue);
  if (shape.size() != 3 || (shape[2] != 2 && shape[2] != 3))
    throw InputError(fmt::format("{}: {} has shape ({}); expected (frames, grains, 2 or 3)", path, h5md::kPositionValue, fmt::join(shape, ", ")));
  components_ = shape[2];
  time_s_ = H5ReadDoubles(f, h5md::kPositionTime);
  radius_m_ = H5ReadDoubles(f, h5md::kRadius);
  if (time_s_.size() != shape[0])
    throw InputError(fmt::format("{}: {} has {} values but {} has {} frames", path, h5md::kPositionTime, time_s_.size(), h5md::kPositionValue,
                                 shape[0]));
  if (radius_m_.size() != shape[1])
    throw InputError(fmt::format("{}: {} has {} values but {} has {} grains", path, h5md::kRadius, radius_m_.size(), h5md::kPositionValue,
                                 shape[1]));
  if (shape[0] == 0) throw InputError(fmt::format("{}: {} holds no frame", path, h5md::kPositionValue));
  for (std::size_t i = 0; i < radius_m_.size(); ++i)
    if (!(radius_m_[i] > 0.0 && std::isfinite(radius_m_[i])))
      throw InputError(fmt::format("{}: {}[{}] = {} m violates radius > 0", path, h5md::kRadius, i, radius_m_[i]));
  for (std::size_t k = 1; k < time_s_.size(); ++k)
    if (!(time_s_[k] > time_s_[k - 1]))
      throw InputError(fmt::format("{}: {}[{}] = {} s is not after [{}] = {} s", path, h5md::kPositionTime, k, time_s_[k], k - 1,
                                   time_s_[k - 1]));
  if (H5Exists(f, h5md::kBoxEdges)) {
    h5md::CheckUnit(f, path, h5md::kBoxEdges, h5md::kLengthUnits);
    box_m_ = H5ReadDoubles(f, h5md::kBoxEdges);
  }
  if (H5Exists(f, h5md::kVelocityValue)) {
    h5md::CheckUnit(f, path, h5md::kVelocityValue, h5md::kVelocityUnits);
    const std::vector<hsize_t> v = Shape(file_, h5md::kVelocityValue);
    has_velocity_ = v.size() == 3 && v[0] == shape[0] && v[1] == shape[1] && v[2] == shape[2];
  }
}

double TrajectorySource::MedianInterval_s() const {
  if (time_s_.size() < 2) return 0.0;
  std::vector<double> dt(time_s_.size() - 1);
  for (std::size_t k = 1; k < time_s_.size(); ++k) dt[k - 1] = time_s_[k] - time_s_[k - 1];
  std::nth_element(dt.begin(), dt.begin() + dt.size() / 2, dt.end());
  return dt[dt.size() / 2];
}

void TrajectorySource::ReadSlab(const std::string& dataset, std::int64_t k, std::vector<double>* x, std::vector<double>* y) const {
  const hsize_t n = grains();
  std::vector<double> buffer(n * components_);
  const hid_t d = H5Dopen2(file_.id(), dataset.c_str(), H5P_DEFAULT);
  if (d < 0) throw InputError(fmt::format("{}: cannot open dataset {}", path(), dataset));
  const hid_t space = H5Dget_space(d);
  const hsize_t start[3] = {static_cast<hsize_t>(k), 0, 0}, count[3] = {1, n, components_};
  herr_t status = H5Sselect_hyperslab(space, H5S_SELECT_SET, start, nullptr, count, nullptr);
  const hid_t memory = H5Screate_simple(3, count, nullptr);
  if (status >= 0) status = H5Dread(d, H5T_NATIVE_DOUBLE, memory, space, H5P_DEFAULT, buffer.data());
  H5Sclose(memory);
  H5Sclose(space);
  H5Dclose(d);
  if (status < 0) throw InputError(fmt::format("{}: cannot read frame {} of {}", path(), k, dataset));
  x->resize(n);
  y->resize(n);
  for (hsize_t i = 0; i < n; ++i) {
    (*x)[i] = buffer[i * components_];
    (*y)[i] = buffer[i * components_ + 1];
  }
}

TrajectoryFrame TrajectorySource::Read(std::int64_t k) const {
  HOPPER_CHECK(k >= 0 && k < frames()) << "frame " << k << " of " << frames();
  TrajectoryFrame f;
  f.index = k;
  f.time_s = time_s_[k];
  ReadSlab(h5md::kPositionValue, k, &f.x_m, &f.y_m);
  if (has_velocity_) {
    ReadSlab(h5md::kVelocityValue, k, &f.vx_m_s, &f.vy_m_s);
  } else {
    f.vx_m_s.assign(grains(), 0.0);
    f.vy_m_s.assign(grains(), 0.0);
  }
  return f;
}

bool PixelMapping::Validate(std::string* why) const {
  if (!(mm_per_px > 1e-4 && mm_per_px < 1e4)) {
    *why = fmt::format("mm_per_px = {} violates 1e-4 < mm_per_px < 1e4", mm_per_px);
    return false;
  }
  if (!std::isfinite(origin_x_m) || !std::isfinite(origin_y_m)) {
    *why = fmt::format("origin ({}, {}) m is not finite", origin_x_m, origin_y_m);
    return false;
  }
  return true;
}

TruthFrame ToPixels(const TrajectoryFrame& frame, const std::vector<double>& radius_m, const PixelMapping& map,
                    double frame_interval_s, cv::Size size, std::vector<double>* diameters_px) {
  const double s = map.mm_per_px * 1e-3;  // m per px
  TruthFrame t;
  t.frame = frame.index;
  diameters_px->clear();
  for (std::size_t i = 0; i < frame.x_m.size(); ++i) {
    if (!std::isfinite(frame.x_m[i]) || !std::isfinite(frame.y_m[i])) continue;
    const double d = 2.0 * radius_m[i] / s;
    const double x = (frame.x_m[i] - map.origin_x_m) / s;
    const double y = (map.origin_y_m - frame.y_m[i]) / s;
    if (x < -d || x > size.width - 1 + d || y < -d || y > size.height - 1 + d) continue;
    t.id.push_back(static_cast<std::int64_t>(i));
    t.x_px.push_back(x);
    t.y_px.push_back(y);
    t.vx_px_frame.push_back(frame.vx_m_s[i] * frame_interval_s / s);
    t.vy_px_frame.push_back(-frame.vy_m_s[i] * frame_interval_s / s);
    diameters_px->push_back(d);
  }
  return t;
}

namespace {

// Position and velocity of grain i at t from frame f alone: p_f + v_f (t - t_f).
void Linear(const TrajectoryFrame& f, std::size_t i, double t_s, TrajectoryFrame* out) {
  const double dt = t_s - f.time_s;
  out->x_m[i] = f.x_m[i] + f.vx_m_s[i] * dt;
  out->y_m[i] = f.y_m[i] + f.vy_m_s[i] * dt;
  out->vx_m_s[i] = f.vx_m_s[i];
  out->vy_m_s[i] = f.vy_m_s[i];
}

// Grain i at t_a <= t <= t_b between frames a and b: cubic Hermite, or the linear rule from the
// nearer frame when the grain jumps (header comment).
void Between(const TrajectoryFrame& a, const TrajectoryFrame& b, std::size_t i, double t_s, double diameter_m,
             TrajectoryFrame* out) {
  const double h = b.time_s - a.time_s;
  const double miss_x = b.x_m[i] - a.x_m[i] - 0.5 * h * (a.vx_m_s[i] + b.vx_m_s[i]);
  const double miss_y = b.y_m[i] - a.y_m[i] - 0.5 * h * (a.vy_m_s[i] + b.vy_m_s[i]);
  const bool nearer_a = t_s - a.time_s <= b.time_s - t_s;
  if (!(std::hypot(miss_x, miss_y) <= diameter_m)) return Linear(nearer_a ? a : b, i, t_s, out);  // a jump (or NaN)
  const double u = (t_s - a.time_s) / h, u2 = u * u, u3 = u2 * u;
  const double h00 = 2 * u3 - 3 * u2 + 1, h10 = u3 - 2 * u2 + u, h01 = 3 * u2 - 2 * u3, h11 = u3 - u2;
  out->x_m[i] = h00 * a.x_m[i] + h10 * h * a.vx_m_s[i] + h01 * b.x_m[i] + h11 * h * b.vx_m_s[i];
  out->y_m[i] = h00 * a.y_m[i] + h10 * h * a.vy_m_s[i] + h01 * b.y_m[i] + h11 * h * b.vy_m_s[i];
  const TrajectoryFrame& near = nearer_a ? a : b;
  out->vx_m_s[i] = near.vx_m_s[i];
  out->vy_m_s[i] = near.vy_m_s[i];
}

}  // namespace

TrajectoryFrame PositionAt(const TrajectoryFrame* previous, const TrajectoryFrame& current, const TrajectoryFrame* next,
                           double t_s, const std::vector<double>& radius_m) {
  if (t_s == current.time_s) return current;
  const std::size_t n = current.x_m.size();
  HOPPER_CHECK(radius_m.size() == n) << "one radius per grain";
  const TrajectoryFrame* a = t_s < current.time_s ? previous : &current;
  const TrajectoryFrame* b = t_s < current.time_s ? &current : next;
  HOPPER_CHECK(!a || (a->x_m.size() == n && t_s >= a->time_s)) << "t = " << t_s << " s is before the previous frame";
  HOPPER_CHECK(!b || (b->x_m.size() == n && t_s <= b->time_s)) << "t = " << t_s << " s is after the next frame";
  TrajectoryFrame out;
  out.index = current.index;
  out.time_s = t_s;
  out.x_m.resize(n);
  out.y_m.resize(n);
  out.vx_m_s.resize(n);
  out.vy_m_s.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (a && b)
      Between(*a, *b, i, t_s, 2.0 * radius_m[i], &out);
    else
      Linear(current, i, t_s, &out);  // no neighbour on this side: along the velocity of the current frame
  }
  return out;
}

int ExposureSamples(double max_travel_px) {
  if (!(max_travel_px > 0.0)) return 1;
  return static_cast<int>(std::clamp(std::ceil(max_travel_px / kExposureSamplePx), 1.0, static_cast<double>(kMaxExposureSamples)));
}

std::vector<double> ExposureTimes(double t_mid_s, double exposure_s, int samples) {
  HOPPER_CHECK(samples >= 1) << "samples = " << samples;
  std::vector<double> t(samples);
  for (int j = 0; j < samples; ++j) t[j] = samples == 1 ? t_mid_s : t_mid_s + exposure_s * ((j + 0.5) / samples - 0.5);
  return t;
}

}  // namespace hopper::video
