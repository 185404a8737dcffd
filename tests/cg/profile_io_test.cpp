// From grains to the stored outlet profile: tracers drawn with a Janda packing profile
// phi ~ (1 - (x/R)^2)^(1/nu) and velocity -v_c sqrt(1 - (x/R)^2) are coarse-grained in a band
// (X geometry), the profile extracted and fitted (nu recovered), written to HDF5 and read back
// with the plain HDF5 C API; the JSON summaries carry units in their keys.
#include "cg/profile_io.hpp"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <random>

#include "cg/coarse_graining.hpp"
#include "core/h5.hpp"
#include "core/units.hpp"
#include "test_util.hpp"

namespace hopper::cg {
namespace {

constexpr double kXc = 0.039, kR = 9e-3, kNu = 2.5, kVc = 0.3;

struct Pipeline {
  Fields fields;
  OutletProfile profile;
  JandaFit fit;
};

Pipeline RunPipeline() {
  // Rejection sampling of x from (1 - u^2)^(1/nu) on |u| < 1, y uniform in the band [25, 29) mm.
  std::mt19937_64 rng(hopper::test::Seed());
  std::uniform_real_distribution<double> uu(-1.0, 1.0), accept(0.0, 1.0), uy(0.025, 0.029);
  std::vector<double> x, y, vx, vy, r, m;
  while (x.size() < 200000) {
    const double u = uu(rng);
    if (accept(rng) > std::pow(1 - u * u, 1 / kNu)) continue;
    x.push_back(kXc + u * kR), y.push_back(uy(rng)), vx.push_back(0.0), vy.push_back(-kVc * std::sqrt(1 - u * u));
    r.push_back(1e-5), m.push_back(1e-9);
  }
  Options o;
  o.geometry = Geometry::kX;
  o.grid = {kXc - 10e-3, 0.025, 0.25e-3, 4e-3, 80, 1};
  o.width_m = 0.5e-3;
  Pipeline p;
  p.fields = CoarseGrain(o, {x.data(), y.data(), vx.data(), vy.data(), r.data(), m.data(), x.size()}, nullptr);
  p.profile = ExtractOutletProfile(p.fields, kXc, 2 * kR);
  p.fit = FitJanda(p.profile, 0.8);
  return p;
}

TEST(ProfilePipeline, TracersWithAJandaProfileGiveBackNuAndTheVelocityShape) {
  const Pipeline p = RunPipeline();
  ASSERT_TRUE(p.fit.ok) << p.fit.message;
  // One snapshot: no standard errors, so the unweighted fit estimates se(nu) from the scatter
  // (Poisson noise of 200 000 tracers). Kernel smoothing (c = R/18) biases nu by < 2 %.
  EXPECT_NEAR(p.fit.nu, kNu, 3 * p.fit.nu_se + 0.02 * kNu) << "se " << p.fit.nu_se;
  RecordProperty("nu", std::to_string(p.fit.nu) + " +- " + std::to_string(p.fit.nu_se));
  EXPECT_GT(p.fit.nu_se, 0.0);
  EXPECT_LT(p.fit.v_rms_deviation, 0.01);
  EXPECT_TRUE(std::isnan(p.fit.chi2_per_dof));
}

TEST(ProfileIo, Hdf5LayoutIsReadableWithThePlainApiAndJsonHasUnits) {
  const Pipeline p = RunPipeline();
  const TransitionHeight h = [] {
    TransitionHeight t;
    t.ok = true;
    t.height_m = 0.12;
    t.height_se_m = 0.004;
    t.resolution_m = 5e-3 / std::sqrt(12.0);
    t.max_dv_m_s = 0.3;
    t.y_m = {0.0025, 0.0075};
    t.dv_m_s = {0.3, 0.2};
    t.dv_m_s_se = {0.01, 0.01};
    return t;
  }();
  test::ScratchDir dir("cg_profile_io");
  {
    H5File file = H5File::Create(dir / "profile.h5");
    WriteOutletProfile(file.id(), "/outlet_profile", p.profile, &p.fit);
    WriteTransitionHeight(file.id(), "/transition_height", h);
  }
  hid_t file = H5Fopen((dir / "profile.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  hid_t d = H5Dopen2(file, "/outlet_profile/v_over_v_c", H5P_DEFAULT);
  ASSERT_GE(d, 0);
  hid_t space = H5Dget_space(d);
  hsize_t n = 0;
  H5Sget_simple_extent_dims(space, &n, nullptr);
  ASSERT_EQ(n, p.profile.v_over_v_c.size());
  std::vector<double> v(n);
  H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
  for (std::size_t k = 0; k < n; ++k) ASSERT_EQ(v[k], p.profile.v_over_v_c[k]);
  H5Sclose(space);
  H5Dclose(d);
  double nu = 0;
  hid_t a = H5Aopen_by_name(file, "/outlet_profile", "janda_nu", H5P_DEFAULT, H5P_DEFAULT);
  ASSERT_GE(a, 0);
  H5Aread(a, H5T_NATIVE_DOUBLE, &nu);
  H5Aclose(a);
  EXPECT_EQ(nu, p.fit.nu);
  double height = 0;
  a = H5Aopen_by_name(file, "/transition_height", "height_m", H5P_DEFAULT, H5P_DEFAULT);
  ASSERT_GE(a, 0);
  H5Aread(a, H5T_NATIVE_DOUBLE, &height);
  H5Aclose(a);
  EXPECT_EQ(height, 0.12);
  H5Fclose(file);
  H5File reread = H5File::OpenRead(dir / "profile.h5");
  EXPECT_EQ(H5GetStringAttribute(reread.id(), "/outlet_profile/flux_kg_m_s", "unit"), "kg/(m s)");

  const nlohmann::json jh = ToJson(h);
  EXPECT_DOUBLE_EQ(jh["H_Tr_mm"].get<double>(), 120.0);
  EXPECT_DOUBLE_EQ(jh["H_Tr_se_mm"].get<double>(), 4.0);
  const nlohmann::json jp = ToJson(p.profile);
  EXPECT_DOUBLE_EQ(jp["R_mm"].get<double>(), 9.0);
  EXPECT_TRUE(jp["phi_c_se"].is_null());  // one snapshot: no standard error
  const nlohmann::json jf = ToJson(p.fit);
  EXPECT_EQ(jf["nu"].get<double>(), p.fit.nu);
  EXPECT_TRUE(jf["chi2_per_dof"].is_null());
}

}  // namespace
}  // namespace hopper::cg
