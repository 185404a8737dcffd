// Storage of outlet profiles, Janda fits and transition heights (cg/profiles.hpp) so that the
// simulation and the video analysis write them in one layout.
//
// HDF5 (`WriteOutletProfile`, `WriteTransitionHeight`, under a group the caller names):
//   outlet profile: attributes centre_x_m, radius_m, y_band_m, phi_c, phi_c_se, vy_c_m_s,
//     vy_c_m_s_se and, when a fit is given, janda_ok, janda_message, janda_nu, janda_nu_se,
//     janda_phi_c, janda_phi_c_se, janda_chi2_per_dof, janda_points, janda_v_rms_deviation;
//     datasets [n] x_m, x_over_R, packing_fraction(_se), phi_over_phi_c, vy_m_s(_se),
//     v_over_v_c, flux_kg_m_s(_se), each with a "unit" attribute;
//   transition height: attributes ok, message, height_m, height_se_m, resolution_m, max_dv_m_s;
//     datasets [n] y_m (height above the outlet line), dv_m_s, dv_m_s_se.
// JSON (`ToJson`): summaries with the lab's units in the key names (mm for lengths); NaN
// standard errors become null.
//
//   hopper::cg::WriteOutletProfile(h5.id(), "/outlet_profile", profile, &fit);
//   summary["janda"] = hopper::cg::ToJson(fit);
#pragma once

#include <hdf5.h>

#include <nlohmann/json.hpp>
#include <string>

#include "cg/profiles.hpp"

namespace hopper::cg {

void WriteOutletProfile(hid_t file, const std::string& group, const OutletProfile& profile, const JandaFit* fit);
void WriteTransitionHeight(hid_t file, const std::string& group, const TransitionHeight& height);

nlohmann::json ToJson(const OutletProfile& profile);  // centre values and geometry, not the arrays
nlohmann::json ToJson(const JandaFit& fit);
nlohmann::json ToJson(const TransitionHeight& height);

}  // namespace hopper::cg
