// Outlet profiles, the Janda exponent and the transition height on synthetic fields whose
// answers are known in closed form; the propagated standard errors are checked against the
// spread of repeated noisy realisations (an independent Monte-Carlo estimate).
#include "cg/profiles.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "core/error.hpp"
#include "test_util.hpp"

namespace hopper::cg {
namespace {

// Standard errors from first-order propagation agree with a Monte-Carlo spread of 400
// realisations within its own sampling error (~3.5 %) plus the linearisation error: 20 %.
constexpr double kSeRelativeTolerance = 0.20;

Fields EmptyFields(const Grid& grid, Geometry geometry) {
  Fields f;
  f.grid = grid;
  f.geometry = geometry;
  f.snapshots = 100;
  f.blocks = 100;
  const std::size_t n = grid.cells();
  for (auto* v : {&f.density_kg_m2, &f.density_kg_m2_se, &f.packing_fraction, &f.packing_fraction_se, &f.vx_m_s,
                  &f.vx_m_s_se, &f.vy_m_s, &f.vy_m_s_se, &f.kinetic_stress_xx_N_m, &f.kinetic_stress_xx_N_m_se,
                  &f.kinetic_stress_xy_N_m, &f.kinetic_stress_xy_N_m_se, &f.kinetic_stress_yy_N_m,
                  &f.kinetic_stress_yy_N_m_se, &f.contact_stress_xx_N_m, &f.contact_stress_xx_N_m_se,
                  &f.contact_stress_xy_N_m, &f.contact_stress_xy_N_m_se, &f.contact_stress_yx_N_m,
                  &f.contact_stress_yx_N_m_se, &f.contact_stress_yy_N_m, &f.contact_stress_yy_N_m_se,
                  &f.contact_force_N, &f.contact_force_N_se})
    v->assign(n, 0.0);
  return f;
}

// A band across an 18 mm outlet centred at x_c = 39 mm (a cell centre), 0.5 mm cells, with
// Janda's profiles phi = phi_c (1 - u^2)^(1/nu), v_y = -v_c sqrt(1 - u^2), rho = rho_s phi.
constexpr double kXc = 0.039, kR = 9e-3, kPhiC = 0.82, kNu = 2.4, kVc = 0.3, kRhoSolid = 7800 * 2e-3 * 2.0 / 3.0;

Fields JandaBand(double phi_noise, std::mt19937_64* rng) {
  Grid g{kXc - 10.25e-3, 0.025, 0.5e-3, 3e-3, 41, 1};
  Fields f = EmptyFields(g, Geometry::kX);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (int ix = 0; ix < g.nx; ++ix) {
    const double u = (g.XCentre_m(ix) - kXc) / kR;
    const double s = std::max(0.0, 1 - u * u);
    double phi = kPhiC * std::pow(s, 1.0 / kNu);
    if (phi_noise > 0 && std::fabs(u) <= 1) phi += phi_noise * noise(*rng);
    f.packing_fraction[ix] = phi;
    f.packing_fraction_se[ix] = phi_noise;
    f.density_kg_m2[ix] = kRhoSolid * phi;
    f.density_kg_m2_se[ix] = 0.0;
    f.vy_m_s[ix] = -kVc * std::sqrt(s);
    f.vy_m_s_se[ix] = 0.01;
  }
  return f;
}

TEST(OutletProfile, ExactJandaBandGivesCentreValuesFluxAndNu) {
  const Fields f = JandaBand(0.0, nullptr);
  const OutletProfile p = ExtractOutletProfile(f, kXc, 2 * kR);
  ASSERT_EQ(p.x_m.size(), 37u);  // cells with |x - x_c| <= R: 18 mm / 0.5 mm + 1
  EXPECT_NEAR(p.phi_c, kPhiC, 1e-12);
  EXPECT_NEAR(p.vy_c_m_s, -kVc, 1e-12);
  EXPECT_NEAR(p.y_band_m, 0.0265, 1e-12);
  for (std::size_t k = 0; k < p.x_m.size(); ++k) {
    const double u = (p.x_m[k] - kXc) / kR, s = std::max(0.0, 1 - u * u);
    ASSERT_NEAR(p.x_over_R[k], u, 1e-12);
    ASSERT_NEAR(p.v_over_v_c[k], std::sqrt(s), 1e-12);
    ASSERT_NEAR(p.phi_over_phi_c[k], std::pow(s, 1 / kNu), 1e-12);
    ASSERT_NEAR(p.flux_kg_m_s[k], kRhoSolid * p.phi[k] * p.vy_m_s[k], 1e-12);
    // se(j) = rho se(v) when rho is exact.
    ASSERT_NEAR(p.flux_kg_m_s_se[k], kRhoSolid * p.phi[k] * 0.01, 1e-12);
  }
  const JandaFit fit = FitJanda(p, 0.9);
  ASSERT_TRUE(fit.ok) << fit.message;
  EXPECT_NEAR(fit.nu, kNu, 1e-9);
  EXPECT_NEAR(fit.phi_c, kPhiC, 1e-9);
  EXPECT_NEAR(fit.v_rms_deviation, 0.0, 1e-12);
  EXPECT_EQ(fit.points, 33);  // |u| <= 0.9: 16 cells either side of the centre plus the centre
}

TEST(OutletProfile, NuStandardErrorMatchesTheSpreadOfNoisyRealisations) {
  std::mt19937_64 rng(hopper::test::Seed());
  const int trials = 400;
  double sum = 0, sum2 = 0, sum_se = 0;
  int within = 0;
  for (int t = 0; t < trials; ++t) {
    const Fields f = JandaBand(0.01, &rng);
    const JandaFit fit = FitJanda(ExtractOutletProfile(f, kXc, 2 * kR), 0.9);
    ASSERT_TRUE(fit.ok) << fit.message;
    sum += fit.nu, sum2 += fit.nu * fit.nu, sum_se += fit.nu_se;
    if (std::fabs(fit.nu - kNu) < 2 * fit.nu_se) ++within;
  }
  const double mean = sum / trials, sd = std::sqrt(sum2 / trials - mean * mean), mean_se = sum_se / trials;
  EXPECT_NEAR(mean_se / sd, 1.0, kSeRelativeTolerance) << "reported " << mean_se << " vs spread " << sd;
  EXPECT_NEAR(mean, kNu, 4 * sd / std::sqrt(trials) + 0.02 * kNu) << "bias of the log-linear fit";
  EXPECT_GT(within, 0.90 * trials);  // ~95 % expected within 2 sigma
}

TEST(OutletProfile, OutletOutsideTheGridIsAnInputError) {
  const Fields f = JandaBand(0.0, nullptr);
  EXPECT_THROW(ExtractOutletProfile(f, kXc + 5e-3, 2 * kR), InputError);
  EXPECT_THROW(ExtractOutletProfile(f, kXc, -1.0), InputError);
  EXPECT_THROW(ExtractOutletProfile(f, kXc, 2 * kR, 1), InputError);
}

// Hopper of width 78 mm in 5 mm squares (x0 = 1.5 mm so the centre column is centred on x_c =
// 39 mm), outlet line at 25 mm. Downward speeds: walls V0, centre V0 + A exp(-h/lambda) with h the
// height above the outlet line, so dV = A exp(-h/lambda) and, scanning up from the first row
// (h = 2.5 mm, where dV is largest), H_Tr = 2.5 mm + lambda ln 20.
constexpr double kA = 0.3, kLambda = 0.04, kV0 = 0.02, kOutletY = 0.025, kDy = 5e-3;

Fields ExponentialColumns(double noise_sd, std::mt19937_64* rng) {
  Grid g{1.5e-3, 0.0, 5e-3, kDy, 15, 90};
  Fields f = EmptyFields(g, Geometry::kXY);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (int iy = 0; iy < g.ny; ++iy) {
    const double h = g.YCentre_m(iy) - kOutletY;
    for (int ix = 0; ix < g.nx; ++ix) {
      const double x = g.XCentre_m(ix);
      double v = kV0 + (std::fabs(x - 0.039) < 1e-9 ? kA * std::exp(-h / kLambda) : 0.0);
      if (noise_sd > 0) v += noise_sd * noise(*rng);
      f.vy_m_s[f.Index(ix, iy)] = -v;
      f.vy_m_s_se[f.Index(ix, iy)] = noise_sd;
    }
  }
  return f;
}

TEST(TransitionHeight, ExponentialDecayGivesLambdaLn20) {
  const Fields f = ExponentialColumns(0.0, nullptr);
  const TransitionHeight h = FindTransitionHeight(f, {0.039, 0.0, 0.078, kOutletY, 0.05});
  ASSERT_TRUE(h.ok) << h.message;
  // Linear interpolation of exp(-h/lambda) between rows errs by at most dy^2/(8 lambda) = 0.08 mm.
  EXPECT_NEAR(h.height_m, 2.5e-3 + kLambda * std::log(20.0), kDy * kDy / (8 * kLambda));
  EXPECT_NEAR(h.max_dv_m_s, kA * std::exp(-2.5e-3 / kLambda), 1e-12);
  EXPECT_NEAR(h.resolution_m, kDy / std::sqrt(12.0), 1e-15);
  EXPECT_EQ(h.height_se_m, 0.0);  // exact velocities
  ASSERT_FALSE(h.y_m.empty());
  EXPECT_NEAR(h.y_m.front(), 2.5e-3, 1e-12);
}

TEST(TransitionHeight, StandardErrorMatchesMonteCarloSpread) {
  std::mt19937_64 rng(hopper::test::Seed() + 7);
  const double sigma = 5e-4;
  const TransitionHeight reference = FindTransitionHeight(ExponentialColumns(sigma, &rng), {0.039, 0.0, 0.078, kOutletY});
  ASSERT_TRUE(reference.ok) << reference.message;
  const int trials = 400;
  double sum = 0, sum2 = 0, sum_se = 0;
  for (int t = 0; t < trials; ++t) {
    const TransitionHeight h = FindTransitionHeight(ExponentialColumns(sigma, &rng), {0.039, 0.0, 0.078, kOutletY});
    ASSERT_TRUE(h.ok) << h.message;
    sum += h.height_m, sum2 += h.height_m * h.height_m, sum_se += h.height_se_m;
  }
  const double mean = sum / trials, sd = std::sqrt(sum2 / trials - mean * mean);
  EXPECT_NEAR((sum_se / trials) / sd, 1.0, kSeRelativeTolerance) << "reported " << sum_se / trials << " vs " << sd;
  EXPECT_NEAR(mean, 2.5e-3 + kLambda * std::log(20.0), 3 * sd);
}

TEST(TransitionHeight, RowsWithoutDataAreIgnored) {
  std::mt19937_64 rng(hopper::test::Seed() + 8);
  const double sigma = 5e-4;
  const Fields clean = ExponentialColumns(sigma, &rng);
  const TransitionHeight reference = FindTransitionHeight(clean, {0.039, 0.0, 0.078, kOutletY});
  ASSERT_TRUE(reference.ok) << reference.message;
  ASSERT_TRUE(std::isfinite(reference.height_se_m));
  // Empty cells as the coarse-graining leaves them (v = 0, se = NaN): every row above 300 mm
  // (the space above a pile) and one row at h = 52.5 mm inside the funnel. Counted there, that
  // row's dV = 0 would end the funnel at ~50 mm instead of lambda ln 20 + 2.5 mm = 122 mm.
  Fields f = clean;
  int empty_rows = 0;
  for (int iy = 0; iy < f.grid.ny; ++iy) {
    const double h = f.grid.YCentre_m(iy) - kOutletY;
    if (h < 0) continue;
    if (h > 0.3 || std::fabs(h - 0.0525) < 1e-9) {
      ++empty_rows;
      for (int ix = 0; ix < f.grid.nx; ++ix) {
        f.vy_m_s[f.Index(ix, iy)] = 0.0;
        f.vy_m_s_se[f.Index(ix, iy)] = std::numeric_limits<double>::quiet_NaN();
      }
    }
  }
  ASSERT_GT(empty_rows, 10);
  const TransitionHeight h = FindTransitionHeight(f, {0.039, 0.0, 0.078, kOutletY});
  ASSERT_TRUE(h.ok) << h.message;
  EXPECT_EQ(h.rows_skipped, empty_rows);
  // The crossing lies between the same two rows with data: height and error are unchanged.
  EXPECT_NEAR(h.height_m, reference.height_m, 1e-12);
  EXPECT_NEAR(h.height_se_m, reference.height_se_m, 1e-15);
  EXPECT_GT(h.height_se_m, 0.0);
  EXPECT_EQ(h.y_m.size() + empty_rows, reference.y_m.size());

  // No finite error anywhere (fewer than 2 blocks): all rows with finite velocities, no error.
  Fields no_se = clean;
  for (auto& v : no_se.vy_m_s_se) v = std::numeric_limits<double>::quiet_NaN();
  const TransitionHeight n = FindTransitionHeight(no_se, {0.039, 0.0, 0.078, kOutletY});
  ASSERT_TRUE(n.ok) << n.message;
  EXPECT_NEAR(n.height_m, reference.height_m, 1e-12);
  EXPECT_TRUE(std::isnan(n.height_se_m));
  EXPECT_EQ(n.rows_skipped, 0);
}

TEST(TransitionHeight, NoDecayOrNoSpeedUpIsReportedNotGuessed) {
  Fields f = ExponentialColumns(0.0, nullptr);
  const int centre = 7;  // (39 mm - 1.5 mm) / 5 mm - 0.5
  ASSERT_NEAR(f.grid.XCentre_m(centre), 0.039, 1e-12);
  for (int iy = 0; iy < f.grid.ny; ++iy) f.vy_m_s[f.Index(centre, iy)] = -(kV0 + kA);  // uniform dV
  TransitionHeight h = FindTransitionHeight(f, {0.039, 0.0, 0.078, kOutletY});
  EXPECT_FALSE(h.ok);
  EXPECT_NE(h.message.find("stays above"), std::string::npos) << h.message;
  for (auto& v : f.vy_m_s) v = -kV0;  // plug flow
  h = FindTransitionHeight(f, {0.039, 0.0, 0.078, kOutletY});
  EXPECT_FALSE(h.ok);
  EXPECT_NE(h.message.find("nowhere faster"), std::string::npos) << h.message;
}

}  // namespace
}  // namespace hopper::cg
