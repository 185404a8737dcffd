// Outlet profiles from tracks: v_y, packing fraction and flux across the outlet, measured on the
// tracked beads in a horizontal band just above the outlet line, in the same form as the
// simulation's profiles (cg/profiles.hpp) so that both are drawn on the same axes.
//
// Geometry (physical frame of analyse.hpp: metres, y up): the outlet line y = y_line, the band
// [y_line, y_line + h), the outlet [x0, x1) with centre x_c = (x0 + x1)/2 and R = (x1 - x0)/2,
// cut into n = round((x1 - x0) / bin) bins of width w = (x1 - x0)/n. Per bin b:
//   v_y       mean of v_y over the track points in the cell (band x bin) with a finite velocity
//             [m/s]; standard error clustered by track (the points of one bead are correlated):
//             se^2 = T/(T - 1) sum_t (S_t - n_t v)^2 / N^2, S_t, n_t the sum and count of track
//             t's points, N = sum n_t, T tracks (NaN for T < 2);
//   phi       bead area in the cell over the cell area, per frame phi_k = N_k pi d^2/4 / (w h) (a
//             bead counts with its whole cross-section when its centre is in the cell), averaged
//             over frames; standard error by blocking (core/block_error.hpp, NaN for < 16
//             frames);
//   flux      number flux J = -C / (T_s w) [grains/(m s)], C the net crossings of the outlet line in
//             the bin (core/crossing_line.hpp: down +1, back up -1; x interpolated at the line), T_s = frames / fps; negative
//             downwards like the simulation's j = rho v_y. Standard error: the larger of the block
//             standard error of the per-frame counts and the Poisson value sqrt(C)/(T_s w).
// Normalised forms: cg::NormaliseOutletProfile (phi_c, v_c interpolated at x_c, x/R, phi/phi_c,
// v/v_c: the simulation's definitions), J_c by cg::CentreValue, J/J_c; Janda's nu by cg::FitJanda.
// The video knows no grain mass, so the mass flux (flux_kg_m_s of the simulation) is not given;
// the report compares number fluxes (the simulation's j over its mean grain mass).
//
//   hopper::video::OutletProfileOptions o{0.0139, 0.002, 0.0086, 0.0179, 0.001, 0.002, 1000.0};
//   hopper::video::OutletProfileAccumulator acc(o);       // InputError if !o.Validate()
//   for (const TrackRows& rows : completed_frames) acc.Push(rows);
//   hopper::video::VideoOutletProfile p = acc.Result();
//   hopper::video::WriteOutletProfileH5(h5.id(), "/outlet_profile", p);
//   hopper::video::WriteOutletProfileCsv("tracks_outlet_profile.csv", p, force);
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "cg/profiles.hpp"
#include "core/config.hpp"
#include "exp/video/analyse.hpp"

namespace hopper::video {

struct OutletProfileOptions {
  double line_y_m = 0.0;         // outlet line (physical y, up)
  double band_m = 0.0;           // band height above the line
  double x0_m = 0.0, x1_m = 0.0; // the outlet across x
  double bin_m = 0.0;            // requested bin width (rounded to divide [x0, x1) evenly)
  double bead_diameter_m = 0.0;
  double fps = 0.0;
  bool Validate(std::string* why) const;
};

struct VideoOutletProfile {
  bool ok = false;
  std::string message;               // why no normalised form / Janda fit (ok = false)
  OutletProfileOptions options;
  double bin_m = 0.0;                // the bin width used
  std::int64_t frames = 0;
  double duration_s = 0.0;
  cg::OutletProfile profile;         // x_m, phi(_se), vy_m_s(_se), normalised forms; no flux_kg_m_s
  cg::JandaFit janda;
  std::vector<double> number_flux_per_m_s, number_flux_se_per_m_s, flux_over_flux_c;
  double number_flux_c_per_m_s = 0.0, number_flux_c_se_per_m_s = 0.0;
  std::vector<std::int64_t> crossings, velocity_points, velocity_tracks;
};

// The [profile] table of track.toml (exp/video/tracking.hpp; the table may be absent): band_mm
// (default the bead diameter), bin_mm (default the bead diameter), x0_px, x1_px (default the
// outlet line's), converted to the physical frame of `scale`. InputError naming file:line, key,
// value and rule.
OutletProfileOptions ReadOutletProfileOptions(const ConfigTable& root, const PixelScale& scale, const OutletLine& outlet,
                                              double bead_diameter_m);

class OutletProfileAccumulator {
 public:
  explicit OutletProfileAccumulator(const OutletProfileOptions& options);
  // One completed frame (in frame order): its points with velocities where known.
  void Push(const TrackRows& rows);
  VideoOutletProfile Result() const;

 private:
  int Bin(double x_m) const;  // -1 outside [x0, x1)
  struct Cluster {
    double sum = 0.0;
    std::int64_t n = 0;
  };
  struct Last {
    double x, y;
    std::int64_t frame;
  };
  OutletProfileOptions o_;
  int bins_ = 0;
  double bin_m_ = 0.0;
  std::int64_t frames_ = 0;
  std::vector<std::vector<double>> count_;     // [bin][frame] beads in the cell
  std::vector<std::vector<double>> cross_;     // [bin][frame] crossings of the line
  std::vector<std::unordered_map<std::int64_t, Cluster>> velocity_;  // [bin] track -> points
  std::unordered_map<std::int64_t, Last> last_;                      // track -> previous point
};

// HDF5 under `group`: attributes centre_x_m, radius_m, y_band_m, line_y_m, band_m, bin_m, frames,
// duration_s, bead_diameter_m, ok, message, phi_c(_se), vy_c_m_s(_se), number_flux_c_per_m_s(_se)
// and janda_* (as cg::WriteOutletProfile); datasets [bins] x_m, x_over_R, packing_fraction(_se),
// phi_over_phi_c, vy_m_s(_se), v_over_v_c (the names of the simulation's /outlet_profile),
// number_flux_per_m_s(_se), flux_over_flux_c, crossings, velocity_points, velocity_tracks.
void WriteOutletProfileH5(hid_t file, const std::string& group, const VideoOutletProfile& profile);
// The same per bin as CSV (lengths in mm, number flux in grains/(mm s)), '#' lines with the band,
// bins, frames, centre values and nu.
void WriteOutletProfileCsv(const std::string& path, const VideoOutletProfile& profile, bool force);

}  // namespace hopper::video
