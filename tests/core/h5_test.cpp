// HDF5 output is read back with the plain HDF5 C API (not through our helpers), and carries
// provenance attributes.
#include "core/h5.hpp"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <filesystem>

#include "core/error.hpp"
#include "core/output.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

std::string ReadStringAttrPlain(hid_t file, const char* name) {
  hid_t attr = H5Aopen_by_name(file, "/", name, H5P_DEFAULT, H5P_DEFAULT);
  EXPECT_GE(attr, 0) << name;
  hid_t type = H5Aget_type(attr);
  std::string value(H5Tget_size(type), '\0');
  H5Aread(attr, type, value.data());
  H5Tclose(type);
  H5Aclose(attr);
  value.resize(std::strlen(value.c_str()));
  return value;
}

TEST(H5, OutputHasProvenanceAndDataReadablePlainly) {
  test::ScratchDir dir("h5_provenance");
  const std::string path = dir / "result.h5";
  Provenance p = MakeProvenance();
  p.config_text = "[geometry]\noutlet_mm = 18\n";
  p.seed = 42;
  {
    AtomicOutput out(path, false);
    H5File f = H5File::Create(out.temp_path());
    WriteProvenance(f.id(), p);
    H5WriteDoubles(f.id(), "/results/Q_grains_per_s", {1.0, 2.0, 3.0, 4.0, 5.0, 6.0}, {2, 3}, "1/s");
    H5Appendable series(f.id(), "/series/count", {2});
    const double row1[2] = {0.1, 1}, row2[2] = {0.2, 5};
    series.Append(row1);
    series.Append(row2);
    f.Close();
    EXPECT_FALSE(std::filesystem::exists(path));  // not visible before Commit
    out.Commit();
  }
  ASSERT_TRUE(std::filesystem::exists(path));

  hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  // The config text in the dataset /provenance/config (no 64 kB attribute limit), read plainly.
  EXPECT_EQ(ReadStringAttrPlain(file, "config"), "26 bytes in the dataset /provenance/config");
  {
    const hid_t ds = H5Dopen2(file, "/provenance/config", H5P_DEFAULT);
    ASSERT_GE(ds, 0);
    const hid_t type = H5Dget_type(ds);
    std::string text(H5Tget_size(type), '\0');
    H5Dread(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, text.data());
    H5Tclose(type);
    H5Dclose(ds);
    EXPECT_EQ(text, p.config_text);
  }
  EXPECT_EQ(ReadStringAttrPlain(file, "version"), HopperVersion());
  EXPECT_EQ(ReadStringAttrPlain(file, "git_commit"), HopperGitCommit());
  EXPECT_FALSE(ReadStringAttrPlain(file, "library_hdf5").empty());
  EXPECT_FALSE(ReadStringAttrPlain(file, "library_ceres").empty());
  EXPECT_FALSE(ReadStringAttrPlain(file, "library_opencv").empty());
  std::int64_t seed = 0;
  hid_t sa = H5Aopen_by_name(file, "/", "seed", H5P_DEFAULT, H5P_DEFAULT);
  H5Aread(sa, H5T_NATIVE_INT64, &seed);
  H5Aclose(sa);
  EXPECT_EQ(seed, 42);

  hid_t ds = H5Dopen2(file, "/results/Q_grains_per_s", H5P_DEFAULT);
  ASSERT_GE(ds, 0);
  hid_t space = H5Dget_space(ds);
  hsize_t dims[2];
  ASSERT_EQ(H5Sget_simple_extent_ndims(space), 2);
  H5Sget_simple_extent_dims(space, dims, nullptr);
  EXPECT_EQ(dims[0], 2u);
  EXPECT_EQ(dims[1], 3u);
  double values[6];
  H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values);
  EXPECT_DOUBLE_EQ(values[5], 6.0);
  H5Sclose(space);
  H5Dclose(ds);

  hid_t sds = H5Dopen2(file, "/series/count", H5P_DEFAULT);
  hid_t sspace = H5Dget_space(sds);
  H5Sget_simple_extent_dims(sspace, dims, nullptr);
  EXPECT_EQ(dims[0], 2u);
  double series_values[4];
  H5Dread(sds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, series_values);
  EXPECT_DOUBLE_EQ(series_values[3], 5.0);
  H5Sclose(sspace);
  H5Dclose(sds);
  H5Fclose(file);

  // And through the helpers.
  H5File f = H5File::OpenRead(path);
  EXPECT_EQ(H5GetStringAttribute(f.id(), "/results/Q_grains_per_s", "unit"), "1/s");
  std::vector<hsize_t> d;
  EXPECT_EQ(H5ReadDoubles(f.id(), "/results/Q_grains_per_s", &d).size(), 6u);
}

TEST(H5, OpenReadRejectsNonHdf5) {
  test::ScratchDir dir("h5_bad");
  const std::string path = dir / "not.h5";
  WriteTextAtomic(path, "hello\n", false);
  EXPECT_THROW(H5File::OpenRead(path), InputError);
  EXPECT_THROW(H5File::OpenRead(dir / "missing.h5"), InputError);
}

}  // namespace
}  // namespace hopper
