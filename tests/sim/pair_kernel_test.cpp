// The two paths of the pair pass against each other (a differential test): the plain loop over
// one pair at a time (PairPass::kScalar) and the SIMD batches of 8 pairs (PairPass::kSimd, the
// default of AVX-512 builds) evaluate the one definition of every registered contact law
// (hertz_mindlin_kernel.hpp) and must agree to rounding. The state is what a hopper pile has:
// dense, damped (e = 0.3), frictional, polydisperse (radii 0.9–1.1 mm, two densities), touching
// four walls, with tangential history built over 400 steps (sticking and sliding contacts) and
// listed pairs that do not touch. From one saved state both paths take one step; the forces and
// torques of every grain, every contact force, the velocities after the step and every tangential
// spring must agree to 1e-12 relative (a contact's scale: its force plus 1 % of the mean contact
// force; a grain's: the sum of the scales of its contacts). Both paths run on every x86-64 machine (std::experimental::simd composes the batch of
// 8 from narrower registers without AVX-512), so the test never skips.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "sim/contact/model_registry.hpp"
#include "sim/material.hpp"
#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

constexpr double kPitch_m = 2e-3;                       // hexagonal lattice, 15 columns, 14 rows
constexpr double kWidth_m = 15 * kPitch_m, kHeight_m = 14 * 0.8660254 * kPitch_m + kPitch_m;

// Grains of radius 0.9–1.1 mm on a hexagonal lattice of pitch 2 mm filling a closed box: about
// half of the neighbours and of the grains next to a wall overlap (by up to 10 % of a radius),
// with random velocities and spins, so that contacts open, close, stick and slide.
World DensePile(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  World w;
  for (int row = 0; row < 14; ++row)
    for (int col = 0; col < 15 - (row % 2); ++col) {
      const double x = (col + 0.5 + 0.5 * (row % 2)) * kPitch_m, y = (0.5 + 0.8660254 * row) * kPitch_m;
      const double r = (0.9 + 0.2 * u(rng)) * 1e-3;
      const double rho = u(rng) < 0.5 ? 7800.0 : 2500.0;
      w.particles.Add(x, y, r, rho, 0.2 * (u(rng) - 0.5), 0.2 * (u(rng) - 0.5), 200.0 * (u(rng) - 0.5));
    }
  w.walls = {{0.0, 0.0, kWidth_m, 0.0}, {0.0, 0.0, 0.0, kHeight_m}, {kWidth_m, 0.0, kWidth_m, kHeight_m},
             {0.0, kHeight_m, kWidth_m, kHeight_m}};
  return w;
}

SolverOptions PileOptions(const ContactModelInfo& law, PairPass pass) {
  SolverOptions o;
  o.contact_model = law.keyword;
  o.grain_material = o.wall_material = {1e8, 0.3};
  o.restitution = o.wall_restitution = 0.3;
  const bool frictionless = law.kind == ContactModelKind::kHertzFrictionless;
  o.friction = frictionless ? 0.0 : 0.5;
  o.wall_friction = frictionless ? 0.0 : 0.4;
  o.gravity_y_m_s2 = -9.8;
  o.time_step_s = 2e-6;
  o.allow_large_time_step = true;  // a fixed step for every law; the bound is checked elsewhere
  o.max_overlap_fraction = 1.0;
  o.domain = {-0.01, kWidth_m + 0.01, -0.01, kHeight_m + 0.01};
  o.pair_pass = pass;
  return o;
}

// |a − b| ≤ tol · scale, with a message naming what differs.
void ExpectClose(double a, double b, double scale, const std::string& what) {
  EXPECT_LE(std::fabs(a - b), 1e-12 * scale) << what << ": " << a << " vs " << b << " (scale " << scale << ")";
}

class EveryLawBothPaths : public ::testing::TestWithParam<ContactModelInfo> {};

TEST_P(EveryLawBothPaths, ForcesTorquesAndSpringsAgreeTo1e12) {
  const ContactModelInfo& law = GetParam();
  // History: 400 steps through the scalar path.
  Solver history(DensePile(test::Seed()), PileOptions(law, PairPass::kScalar));
  for (int k = 0; k < 400; ++k) ASSERT_TRUE(history.Step().ok()) << k;
  const SolverState state = history.SaveState();
  const std::vector<Wall> walls = history.walls();

  Solver scalar(World{state.particles, walls}, PileOptions(law, PairPass::kScalar));
  Solver simd(World{state.particles, walls}, PileOptions(law, PairPass::kSimd));
  scalar.LoadState(state);
  simd.LoadState(state);
  scalar.RequestContacts();
  simd.RequestContacts();
  ASSERT_TRUE(scalar.Step().ok());
  ASSERT_TRUE(simd.Step().ok());

  // The state has what it claims: listed pairs apart, grain and wall contacts, sticking and
  // (with friction) sliding ones.
  const std::vector<ContactRecord>& ca = scalar.contacts();
  const std::vector<ContactRecord>& cb = simd.contacts();
  ASSERT_EQ(ca.size(), cb.size());
  const double mu = PileOptions(law, PairPass::kScalar).friction, mu_w = PileOptions(law, PairPass::kScalar).wall_friction;
  int wall_contacts = 0, sliding = 0, sticking = 0;
  // The scale of a contact force: its magnitude plus 1 % of the mean contact force (in a contact
  // that is opening, the elastic and damping terms nearly cancel and amplify the rounding).
  double mean_force = 0.0;
  for (const ContactRecord& a : ca) mean_force += std::hypot(a.fx_N, a.fy_N) / static_cast<double>(ca.size());
  std::vector<double> force_scale(scalar.particles().size(), 0.0), torque_scale(force_scale.size(), 0.0);
  for (std::size_t c = 0; c < ca.size(); ++c) {
    const ContactRecord& a = ca[c];
    const ContactRecord& b = cb[c];
    ASSERT_EQ(a.i, b.i);
    ASSERT_EQ(a.j, b.j);
    const double f = std::hypot(a.fx_N, a.fy_N);
    const double f_n = a.fx_N * a.nx + a.fy_N * a.ny, f_t = -a.fx_N * a.ny + a.fy_N * a.nx;
    const double limit = (a.is_wall() ? mu_w : mu) * f_n;
    wall_contacts += a.is_wall();
    if (limit > 0.0 && std::fabs(f_t) > (1.0 - 1e-9) * limit) ++sliding;
    if (std::fabs(f_t) > 0.0 && std::fabs(f_t) < 0.9 * limit) ++sticking;
    ExpectClose(a.fx_N, b.fx_N, f + 0.01 * mean_force, "contact " + std::to_string(c) + " fx");
    ExpectClose(a.fy_N, b.fy_N, f + 0.01 * mean_force, "contact " + std::to_string(c) + " fy");
    // Scales of the per-grain sums: the sums of the magnitudes that enter them.
    const double r_i = scalar.particles().radius_m[a.i];
    force_scale[a.i] += f + 0.01 * mean_force;
    torque_scale[a.i] += r_i * (std::fabs(f_t) + 0.01 * mean_force);
    if (!a.is_wall()) {
      force_scale[a.j] += f + 0.01 * mean_force;
      torque_scale[a.j] += scalar.particles().radius_m[a.j] * (std::fabs(f_t) + 0.01 * mean_force);
    }
  }
  const std::size_t listed = state.pair_j.size();
  EXPECT_GT(listed, ca.size() - wall_contacts) << "no listed pair apart";
  EXPECT_GT(wall_contacts, 10);
  EXPECT_GT(ca.size() - wall_contacts, 200u);
  if (law.kind == ContactModelKind::kHertzMindlin) {
    EXPECT_GT(sliding, 10);
    EXPECT_GT(sticking, 10);
  }

  const Particles& pa = scalar.particles();
  const Particles& pb = simd.particles();
  ASSERT_EQ(pa.id, pb.id);
  for (std::size_t i = 0; i < pa.size(); ++i) {
    const std::string g = "grain " + std::to_string(pa.id[i]);
    ExpectClose(pa.fx_N[i], pb.fx_N[i], force_scale[i], g + " fx");
    ExpectClose(pa.fy_N[i], pb.fy_N[i], force_scale[i], g + " fy");
    ExpectClose(pa.torque_N_m[i], pb.torque_N_m[i], torque_scale[i], g + " torque");
    const double dt = PileOptions(law, PairPass::kScalar).time_step_s;
    ExpectClose(pa.vx_m_s[i], pb.vx_m_s[i], std::fabs(pa.vx_m_s[i]) + dt * force_scale[i] * pa.inv_mass[i], g + " vx");
    ExpectClose(pa.omega_rad_s[i], pb.omega_rad_s[i],
                std::fabs(pa.omega_rad_s[i]) + dt * torque_scale[i] * pa.inv_inertia[i], g + " omega");
  }
  const SolverState sa = scalar.SaveState(), sb = simd.SaveState();
  ASSERT_EQ(sa.pair_spring.size(), sb.pair_spring.size());
  int springs = 0;
  for (std::size_t k = 0; k < sa.pair_spring.size(); ++k) {
    springs += sa.pair_spring[k] != 0.0;
    ExpectClose(sa.pair_spring[k], sb.pair_spring[k], std::fabs(sa.pair_spring[k]), "spring of pair " + std::to_string(k));
  }
  if (law.kind == ContactModelKind::kHertzMindlin) EXPECT_GT(springs, 200);
}

INSTANTIATE_TEST_SUITE_P(Registry, EveryLawBothPaths, ::testing::ValuesIn(ContactModelRegistry()),
                         [](const auto& info) { return std::string(info.param.keyword); });

}  // namespace
}  // namespace hopper::sim
