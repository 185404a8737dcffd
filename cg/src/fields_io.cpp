// HDF5 storage of coarse-grained Fields: one group, grid axes x_m / y_m, every field as a
// [ny, nx] dataset named after its Fields member with a "unit" attribute. Layout in
// cg/coarse_graining.hpp and docs/coarse_graining.md.
#include <cmath>
#include <string>
#include <vector>

#include "cg/coarse_graining.hpp"
#include "core/error.hpp"
#include "core/h5.hpp"

namespace hopper::cg {
namespace {

struct FieldEntry {
  const char* name;
  const char* unit;
  std::vector<double> Fields::*value;
};

// Every field array with its unit; the `_se` twin carries the same unit.
const FieldEntry kEntries[] = {
    {"density_kg_m2", "kg/m^2", &Fields::density_kg_m2},
    {"density_kg_m2_se", "kg/m^2", &Fields::density_kg_m2_se},
    {"packing_fraction", "1", &Fields::packing_fraction},
    {"packing_fraction_se", "1", &Fields::packing_fraction_se},
    {"vx_m_s", "m/s", &Fields::vx_m_s},
    {"vx_m_s_se", "m/s", &Fields::vx_m_s_se},
    {"vy_m_s", "m/s", &Fields::vy_m_s},
    {"vy_m_s_se", "m/s", &Fields::vy_m_s_se},
    {"kinetic_stress_xx_N_m", "N/m", &Fields::kinetic_stress_xx_N_m},
    {"kinetic_stress_xx_N_m_se", "N/m", &Fields::kinetic_stress_xx_N_m_se},
    {"kinetic_stress_xy_N_m", "N/m", &Fields::kinetic_stress_xy_N_m},
    {"kinetic_stress_xy_N_m_se", "N/m", &Fields::kinetic_stress_xy_N_m_se},
    {"kinetic_stress_yy_N_m", "N/m", &Fields::kinetic_stress_yy_N_m},
    {"kinetic_stress_yy_N_m_se", "N/m", &Fields::kinetic_stress_yy_N_m_se},
    {"contact_stress_xx_N_m", "N/m", &Fields::contact_stress_xx_N_m},
    {"contact_stress_xx_N_m_se", "N/m", &Fields::contact_stress_xx_N_m_se},
    {"contact_stress_xy_N_m", "N/m", &Fields::contact_stress_xy_N_m},
    {"contact_stress_xy_N_m_se", "N/m", &Fields::contact_stress_xy_N_m_se},
    {"contact_stress_yx_N_m", "N/m", &Fields::contact_stress_yx_N_m},
    {"contact_stress_yx_N_m_se", "N/m", &Fields::contact_stress_yx_N_m_se},
    {"contact_stress_yy_N_m", "N/m", &Fields::contact_stress_yy_N_m},
    {"contact_stress_yy_N_m_se", "N/m", &Fields::contact_stress_yy_N_m_se},
    {"contact_force_N", "N", &Fields::contact_force_N},
    {"contact_force_N_se", "N", &Fields::contact_force_N_se},
};


}  // namespace

void WriteFields(hid_t file, const std::string& group, const Fields& f) {
  const std::size_t cells = f.grid.cells();
  H5EnsureGroup(file, group);
  H5SetAttribute(file, group, "kernel", std::string(ToString(f.kernel)));
  H5SetAttribute(file, group, "geometry", std::string(ToString(f.geometry)));
  H5SetAttribute(file, group, "width_m", f.width_m);
  H5SetAttribute(file, group, "snapshots", static_cast<std::int64_t>(f.snapshots));
  H5SetAttribute(file, group, "blocks", static_cast<std::int64_t>(f.blocks));
  H5SetAttribute(file, group, "x0_m", f.grid.x0_m);
  H5SetAttribute(file, group, "y0_m", f.grid.y0_m);
  H5SetAttribute(file, group, "dx_m", f.grid.dx_m);
  H5SetAttribute(file, group, "dy_m", f.grid.dy_m);
  H5SetAttribute(file, group, "layout", std::string("datasets [ny, nx], row-major; x_m, y_m are cell centres"));
  std::vector<double> x(f.grid.nx), y(f.grid.ny);
  for (int i = 0; i < f.grid.nx; ++i) x[i] = f.grid.XCentre_m(i);
  for (int j = 0; j < f.grid.ny; ++j) y[j] = f.grid.YCentre_m(j);
  H5WriteDoubles(file, H5Path(group, "x_m"), x, {static_cast<hsize_t>(f.grid.nx)}, "m");
  H5WriteDoubles(file, H5Path(group, "y_m"), y, {static_cast<hsize_t>(f.grid.ny)}, "m");
  const std::vector<hsize_t> dims = {static_cast<hsize_t>(f.grid.ny), static_cast<hsize_t>(f.grid.nx)};
  for (const FieldEntry& e : kEntries) {
    const std::vector<double>& v = f.*(e.value);
    HOPPER_CHECK(v.size() == cells) << e.name << " has " << v.size() << " values for " << cells << " cells";
    H5WriteDoubles(file, H5Path(group, e.name), v, dims, e.unit);
  }
}

Fields ReadFields(hid_t file, const std::string& group) {
  if (!H5Exists(file, group)) throw InputError("HDF5 group " + group + " (coarse-grained fields) does not exist");
  Fields f;
  std::string text = H5GetStringAttribute(file, group, "kernel");
  if (!ParseKernelType(text, &f.kernel))
    throw InputError(group + ": attribute kernel = \"" + text + "\" is not one of \"lucy\", \"gauss\"");
  text = H5GetStringAttribute(file, group, "geometry");
  if (!ParseGeometry(text, &f.geometry))
    throw InputError(group + ": attribute geometry = \"" + text + "\" is not one of \"xy\", \"x\"");
  f.width_m = H5GetDoubleAttribute(file, group, "width_m");
  f.snapshots = static_cast<int>(H5GetDoubleAttribute(file, group, "snapshots"));
  f.blocks = static_cast<int>(H5GetDoubleAttribute(file, group, "blocks"));
  f.grid.x0_m = H5GetDoubleAttribute(file, group, "x0_m");
  f.grid.y0_m = H5GetDoubleAttribute(file, group, "y0_m");
  f.grid.dx_m = H5GetDoubleAttribute(file, group, "dx_m");
  f.grid.dy_m = H5GetDoubleAttribute(file, group, "dy_m");
  std::vector<hsize_t> dims;
  const std::vector<double> x = H5ReadDoubles(file, H5Path(group, "x_m"), &dims);
  f.grid.nx = static_cast<int>(x.size());
  const std::vector<double> y = H5ReadDoubles(file, H5Path(group, "y_m"), &dims);
  f.grid.ny = static_cast<int>(y.size());
  for (const FieldEntry& e : kEntries) {
    const std::string path = H5Path(group, e.name);
    std::vector<double> v = H5ReadDoubles(file, path, &dims);
    if (dims.size() != 2 || dims[0] != static_cast<hsize_t>(f.grid.ny) || dims[1] != static_cast<hsize_t>(f.grid.nx))
      throw InputError(path + ": shape does not match [ny, nx] = [" + std::to_string(f.grid.ny) + ", " +
                       std::to_string(f.grid.nx) + "] of " + group + "/y_m and x_m");
    f.*(e.value) = std::move(v);
  }
  return f;
}

}  // namespace hopper::cg
