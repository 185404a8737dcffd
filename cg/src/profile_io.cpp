// HDF5 and JSON output of outlet profiles, Janda fits and transition heights; layout in
// cg/profile_io.hpp.
#include "cg/profile_io.hpp"

#include <cmath>

#include "core/h5.hpp"
#include "core/units.hpp"
#include "core/numbers.hpp"

namespace hopper::cg {
namespace {


void Write1(hid_t file, const std::string& group, const char* name, const std::vector<double>& v, const char* unit) {
  H5WriteDoubles(file, H5Path(group, name), v, {static_cast<hsize_t>(v.size())}, unit);
}

// NaN (no standard error) as JSON null.

}  // namespace

void WriteOutletProfile(hid_t file, const std::string& group, const OutletProfile& p, const JandaFit* fit) {
  H5EnsureGroup(file, group);
  H5SetAttribute(file, group, "centre_x_m", p.centre_x_m);
  H5SetAttribute(file, group, "radius_m", p.radius_m);
  H5SetAttribute(file, group, "y_band_m", p.y_band_m);
  H5SetAttribute(file, group, "phi_c", p.phi_c);
  H5SetAttribute(file, group, "phi_c_se", p.phi_c_se);
  H5SetAttribute(file, group, "vy_c_m_s", p.vy_c_m_s);
  H5SetAttribute(file, group, "vy_c_m_s_se", p.vy_c_m_s_se);
  Write1(file, group, "x_m", p.x_m, "m");
  Write1(file, group, "x_over_R", p.x_over_R, "1");
  Write1(file, group, "packing_fraction", p.phi, "1");
  Write1(file, group, "packing_fraction_se", p.phi_se, "1");
  Write1(file, group, "phi_over_phi_c", p.phi_over_phi_c, "1");
  Write1(file, group, "vy_m_s", p.vy_m_s, "m/s");
  Write1(file, group, "vy_m_s_se", p.vy_m_s_se, "m/s");
  Write1(file, group, "v_over_v_c", p.v_over_v_c, "1");
  Write1(file, group, "flux_kg_m_s", p.flux_kg_m_s, "kg/(m s)");
  Write1(file, group, "flux_kg_m_s_se", p.flux_kg_m_s_se, "kg/(m s)");
  if (fit) {
    H5SetAttribute(file, group, "janda_ok", static_cast<std::int64_t>(fit->ok ? 1 : 0));
    H5SetAttribute(file, group, "janda_message", fit->message);
    H5SetAttribute(file, group, "janda_nu", fit->nu);
    H5SetAttribute(file, group, "janda_nu_se", fit->nu_se);
    H5SetAttribute(file, group, "janda_phi_c", fit->phi_c);
    H5SetAttribute(file, group, "janda_phi_c_se", fit->phi_c_se);
    H5SetAttribute(file, group, "janda_chi2_per_dof", fit->chi2_per_dof);
    H5SetAttribute(file, group, "janda_points", static_cast<std::int64_t>(fit->points));
    H5SetAttribute(file, group, "janda_v_rms_deviation", fit->v_rms_deviation);
  }
}

void WriteTransitionHeight(hid_t file, const std::string& group, const TransitionHeight& h) {
  H5EnsureGroup(file, group);
  H5SetAttribute(file, group, "ok", static_cast<std::int64_t>(h.ok ? 1 : 0));
  H5SetAttribute(file, group, "message", h.message);
  H5SetAttribute(file, group, "height_m", h.height_m);
  H5SetAttribute(file, group, "height_se_m", h.height_se_m);
  H5SetAttribute(file, group, "resolution_m", h.resolution_m);
  H5SetAttribute(file, group, "max_dv_m_s", h.max_dv_m_s);
  Write1(file, group, "y_m", h.y_m, "m");
  Write1(file, group, "dv_m_s", h.dv_m_s, "m/s");
  Write1(file, group, "dv_m_s_se", h.dv_m_s_se, "m/s");
}

nlohmann::json ToJson(const OutletProfile& p) {
  return {{"centre_x_mm", MToMm(p.centre_x_m)},
          {"R_mm", MToMm(p.radius_m)},
          {"band_y_mm", MToMm(p.y_band_m)},
          {"cells", p.x_m.size()},
          {"phi_c", p.phi_c},
          {"phi_c_se", JsonNumber(p.phi_c_se)},
          {"vy_c_m_s", p.vy_c_m_s},
          {"vy_c_m_s_se", JsonNumber(p.vy_c_m_s_se)}};
}

nlohmann::json ToJson(const JandaFit& f) {
  return {{"ok", f.ok},
          {"message", f.message},
          {"nu", f.nu},
          {"nu_se", JsonNumber(f.nu_se)},
          {"phi_c", f.phi_c},
          {"phi_c_se", JsonNumber(f.phi_c_se)},
          {"chi2_per_dof", JsonNumber(f.chi2_per_dof)},
          {"points", f.points},
          {"v_rms_deviation", f.v_rms_deviation}};
}

nlohmann::json ToJson(const TransitionHeight& h) {
  return {{"ok", h.ok},
          {"message", h.message},
          {"H_Tr_mm", MToMm(h.height_m)},
          {"H_Tr_se_mm", JsonNumber(MToMm(h.height_se_m))},
          {"resolution_mm", MToMm(h.resolution_m)},
          {"max_dV_m_s", h.max_dv_m_s}};
}

}  // namespace hopper::cg
