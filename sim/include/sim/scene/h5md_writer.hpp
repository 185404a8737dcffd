// Trajectories in the H5MD layout (de Buyl, Colberg & Höfling 2014, Comput. Phys. Commun. 185,
// 1546; https://www.nongnu.org/h5md/h5md.html), readable by h5py and MDAnalysis, plus an XDMF
// side file so that ParaView opens the frames as a time series of points.
//
// Layout written (units SI, in `unit` attributes; paths and units defined in core/h5md.hpp):
//   /h5md                          attribute version = [1, 1]
//   /h5md/author                   attribute name
//   /h5md/creator                  attributes name = "hopperflow", version
//   /particles/all/box             attributes dimension = 2, boundary = ["none", "none"];
//                                  dataset edges (2) m — the bounding box of the hopper
//   /particles/all/position/{step (t) int, time (t) s, value (t, N, 2) m}
//   /particles/all/velocity/{step, time, value (t, N, 2) m/s}
//   /particles/all/angular_velocity/{step, time, value (t, N) rad/s}   (in-plane spin ω; only
//                                  when frames are written with the spins — TrajectoryRecorder does)
//   /particles/all/species (N) int (all 0: one grain material), /particles/all/radius (N) m
//   /particles/all/id (N) int      — grain ids; row k of every frame is the grain with id k
// plus the provenance root attributes of every hopperflow HDF5 file.
//
//   hopper::sim::H5mdWriter w(out.temp_path(), "run.h5", provenance, radii_by_id, {W, H});
//   w.WriteFrame(step, time_s, x_by_id, y_by_id, vx_by_id, vy_by_id, omega_by_id);
//   w.Close();  std::string xdmf = w.XdmfText();  // write it beside the .h5 (XDMF 3)
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/h5.hpp"
#include "core/provenance.hpp"

namespace hopper::sim {

class H5mdWriter {
 public:
  // `write_path` is where the HDF5 is created (e.g. a temporary name); `final_name` is the file
  // name the XDMF refers to (the name after the atomic rename, relative to the XDMF file).
  H5mdWriter(const std::string& write_path, const std::string& final_name, const Provenance& provenance,
             const std::vector<double>& radius_m, const std::vector<double>& box_edges_m);
  ~H5mdWriter();
  // One frame; every array has N values ordered by grain id.
  void WriteFrame(std::int64_t step, double time_s, const std::vector<double>& x_m, const std::vector<double>& y_m,
                  const std::vector<double>& vx_m_s, const std::vector<double>& vy_m_s);
  // The same with the spins (every frame of a file either has them or not).
  void WriteFrame(std::int64_t step, double time_s, const std::vector<double>& x_m, const std::vector<double>& y_m,
                  const std::vector<double>& vx_m_s, const std::vector<double>& vy_m_s, const std::vector<double>& omega_rad_s);
  void Close();
  std::int64_t frames() const { return static_cast<std::int64_t>(times_.size()); }
  // XDMF 3 text describing every frame written so far (hyperslabs into final_name).
  std::string XdmfText() const;

 private:
  std::size_t n_;
  std::string final_name_;
  std::unique_ptr<H5File> file_;
  std::unique_ptr<H5Appendable> pos_step_, pos_time_, pos_value_, vel_step_, vel_time_, vel_value_;
  std::unique_ptr<H5Appendable> spin_step_, spin_time_, spin_value_;
  bool spin_written_ = false;  // the spins of the frame being written are in (7-argument call)
  std::vector<double> times_;
  std::vector<double> buffer_;
};

}  // namespace hopper::sim
