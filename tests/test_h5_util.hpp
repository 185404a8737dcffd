// Reading HDF5 in the tests with the plain HDF5 C API, independently of core/h5.hpp, so that a
// test of what the project writes does not read it back with the project's own reader.
#pragma once

#include <gtest/gtest.h>
#include <hdf5.h>

#include <string>
#include <vector>

namespace hopper::test {

// A whole dataset of doubles; its dimensions in *dims (a failed test if it cannot be opened).
inline std::vector<double> ReadPlainDoubles(hid_t file, const std::string& path, std::vector<hsize_t>* dims) {
  const hid_t ds = H5Dopen2(file, path.c_str(), H5P_DEFAULT);
  EXPECT_GE(ds, 0) << path;
  const hid_t space = H5Dget_space(ds);
  const int rank = H5Sget_simple_extent_ndims(space);
  dims->assign(rank > 0 ? rank : 0, 0);
  if (rank > 0) H5Sget_simple_extent_dims(space, dims->data(), nullptr);
  hsize_t n = 1;
  for (hsize_t d : *dims) n *= d;
  std::vector<double> v(n);
  H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
  H5Sclose(space);
  H5Dclose(ds);
  return v;
}

}  // namespace hopper::test
