// HDF5 round trip of coarse-grained fields: written by WriteFields, read back once with the
// plain HDF5 C API (shape, values, unit attributes, grid axes) and once with ReadFields.
#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <cstring>
#include <random>

#include "cg/coarse_graining.hpp"
#include "core/error.hpp"
#include "core/h5.hpp"
#include "test_h5_util.hpp"
#include "test_util.hpp"

namespace hopper::cg {
namespace {

Fields SomeFields() {
  // Real coarse-grained fields of a few random grains over 3 snapshots (so the errors exist).
  Options o;
  o.grid = {0.001, -0.002, 1e-3, 2e-3, 7, 5};
  o.width_m = 3e-3;
  TimeAveragedFields avg(o);
  std::mt19937_64 rng(hopper::test::Seed());
  std::uniform_real_distribution<double> ux(0.001, 0.008), uy(-0.002, 0.008), uv(-1, 1);
  for (int s = 0; s < 3; ++s) {
    std::vector<double> x(20), y(20), vx(20), vy(20), r(20, 1e-3), m(20, 3e-5);
    for (int i = 0; i < 20; ++i) x[i] = ux(rng), y[i] = uy(rng), vx[i] = uv(rng), vy[i] = uv(rng);
    avg.Add({x.data(), y.data(), vx.data(), vy.data(), r.data(), m.data(), 20}, nullptr);
  }
  return avg.Result();
}

std::string UnitPlain(hid_t file, const std::string& path) {
  hid_t attr = H5Aopen_by_name(file, path.c_str(), "unit", H5P_DEFAULT, H5P_DEFAULT);
  EXPECT_GE(attr, 0) << path;
  hid_t type = H5Aget_type(attr);
  std::string value;
  if (H5Tis_variable_str(type) > 0) {
    char* s = nullptr;
    H5Aread(attr, type, &s);
    value = s;
    H5free_memory(s);
  } else {
    value.assign(H5Tget_size(type), '\0');
    H5Aread(attr, type, value.data());
    value.resize(std::strlen(value.c_str()));
  }
  H5Tclose(type);
  H5Aclose(attr);
  return value;
}

void ExpectSame(const std::vector<double>& a, const std::vector<double>& b, const char* name) {
  ASSERT_EQ(a.size(), b.size()) << name;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::isnan(a[i])) {
      ASSERT_TRUE(std::isnan(b[i])) << name << "[" << i << "]";
    } else {
      ASSERT_EQ(a[i], b[i]) << name << "[" << i << "]";
    }
  }
}

TEST(FieldsIo, PlainHdf5SeesShapesUnitsAndValues) {
  test::ScratchDir dir("cg_fields_io");
  const Fields f = SomeFields();
  {
    H5File file = H5File::Create(dir / "fields.h5");
    WriteFields(file.id(), "/fields/steady", f);
  }
  hid_t file = H5Fopen((dir / "fields.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  std::vector<hsize_t> dims;
  const std::vector<double> vy = test::ReadPlainDoubles(file, "/fields/steady/vy_m_s", &dims);
  ASSERT_EQ(dims, (std::vector<hsize_t>{5, 7}));
  ExpectSame(vy, f.vy_m_s, "vy_m_s");
  EXPECT_EQ(UnitPlain(file, "/fields/steady/vy_m_s"), "m/s");
  EXPECT_EQ(UnitPlain(file, "/fields/steady/packing_fraction_se"), "1");
  EXPECT_EQ(UnitPlain(file, "/fields/steady/contact_stress_xy_N_m"), "N/m");
  EXPECT_EQ(UnitPlain(file, "/fields/steady/density_kg_m2"), "kg/m^2");
  const std::vector<double> x = test::ReadPlainDoubles(file, "/fields/steady/x_m", &dims);
  ASSERT_EQ(dims, (std::vector<hsize_t>{7}));
  EXPECT_DOUBLE_EQ(x[0], 0.0015);
  EXPECT_DOUBLE_EQ(x[6], 0.0075);
  const std::vector<double> y = test::ReadPlainDoubles(file, "/fields/steady/y_m", &dims);
  ASSERT_EQ(dims, (std::vector<hsize_t>{5}));
  EXPECT_DOUBLE_EQ(y[0], -0.001);
  EXPECT_EQ(UnitPlain(file, "/fields/steady/y_m"), "m");
  H5Fclose(file);
}

TEST(FieldsIo, ReadFieldsReturnsWhatWasWritten) {
  test::ScratchDir dir("cg_fields_roundtrip");
  Fields f = SomeFields();
  f.kernel = KernelType::kGauss;
  {
    H5File file = H5File::Create(dir / "fields.h5");
    WriteFields(file.id(), "/fields", f);
  }
  H5File file = H5File::OpenRead(dir / "fields.h5");
  const Fields g = ReadFields(file.id(), "/fields");
  EXPECT_EQ(g.grid.nx, f.grid.nx);
  EXPECT_EQ(g.grid.ny, f.grid.ny);
  EXPECT_EQ(g.grid.x0_m, f.grid.x0_m);
  EXPECT_EQ(g.grid.dy_m, f.grid.dy_m);
  EXPECT_EQ(g.kernel, KernelType::kGauss);
  EXPECT_EQ(g.geometry, f.geometry);
  EXPECT_EQ(g.width_m, f.width_m);
  EXPECT_EQ(g.snapshots, 3);
  EXPECT_EQ(g.blocks, 3);
  ExpectSame(g.packing_fraction, f.packing_fraction, "packing_fraction");
  ExpectSame(g.vx_m_s_se, f.vx_m_s_se, "vx_m_s_se");
  ExpectSame(g.kinetic_stress_xy_N_m, f.kinetic_stress_xy_N_m, "kinetic_stress_xy_N_m");
  ExpectSame(g.contact_force_N_se, f.contact_force_N_se, "contact_force_N_se");
  EXPECT_THROW(ReadFields(file.id(), "/nothing"), InputError);
}

}  // namespace
}  // namespace hopper::cg
