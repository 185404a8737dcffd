// Kernel normalisation and shape against closed forms: both kernels integrate to 1 in 1D and
// 2D (fine numerical quadrature), vanish at the cutoff, and have the stated central values.
#include "cg/kernel.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "core/units.hpp"

namespace hopper::cg {
namespace {

// Midpoint sums with 4000 steps of a function with compact support that is C^2 (Lucy) or
// smooth up to a small jump at the Gauss truncation: error well below 1e-6.
constexpr double kIntegralTolerance = 1e-6;

double Integral1(const Kernel& k) {
  const int n = 4000;
  const double a = -k.cutoff_m(), h = 2 * k.cutoff_m() / n;
  double s = 0;
  for (int i = 0; i < n; ++i) s += k.W1(a + (i + 0.5) * h) * h;
  return s;
}

// 2D integral in polar coordinates: int_0^c 2 pi r W(r) dr.
double Integral2(const Kernel& k) {
  const int n = 4000;
  const double h = k.cutoff_m() / n;
  double s = 0;
  for (int i = 0; i < n; ++i) {
    const double r = (i + 0.5) * h;
    s += 2 * kPi * r * k.W2(r * 0.6, r * 0.8) * h;  // direction (0.6, 0.8): isotropy is used too
  }
  return s;
}

class KernelTest : public ::testing::TestWithParam<KernelType> {};

TEST_P(KernelTest, IntegratesToOneIn1DAnd2D) {
  for (double width : {1e-3, 4e-3, 0.05}) {
    const Kernel k(GetParam(), width);
    EXPECT_NEAR(Integral1(k), 1.0, kIntegralTolerance) << ToString(GetParam()) << " width " << width;
    EXPECT_NEAR(Integral2(k), 1.0, kIntegralTolerance) << ToString(GetParam()) << " width " << width;
  }
}

TEST_P(KernelTest, ZeroAtAndBeyondCutoffAndIsotropic) {
  const Kernel k(GetParam(), 2e-3);
  const double c = k.cutoff_m();
  EXPECT_EQ(k.W2(c, 0), 0.0);
  EXPECT_EQ(k.W2(0, -1.01 * c), 0.0);
  EXPECT_EQ(k.W1(c), 0.0);
  EXPECT_EQ(k.W1(-2 * c), 0.0);
  EXPECT_DOUBLE_EQ(k.W2(0.3 * c, 0.4 * c), k.W2(-0.5 * c, 0.0));
  EXPECT_DOUBLE_EQ(k.W1(0.3 * c), k.W1(-0.3 * c));
  EXPECT_GT(k.W2(0.0, 0.0), k.W2(0.1 * c, 0.0));
}

INSTANTIATE_TEST_SUITE_P(AllKernels, KernelTest, ::testing::Values(KernelType::kLucy, KernelType::kGauss),
                         [](const auto& info) { return std::string(ToString(info.param)); });

TEST(Kernel, CentralValuesMatchClosedForms) {
  const double c = 3e-3;
  const Kernel lucy(KernelType::kLucy, c);
  EXPECT_NEAR(lucy.W2(0, 0), 5.0 / (kPi * c * c), 1e-9 / (c * c));
  EXPECT_NEAR(lucy.W1(0), 5.0 / (4.0 * c), 1e-9 / c);
  // Lucy at q = 1/2: (1 + 3/2)(1/2)^3 = 5/16.
  EXPECT_NEAR(lucy.W2(0.5 * c, 0), 5.0 / (kPi * c * c) * 5.0 / 16.0, 1e-9 / (c * c));
  EXPECT_EQ(lucy.cutoff_m(), c);

  const double w = 1e-3;
  const Kernel gauss(KernelType::kGauss, w);
  EXPECT_EQ(gauss.cutoff_m(), 3 * w);
  const double norm2 = 1.0 / (2 * kPi * w * w * (1 - std::exp(-4.5)));
  EXPECT_NEAR(gauss.W2(w, 0), norm2 * std::exp(-0.5), 1e-9 * norm2);
}

TEST(Kernel, ParseAndPrintAreInverse) {
  for (KernelType t : {KernelType::kLucy, KernelType::kGauss}) {
    KernelType back;
    ASSERT_TRUE(ParseKernelType(ToString(t), &back));
    EXPECT_EQ(back, t);
  }
  KernelType k;
  EXPECT_FALSE(ParseKernelType("Lucy ", &k));
  EXPECT_FALSE(ParseKernelType("heaviside", &k));
  for (Geometry g : {Geometry::kXY, Geometry::kX}) {
    Geometry back;
    ASSERT_TRUE(ParseGeometry(ToString(g), &back));
    EXPECT_EQ(back, g);
  }
  Geometry g;
  EXPECT_FALSE(ParseGeometry("o", &g));
}

}  // namespace
}  // namespace hopper::cg
