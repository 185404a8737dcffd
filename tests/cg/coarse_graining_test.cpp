// Coarse-grained fields against hand derivations (MercuryCG
// CGParticleParticleUnitTest): mass and area of one grain, momentum-weighted velocity, kinetic
// stress of two counter-moving grains, contact stress of a known contact (integral, trace,
// symmetry, the closed-form line integral at the midpoint), the packing fraction of a
// hexagonal lattice, a prescribed outlet velocity profile, and the block standard errors
// against an independent computation from the raw samples.
#include "cg/coarse_graining.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "cg/kernel.hpp"
#include "core/error.hpp"
#include "core/units.hpp"
#include "test_util.hpp"

namespace hopper::cg {
namespace {

// Midpoint sums of a C^2 kernel with >= 8 cells per cutoff radius integrate to 1 within 1e-4
// (the kernel tests bound the continuous integral to 1e-6).
constexpr double kGridIntegralTolerance = 1e-4;

struct GrainArrays {
  std::vector<double> x, y, vx, vy, r, m;
  void Push(double x_m, double y_m, double vx_m_s, double vy_m_s, double r_m, double m_kg) {
    x.push_back(x_m), y.push_back(y_m), vx.push_back(vx_m_s), vy.push_back(vy_m_s), r.push_back(r_m),
        m.push_back(m_kg);
  }
  Particles View() const { return {x.data(), y.data(), vx.data(), vy.data(), r.data(), m.data(), x.size()}; }
};

struct ContactArrays {
  std::vector<double> x, y, xi, yi, fx, fy, bx, by;
  void Push(double cx, double cy, double xi_m, double yi_m, double fx_N, double fy_N, double bx_m, double by_m) {
    x.push_back(cx), y.push_back(cy), xi.push_back(xi_m), yi.push_back(yi_m), fx.push_back(fx_N), fy.push_back(fy_N),
        bx.push_back(bx_m), by.push_back(by_m);
  }
  Contacts View() const {
    return {x.data(), y.data(), xi.data(), yi.data(), fx.data(), fy.data(), bx.data(), by.data(), x.size()};
  }
};

double Integral(const Fields& f, const std::vector<double>& v) {
  double s = 0;
  for (double a : v) s += a;
  return s * f.grid.dx_m * (f.geometry == Geometry::kX ? 1.0 : f.grid.dy_m);
}

Options SquareGrid(KernelType kernel, double width_m, double size_m, double cell_m) {
  Options o;
  const int n = static_cast<int>(std::lround(size_m / cell_m));
  o.grid = {0.0, 0.0, cell_m, cell_m, n, n};
  o.kernel = kernel;
  o.width_m = width_m;
  return o;
}

class PerKernel : public ::testing::TestWithParam<KernelType> {};

TEST_P(PerKernel, OneGrainAtRestCarriesItsMassAndArea) {
  const double r = 1e-3, m = SphereMass_kg(2e-3, 7800);
  const Options o = SquareGrid(GetParam(), 4e-3, 0.03, 0.25e-3);
  GrainArrays g;
  g.Push(0.01234, 0.01711, 0.0, 0.0, r, m);  // off the cell centres on purpose
  const Fields f = CoarseGrain(o, g.View(), nullptr);
  EXPECT_EQ(f.snapshots, 1);
  EXPECT_NEAR(Integral(f, f.density_kg_m2) / m, 1.0, kGridIntegralTolerance);
  EXPECT_NEAR(Integral(f, f.packing_fraction) / (kPi * r * r), 1.0, kGridIntegralTolerance);
  for (std::size_t c = 0; c < f.grid.cells(); ++c) {
    ASSERT_EQ(f.vx_m_s[c], 0.0);
    ASSERT_EQ(f.vy_m_s[c], 0.0);
    ASSERT_EQ(f.kinetic_stress_yy_N_m[c], 0.0);
    ASSERT_EQ(f.contact_stress_xx_N_m[c], 0.0);
    ASSERT_TRUE(std::isnan(f.density_kg_m2_se[c]));  // one snapshot: no standard error
  }
}

TEST_P(PerKernel, MovingGrainVelocityIsItsOwnAndHasNoKineticStress) {
  const Options o = SquareGrid(GetParam(), 2e-3, 0.01, 0.25e-3);
  GrainArrays g;
  g.Push(0.005, 0.0052, 0.3, -1.2, 1e-3, 3e-5);
  const Fields f = CoarseGrain(o, g.View(), nullptr);
  int covered = 0;
  for (std::size_t c = 0; c < f.grid.cells(); ++c) {
    if (f.density_kg_m2[c] <= 0) continue;
    ++covered;
    ASSERT_NEAR(f.vx_m_s[c], 0.3, 1e-12);
    ASSERT_NEAR(f.vy_m_s[c], -1.2, 1e-12);
    ASSERT_NEAR(f.kinetic_stress_xx_N_m[c], 0.0, 1e-12 * f.density_kg_m2[c]);
    ASSERT_NEAR(f.kinetic_stress_yy_N_m[c], 0.0, 1e-12 * f.density_kg_m2[c]);
  }
  EXPECT_GT(covered, 100);
}

TEST_P(PerKernel, CounterMovingGrainsGiveKineticStressTwoMU2) {
  // Two grains of mass m at one point moving at +u and -u along x: V = 0 and
  // sigma_k,xx = sum m u^2 W = 2 m u^2 W, so its integral is 2 m u^2; xy and yy vanish.
  const double m = 3e-5, u = 0.7;
  const Options o = SquareGrid(GetParam(), 3e-3, 0.02, 0.25e-3);
  GrainArrays g;
  g.Push(0.0101, 0.0098, u, 0.0, 1e-3, m);
  g.Push(0.0101, 0.0098, -u, 0.0, 1e-3, m);
  const Fields f = CoarseGrain(o, g.View(), nullptr);
  EXPECT_NEAR(Integral(f, f.kinetic_stress_xx_N_m) / (2 * m * u * u), 1.0, kGridIntegralTolerance);
  for (std::size_t c = 0; c < f.grid.cells(); ++c) {
    ASSERT_NEAR(f.vx_m_s[c], 0.0, 1e-12);
    ASSERT_NEAR(f.kinetic_stress_xy_N_m[c], 0.0, 1e-15);
    ASSERT_NEAR(f.kinetic_stress_yy_N_m[c], 0.0, 1e-15);
  }
}

TEST_P(PerKernel, ContactStressIntegratesToForceTimesBranch) {
  // Grains i at (12, 10) mm and j at (10.4, 8.8) mm, |b| = 2 mm, a repulsive central force
  // f = 0.5 N along b on i. Integral of sigma = f (x) b; trace f.b = |f||b|; xy = yx.
  const double xi = 0.012, yi = 0.010, bx = 1.6e-3, by = 1.2e-3, fmag = 0.5;
  const double fx = fmag * bx / 2e-3, fy = fmag * by / 2e-3;
  const Options o = SquareGrid(GetParam(), 3e-3, 0.022, 0.25e-3);
  GrainArrays g;
  g.Push(xi, yi, 0, 0, 1e-3, 3e-5);
  g.Push(xi - bx, yi - by, 0, 0, 1e-3, 3e-5);
  ContactArrays k;
  k.Push(xi - 0.5 * bx, yi - 0.5 * by, xi, yi, fx, fy, bx, by);
  const Contacts contacts = k.View();
  const Fields f = CoarseGrain(o, g.View(), &contacts);
  EXPECT_NEAR(Integral(f, f.contact_stress_xx_N_m) / (fx * bx), 1.0, kGridIntegralTolerance);
  EXPECT_NEAR(Integral(f, f.contact_stress_xy_N_m) / (fx * by), 1.0, kGridIntegralTolerance);
  EXPECT_NEAR(Integral(f, f.contact_stress_yx_N_m) / (fy * bx), 1.0, kGridIntegralTolerance);
  EXPECT_NEAR(Integral(f, f.contact_stress_yy_N_m) / (fy * by), 1.0, kGridIntegralTolerance);
  double trace = Integral(f, f.contact_stress_xx_N_m) + Integral(f, f.contact_stress_yy_N_m);
  EXPECT_NEAR(trace / (fmag * 2e-3), 1.0, kGridIntegralTolerance);
  for (std::size_t c = 0; c < f.grid.cells(); ++c) {
    ASSERT_NEAR(f.contact_stress_xy_N_m[c], f.contact_stress_yx_N_m[c], 1e-12 * std::fabs(f.contact_stress_xx_N_m[c]) + 1e-15);
    // Compression is positive.
    ASSERT_GE(f.contact_stress_xx_N_m[c], 0.0);
    // One contact: the mean contact-force magnitude is |f| wherever the contact point is seen.
    if (f.contact_force_N[c] != 0.0) {
      ASSERT_NEAR(f.contact_force_N[c], fmag, 1e-12);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(AllKernels, PerKernel, ::testing::Values(KernelType::kLucy, KernelType::kGauss),
                         [](const auto& info) { return std::string(ToString(info.param)); });

TEST(ContactStress, LucyLineIntegralAtMidpointMatchesClosedForm) {
  // Horizontal branch of length b, f along x, field at the midpoint of the branch:
  // sigma_xx = f b int_0^1 W(|s - 1/2| b) ds = 2 f int_0^{b/2} W(u) du, and for Lucy
  // int_0^a W du = 5/(pi c^2) (a - 2a^3/c^2 + 2a^4/c^3 - 3a^5/(5c^4)).
  const double c = 4e-3, b = 2e-3, fx = 0.8, a = 0.5 * b;
  Options o;
  o.grid = {0.0, 0.0, 0.5e-3, 0.5e-3, 40, 40};
  o.width_m = c;
  const double xm = o.grid.XCentre_m(20), ym = o.grid.YCentre_m(20);  // the midpoint is a cell centre
  ContactArrays k;
  k.Push(xm, ym, xm + a, ym, fx, 0.0, b, 0.0);
  const Contacts contacts = k.View();
  const Fields f = CoarseGrain(o, Particles{}, &contacts);
  const double expected =
      2 * fx * 5.0 / (kPi * c * c) * (a - 2 * a * a * a / (c * c) + 2 * a * a * a * a / (c * c * c) - 0.6 * std::pow(a, 5) / std::pow(c, 4));
  EXPECT_NEAR(f.contact_stress_xx_N_m[f.Index(20, 20)] / expected, 1.0, 1e-9);
  EXPECT_EQ(f.contact_stress_yy_N_m[f.Index(20, 20)], 0.0);
}

TEST(ContactStress, WallContactIntegratesToForceTimesBranch) {
  // A grain resting on a floor at y = 0: centre at (10, 0.99) mm, contact point (10, 0), branch
  // b = r_i - r_contact = (0, 0.99 mm), force (0.1, 2) N on the grain (friction along x).
  const double xi = 0.010, yi = 0.99e-3;
  Options o = SquareGrid(KernelType::kLucy, 3e-3, 0.02, 0.25e-3);
  o.grid.y0_m = -0.01;
  ContactArrays k;
  k.Push(xi, 0.0, xi, yi, 0.1, 2.0, 0.0, yi);
  const Contacts contacts = k.View();
  const Fields f = CoarseGrain(o, Particles{}, &contacts);
  EXPECT_NEAR(Integral(f, f.contact_stress_yy_N_m) / (2.0 * yi), 1.0, kGridIntegralTolerance);
  EXPECT_NEAR(Integral(f, f.contact_stress_xy_N_m) / (0.1 * yi), 1.0, kGridIntegralTolerance);
  EXPECT_NEAR(Integral(f, f.contact_stress_xx_N_m), 0.0, 1e-15);
}

TEST(PackingFraction, HexagonalLatticeOfTouchingDiscsInTheBulk) {
  // Touching discs of diameter d on a triangular lattice: phi = pi / (2 sqrt 3) = 0.9069.
  const double d = 2e-3, r = 1e-3;
  GrainArrays g;
  const double row = d * std::sqrt(3.0) / 2;
  for (int j = 0; j < 40; ++j)
    for (int i = 0; i < 36; ++i) g.Push((i + 0.5 * (j % 2)) * d, j * row, 0, 0, r, 3e-5);
  Options o;
  o.grid = {0.0, 0.0, 1e-3, 1e-3, 70, 68};
  o.width_m = 6e-3;  // Lucy cutoff of three diameters
  const Fields f = CoarseGrain(o, g.View(), nullptr);
  const double expected = kPi / (2 * std::sqrt(3.0));
  // Bulk: cells further than the cutoff from the lattice edges.
  int checked = 0;
  for (int iy = 10; iy < 58; ++iy) {
    for (int ix = 10; ix < 60; ++ix) {
      ASSERT_NEAR(f.packing_fraction[f.Index(ix, iy)], expected, 2e-3 * expected) << ix << "," << iy;
      ++checked;
    }
  }
  EXPECT_GT(checked, 2000);
}

TEST(Velocity, PrescribedOutletProfileIsRecoveredWithinOnePercent) {
  // Tracer grains uniformly spread over the outlet with v_y(x) = -v_c sqrt(1 - (x/R)^2):
  // the coarse-grained (momentum-weighted) v_y matches within 1 % for |x/R| <= 0.7, where the
  // kernel's smoothing bias (second moment 0.089 c^2 per axis times v''/2) stays below 0.25 %
  // and the sampling noise of 200 000 tracers is about 0.15 % per cell.
  const double R = 9e-3, vc = 0.25, xc = 0.039;
  std::mt19937_64 rng(hopper::test::Seed());
  std::uniform_real_distribution<double> ux(xc - R, xc + R), uy(0.0, 0.02);
  GrainArrays g;
  for (int i = 0; i < 200000; ++i) {
    const double x = ux(rng), u = (x - xc) / R;
    g.Push(x, uy(rng), 0.0, -vc * std::sqrt(std::max(0.0, 1 - u * u)), 1e-4, 1e-6);
  }
  Options o;
  o.grid = {xc - 10e-3, 0.0, 0.5e-3, 0.5e-3, 40, 40};
  o.width_m = 1.0e-3;
  const Fields f = CoarseGrain(o, g.View(), nullptr);
  int checked = 0;
  for (int iy = 8; iy < 32; ++iy) {
    for (int ix = 0; ix < o.grid.nx; ++ix) {
      const double u = (o.grid.XCentre_m(ix) - xc) / R;
      if (std::fabs(u) > 0.7) continue;
      const double truth = -vc * std::sqrt(1 - u * u);
      ASSERT_NEAR(f.vy_m_s[f.Index(ix, iy)] / truth, 1.0, 0.01) << "x/R = " << u;
      ASSERT_NEAR(f.vx_m_s[f.Index(ix, iy)], 0.0, 1e-15);
      ++checked;
    }
  }
  EXPECT_GT(checked, 500);
}

TEST(TimeAverage, StandardErrorsMatchTheSampleStatisticsOfSnapshotsAndBlocks) {
  // One grain at a fixed point with a random v_y and radius per snapshot. The density is
  // constant, so V = mean(v_y) and its standard error is sd(v_y)/sqrt(S) exactly (for
  // snapshots) or sd(block means)/sqrt(B) (for blocks); phi's error is that of pi r^2 W.
  std::mt19937_64 rng(hopper::test::Seed() + 1);
  std::normal_distribution<double> nv(-0.1, 0.02), nr(1e-3, 5e-5);
  const int snapshots = 40;
  std::vector<double> vy(snapshots), rr(snapshots);
  for (int k = 0; k < snapshots; ++k) vy[k] = nv(rng), rr[k] = nr(rng);
  auto sample_se = [](const std::vector<double>& v) {
    double mean = 0;
    for (double a : v) mean += a;
    mean /= v.size();
    double ss = 0;
    for (double a : v) ss += (a - mean) * (a - mean);
    return std::sqrt(ss / (v.size() - 1) / v.size());
  };
  for (int block : {1, 4}) {
    Options o = SquareGrid(KernelType::kLucy, 2e-3, 0.01, 0.5e-3);
    o.block_snapshots = block;
    TimeAveragedFields avg(o);
    for (int k = 0; k < snapshots; ++k) {
      GrainArrays g;
      g.Push(0.005, 0.005, 0.0, vy[k], rr[k], 3e-5);
      avg.Add(g.View(), nullptr);
    }
    const Fields f = avg.Result();
    EXPECT_EQ(f.snapshots, snapshots);
    EXPECT_EQ(f.blocks, snapshots / block);
    std::vector<double> vb, ab;
    for (int b = 0; b < snapshots / block; ++b) {
      double sv = 0, sa = 0;
      for (int k = b * block; k < (b + 1) * block; ++k) sv += vy[k], sa += kPi * rr[k] * rr[k];
      vb.push_back(sv / block), ab.push_back(sa / block);
    }
    double mean_v = 0, mean_a = 0;
    for (int k = 0; k < snapshots; ++k) mean_v += vy[k] / snapshots, mean_a += kPi * rr[k] * rr[k] / snapshots;
    const std::size_t c = f.Index(10, 10);  // the cell centre at the grain: (10.5 * 0.5 mm) vs 5 mm
    const Kernel kernel(KernelType::kLucy, 2e-3);
    const double w = kernel.W2(f.grid.XCentre_m(10) - 0.005, f.grid.YCentre_m(10) - 0.005);
    EXPECT_NEAR(f.vy_m_s[c], mean_v, 1e-12);
    EXPECT_NEAR(f.vy_m_s_se[c], sample_se(vb), 1e-9 * sample_se(vb)) << "block " << block;
    EXPECT_NEAR(f.packing_fraction[c], mean_a * w, 1e-9 * mean_a * w);
    EXPECT_NEAR(f.packing_fraction_se[c], sample_se(ab) * w, 1e-6 * sample_se(ab) * w) << "block " << block;
    EXPECT_NEAR(f.density_kg_m2_se[c], 0.0, 1e-6 * f.density_kg_m2[c]);
  }
}

TEST(Geometry, BandProfileAveragesOverTheBandHeight) {
  // X geometry: a grain inside the band [2, 6) mm contributes m W1(x - x_i) / band height, so
  // the integral over x of rho is m / dy; a grain outside contributes nothing.
  Options o;
  o.geometry = Geometry::kX;
  o.grid = {0.0, 2e-3, 0.25e-3, 4e-3, 80, 1};
  o.width_m = 2e-3;
  GrainArrays g;
  g.Push(0.0101, 0.0045, 0.0, -0.2, 1e-3, 3e-5);
  g.Push(0.0101, 0.0065, 0.0, 5.0, 1e-3, 3e-5);  // above the band
  const Fields f = CoarseGrain(o, g.View(), nullptr);
  EXPECT_NEAR(Integral(f, f.density_kg_m2) * 4e-3 / 3e-5, 1.0, kGridIntegralTolerance);
  EXPECT_NEAR(Integral(f, f.packing_fraction) * 4e-3 / (kPi * 1e-6), 1.0, kGridIntegralTolerance);
  for (std::size_t c = 0; c < f.grid.cells(); ++c)
    if (f.density_kg_m2[c] > 0) {
      ASSERT_NEAR(f.vy_m_s[c], -0.2, 1e-12);
    }
}

TEST(Inputs, GrainsFarOutsideTheGridContributeNothing) {
  const Options o = SquareGrid(KernelType::kGauss, 1e-3, 0.01, 1e-3);
  GrainArrays g;
  g.Push(1e12, 0.005, 0, 0, 1e-3, 3e-5);
  g.Push(0.005, -1e15, 0, 0, 1e-3, 3e-5);
  g.Push(-0.0035, 0.005, 0, 0, 1e-3, 3e-5);  // just beyond the cutoff (3 mm) of the left edge
  const Fields f = CoarseGrain(o, g.View(), nullptr);
  for (double rho : f.density_kg_m2) ASSERT_EQ(rho, 0.0);
}

TEST(Options, InvalidOptionsNameTheKeyAndValue) {
  Options o = SquareGrid(KernelType::kLucy, 2e-3, 0.01, 1e-3);
  std::string why;
  EXPECT_TRUE(o.Validate(&why));
  o.width_m = -1.0;
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("cg.width_m = -1 violates width_m > 0"), std::string::npos) << why;
  EXPECT_THROW(TimeAveragedFields{o}, InputError);
  o.width_m = 2e-3;
  o.geometry = Geometry::kX;
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("cg.grid.ny = 10"), std::string::npos) << why;
  o = SquareGrid(KernelType::kLucy, 2e-3, 0.01, 1e-3);
  o.grid.nx = 0;
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("cg.grid.nx = 0 violates nx >= 1"), std::string::npos) << why;
}

TEST(Inputs, NonFiniteGrainIsANumericalErrorAndBadMassAnInputError) {
  const Options o = SquareGrid(KernelType::kLucy, 2e-3, 0.01, 1e-3);
  GrainArrays g;
  g.Push(0.005, std::nan(""), 0, 0, 1e-3, 3e-5);
  TimeAveragedFields avg(o);
  EXPECT_THROW(avg.Add(g.View(), nullptr), NumericalError);
  GrainArrays h;
  h.Push(0.005, 0.005, 0, 0, 1e-3, -1.0);
  try {
    avg.Add(h.View(), nullptr);
    FAIL() << "negative mass accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("mass_kg = -1"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace hopper::cg
