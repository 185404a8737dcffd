// Streaming reader of H5MD DEM trajectories and the metres -> pixels mapping
// (equations and layout in exp/video/include/exp/video/trajectory_source.hpp).
#include "exp/video/trajectory_source.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>

#include "core/error.hpp"

namespace hopper::video {
namespace {

constexpr const char* kPosition = "/particles/all/position/value";
constexpr const char* kVelocity = "/particles/all/velocity/value";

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
  if (!H5Exists(file_.id(), "/h5md"))
    throw InputError(fmt::format("{}: not an H5MD trajectory (no /h5md group; expected the output of hopper sim)", path));
  for (const char* name : {kPosition, "/particles/all/position/time", "/particles/all/radius"})
    if (!H5Exists(file_.id(), name)) throw InputError(fmt::format("{}: H5MD dataset {} is missing", path, name));
  const std::vector<hsize_t> shape = Shape(file_, kPosition);
  if (shape.size() != 3 || (shape[2] != 2 && shape[2] != 3))
    throw InputError(fmt::format("{}: {} has shape ({}); expected (frames, grains, 2 or 3)", path, kPosition, fmt::join(shape, ", ")));
  components_ = shape[2];
  time_s_ = H5ReadDoubles(file_.id(), "/particles/all/position/time");
  radius_m_ = H5ReadDoubles(file_.id(), "/particles/all/radius");
  if (time_s_.size() != shape[0])
    throw InputError(fmt::format("{}: /particles/all/position/time has {} values but {} has {} frames", path, time_s_.size(), kPosition,
                                 shape[0]));
  if (radius_m_.size() != shape[1])
    throw InputError(fmt::format("{}: /particles/all/radius has {} values but {} has {} grains", path, radius_m_.size(), kPosition,
                                 shape[1]));
  if (shape[0] == 0) throw InputError(fmt::format("{}: {} holds no frame", path, kPosition));
  for (std::size_t i = 0; i < radius_m_.size(); ++i)
    if (!(radius_m_[i] > 0.0 && std::isfinite(radius_m_[i])))
      throw InputError(fmt::format("{}: /particles/all/radius[{}] = {} m violates radius > 0", path, i, radius_m_[i]));
  for (std::size_t k = 1; k < time_s_.size(); ++k)
    if (!(time_s_[k] > time_s_[k - 1]))
      throw InputError(fmt::format("{}: /particles/all/position/time[{}] = {} s is not after [{}] = {} s", path, k, time_s_[k], k - 1,
                                   time_s_[k - 1]));
  if (H5Exists(file_.id(), "/particles/all/box/edges")) box_m_ = H5ReadDoubles(file_.id(), "/particles/all/box/edges");
  if (H5Exists(file_.id(), kVelocity)) {
    const std::vector<hsize_t> v = Shape(file_, kVelocity);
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
  ReadSlab(kPosition, k, &f.x_m, &f.y_m);
  if (has_velocity_) {
    ReadSlab(kVelocity, k, &f.vx_m_s, &f.vy_m_s);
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

}  // namespace hopper::video
