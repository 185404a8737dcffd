// Frames of a DEM trajectory in the H5MD layout written by `hopper sim`
// (sim/include/sim/scene/h5md_writer.hpp), read one frame at a time, and their conversion to
// image pixels so that `hopper synth video --trajectory` can render them with exact truth.
//
// Datasets read: /particles/all/position/value (t, N, 2 or 3) m (only x, y are used; z is the
// plate normal of a quasi-2D cell), /particles/all/position/time (t) s, /particles/all/radius (N) m,
// optionally /particles/all/velocity/value (t, N, 2 or 3) m/s and /particles/all/box/edges (2) m.
// The file must carry the /h5md group, and every dataset read its SI `unit` attribute (the
// layout and the unit check of core/h5md.hpp, as for a scene's grains_file). Only one frame is
// held in memory (HDF5 hyperslab reads).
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
//
// Motion blur (PositionAt, ExposureTimes): a camera frame integrates the scene while the
// shutter is open, over [t_k - T/2, t_k + T/2] around the stored frame time t_k (T the exposure
// time, exposure_s; at most the shortest frame interval, so only the neighbouring frames k - 1
// and k + 1 are needed). Positions between two stored frames a, b (t_a < t < t_b, h = t_b - t_a,
// u = (t - t_a) / h) follow the cubic Hermite interpolant of the stored positions p and
// velocities v:
//     p(t) = (2u^3 - 3u^2 + 1) p_a + (u^3 - 2u^2 + u) h v_a + (3u^2 - 2u^3) p_b + (u^3 - u^2) h v_b,
// which matches position and velocity at both frames and is exact for any motion at constant
// acceleration (uniform motion, free fall). A grain "jumps" between a and b (re-injected at the
// top after leaving through the outlet, or not finite in one of them) when the trapezoid
// displacement misses by more than its diameter d:
//     |p_b - p_a - h (v_a + v_b) / 2| > d        (smooth motion misses by ~ h |dv| / 2 << d);
// a jumping grain is not drawn between the frames but moved along its velocity from the nearer
// frame: p_a + v_a (t - t_a) if t - t_a <= t_b - t, else p_b + v_b (t - t_b). Outside the stored
// frames (before the first, after the last) the same linear rule uses the end frame. The shutter
// is sampled at n instants t_k + T ((j + 1/2) / n - 1/2), j = 0 .. n-1 (midpoint rule, symmetric
// about t_k, so a uniformly moving grain's streak is centred on its position at mid-exposure,
// the truth), with n = ExposureSamples(): one instant per kExposureSamplePx of the fastest
// grain's travel in the exposure. T = 0 gives the single instant t_k: the unblurred frame.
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

// Position of every grain at time t_s (ordered by grain id like the frames) by the rule above,
// from the stored frame `current` and its neighbours `previous` (earlier, may be null) and `next`
// (later, may be null); t_s must lie within those frames' interval around current.time_s when
// they are given. Velocities are those of the nearer stored frame. At t_s == current.time_s the
// result is `current` exactly.
TrajectoryFrame PositionAt(const TrajectoryFrame* previous, const TrajectoryFrame& current, const TrajectoryFrame* next,
                           double t_s, const std::vector<double>& radius_m);

// Travel per exposure instant [px] that ExposureSamples() aims at. n discs a step delta apart,
// seen through the edge blur s_e (synthetic.hpp: s_e^2 = psf_sigma^2 + 1/12), differ from the
// continuous streak by a ripple of relative size ~ 2 exp(-2 pi^2 s_e^2 / delta^2): 1e-19 for
// delta = 0.5 px at the default psf_sigma_px = 0.7, 3e-3 even without optical blur (s_e = 0.29 px).
constexpr double kExposureSamplePx = 0.5;
constexpr int kMaxExposureSamples = 64;
// n = clamp(ceil(max_travel_px / kExposureSamplePx), 1, kMaxExposureSamples), with max_travel_px
// the largest distance a grain in view covers during the exposure (speed x exposure time).
int ExposureSamples(double max_travel_px);
// The n instants t_mid_s + exposure_s ((j + 1/2) / n - 1/2), j = 0 .. n-1 (t_mid_s itself for n = 1).
std::vector<double> ExposureTimes(double t_mid_s, double exposure_s, int samples);

}  // namespace hopper::video
