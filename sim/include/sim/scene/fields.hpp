// Coarse-grained fields, outlet profiles and the transition height of a hopper run
// (docs/coarse_graining.md), computed by cg/ (the same code as the video analysis) from snapshots of the flow.
//
// FieldSampler is an observer registered only when the scene has a [fields]
// table (FieldsParams.enabled): otherwise nothing is sampled and the run pays nothing. From
// fields.start_s after the outlet opened, every fields.interval_s (rounded to whole steps; the
// same rounding as the trajectory frames), it takes one snapshot of the grains (and, with
// fields.contacts, of the contacts: it asks the solver to record them one step before each
// snapshot) and adds it to three time averages (cg::TimeAveragedFields):
//   grid        XY, square cells of cell_m over the box [0, W] x [0, H] (the columns centred
//               between the side walls), kernel `kernel` of `width_m`, contacts included;
//   outlet band X geometry: the band [H_b, H_b + outlet_band_m) over the whole width, cells of
//               outlet_cell_m along x, 1D kernel of outlet_width_m (no contacts);
//   transition  XY, square cells of transition_cell_m from the outlet line up (H_Tr; the
//               kernel type of the grid, width = one cell), no contacts.
// Result():
//   outlet profile (cg::ExtractOutletProfile) and the Janda fit (cg::FitJanda, |x/R| <= 0.9);
//   H_Tr (cg::FindTransitionHeight) with its standard error and the grid resolution;
//   a second, independent flow rate from the profile: Q_profile = −∫ j(x) dx / m̄ over the whole
//   band (j = ρ v_y the mass flux, m̄ the mean grain mass) [grains/s]. Since the 1D kernel
//   integrates to one, the integral of one snapshot is −Σ_{band} m_i v_y,i / (h m̄); its standard
//   error is the blocking standard error (flow_stats.hpp) of that per-snapshot series.
// Contact branch vectors: b = r_i − r_j for a pair, b = r_i − contact point for a wall
// (docs/coarse_graining.md "Feeding contacts from the solver").
//
//   hopper::sim::FieldSampler sampler(scene, dt_s);
//   solver.AddObserver(&sampler);  ...  hopper::sim::FieldsResult f = sampler.Result();
//   hopper::sim::WriteFieldsH5(h5.id(), f);     // /fields, /outlet_fields, /outlet_profile, ...
//
// Units: SI (m, s, kg, N); the JSON summary (FieldsToJson) uses the lab's mm for lengths.
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cg/coarse_graining.hpp"
#include "cg/profiles.hpp"
#include "sim/scene/scene.hpp"
#include "sim/solver.hpp"

namespace hopper::sim {

class CheckpointAccess;

struct FieldsResult {
  bool enabled = false;
  int snapshots = 0;
  double first_s = 0, last_s = 0;    // times of the first and last snapshot (after the outlet opened)
  std::int64_t every_steps = 0;      // snapshot interval in steps
  cg::Fields grid, band, transition;
  bool profile_ok = false;
  std::string profile_message;       // why there is no profile (e.g. no flow through the outlet)
  cg::OutletProfile profile;
  cg::JandaFit janda;
  cg::TransitionHeight transition_height;
  double q_profile_per_s = 0;        // −∫ j dx / m̄ over the band
  double q_profile_se_per_s = 0;     // NaN with fewer than 64 snapshots
  // Set by RunScene: true when the steady window of Q starts after the first snapshot.
  bool started_before_steady = false;
};

class FieldSampler : public Observer {
 public:
  friend class CheckpointAccess;  // saves and restores the state (checkpoint.cpp)
  // InputError if the grids do not fit (cg::Options::Validate).
  FieldSampler(const Scene& scene, double dt_s);
  void AfterStep(Solver& solver) override;
  FieldsResult Result() const;
  int snapshots() const { return snapshots_; }

 private:
  void Sample(Solver& solver);
  Scene scene_;
  std::int64_t every_, first_step_;
  std::unique_ptr<cg::TimeAveragedFields> grid_, band_, transition_;
  std::vector<double> band_flux_;   // per snapshot, grains/s
  double mean_mass_kg_ = 0;
  int snapshots_ = 0;
  double first_s_ = 0, last_s_ = 0;
  bool requested_ = false;
  std::int64_t requested_at_ = -1;  // contacts_step() when the recording was requested
  // Scratch views for cg.
  std::vector<double> cx_, cy_, cxi_, cyi_, cfx_, cfy_, cbx_, cby_;
};

// The cg options of the three averages (also used by the tests to know the grids).
cg::Options GridOptions(const Scene& scene);
cg::Options BandOptions(const Scene& scene);
cg::Options TransitionOptions(const Scene& scene);

// Writes /fields, /outlet_fields (cg::WriteFields layout, as the video analysis), and, when
// available, /outlet_profile and /transition_height (cg/profile_io.hpp layout) and
// /transition_fields.
void WriteFieldsH5(hid_t file, const FieldsResult& f);
nlohmann::json FieldsToJson(const Scene& scene, const FieldsResult& f);

}  // namespace hopper::sim
