// Frames of a DEM trajectory in the H5MD layout written by `hopper sim`
// (sim/include/sim/scene/h5md_writer.hpp), read one frame at a time, and their conversion to
// image pixels so that `hopper synth video --trajectory` can render them with exact truth.
//
// Datasets read: /particles/all/position/value (t, N, 2 or 3) m (only x, y are used; z is the
// plate normal of a quasi-2D cell), /particles/all/position/time (t) s, /particles/all/radius (N) m,
// optionally /particles/all/velocity/value (t, N, 2 or 3) m/s and /particles/all/box/edges (2) m.
// The file must carry the /h5md group. Only one frame is held in memory (HDF5 hyperslab reads).
//
// Metres -> pixels (pixel conventions of exp/video/locate.hpp: the centre of the top-left pixel
// is (0, 0), x right, y DOWN); with s = mm_per_px / 1000 m/px and (x_0, y_0) the point in metres
// imaged at the centre of pixel (0, 0):
//     x_px = (x_m - x_0) / s,      y_px = (y_0 - y_m) / s      (the simulation's y points up);
//     vx_px_frame = vx_m_s dt / s,  vy_px_frame = -vy_m_s dt / s  (dt the frame interval).
//
//   hopper::video::TrajectorySource traj("run/trajectory.h5");   // InputError on bad input
//   hopper::video::PixelMapping map{0.1667, 0.0, traj.box_m()[1]};
//   hopper::video::TrajectoryFrame f = traj.Read(k);
//   hopper::video::TruthFrame t = ToPixels(f, traj.radius_m(), map, dt_s, cv::Size(w, h), &diameters_px);
#pragma once

#include <hdf5.h>

#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "core/h5.hpp"
#include "exp/video/synthetic.hpp"

namespace hopper::video {

struct TrajectoryFrame {
  std::int64_t index = 0;
  double time_s = 0.0;
  std::vector<double> x_m, y_m, vx_m_s, vy_m_s;  // N values ordered by grain id (velocity 0 if absent)
};

class TrajectorySource {
 public:
  explicit TrajectorySource(const std::string& path);  // InputError naming the file and dataset
  std::int64_t frames() const { return static_cast<std::int64_t>(time_s_.size()); }
  std::size_t grains() const { return radius_m_.size(); }
  const std::vector<double>& time_s() const { return time_s_; }
  const std::vector<double>& radius_m() const { return radius_m_; }
  // Box edges (W, H) in metres (the hopper's bounding box, origin at 0, 0); empty if absent.
  const std::vector<double>& box_m() const { return box_m_; }
  bool has_velocity() const { return has_velocity_; }
  // Median frame interval [s] (0 if fewer than two frames).
  double MedianInterval_s() const;
  TrajectoryFrame Read(std::int64_t k) const;
  const std::string& path() const { return file_.path(); }

 private:
  void ReadSlab(const std::string& dataset, std::int64_t k, std::vector<double>* x, std::vector<double>* y) const;
  H5File file_;
  std::vector<double> time_s_, radius_m_, box_m_;
  hsize_t components_ = 2;
  bool has_velocity_ = false;
};

struct PixelMapping {
  double mm_per_px = 0.0;
  double origin_x_m = 0.0;  // x (m) imaged at the centre of pixel column 0
  double origin_y_m = 0.0;  // y (m) imaged at the centre of pixel row 0 (the top of the view)
  bool Validate(std::string* why) const;
};

// The grains of `frame` whose centres lie in [-d, W - 1 + d] x [-d, H - 1 + d] px (d = their
// diameter), in pixels; ids are the grain ids. `diameters_px` receives their diameters.
TruthFrame ToPixels(const TrajectoryFrame& frame, const std::vector<double>& radius_m, const PixelMapping& map,
                    double frame_interval_s, cv::Size size, std::vector<double>* diameters_px);

}  // namespace hopper::video
