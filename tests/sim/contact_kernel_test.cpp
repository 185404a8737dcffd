// Contact kernels and material helpers against closed forms: Hertz force at a
// given overlap, mixing rules, the Mindlin stick→slip transition at |F_t| = μ F_n with the
// Cundall–Strack spring rewrite, the restitution mapping, the Hertz contact time and the
// time-step rule; plus the registry loop (every model documented and tested) and the generic
// checks over every registered model (zero force at zero overlap, finite outputs, symmetry).
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include "core/units.hpp"
#include "sim/contact/hertz_mindlin_kernel.hpp"
#include "sim/contact/model_registry.hpp"
#include "sim/material.hpp"
#include "sim/solver.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

constexpr double kE = 1.0e9, kNu = 0.3;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(ContactKernel, MixingRulesMatchHandFormulas) {
  const Material steel{200e9, 0.29}, glass{63e9, 0.22};
  const HertzMindlinParams p = FromMaterials(steel, glass, 0.9, 0.4);
  const double e_star = 1.0 / ((1 - 0.29 * 0.29) / 200e9 + (1 - 0.22 * 0.22) / 63e9);
  const double g_star = 1.0 / (2 * (2 - 0.29) * (1 + 0.29) / 200e9 + 2 * (2 - 0.22) * (1 + 0.22) / 63e9);
  EXPECT_NEAR(p.e_star_Pa / e_star, 1.0, 1e-14);
  EXPECT_NEAR(p.g_star_Pa / g_star, 1.0, 1e-14);
  EXPECT_DOUBLE_EQ(p.mu, 0.4);
  // same material: E* = E / (2 (1 − ν²)), G* = E / (4 (2 − ν)(1 + ν))
  const HertzMindlinParams q = FromMaterial(kE, kNu, 1.0, 0.5);
  EXPECT_NEAR(q.e_star_Pa, kE / (2 * (1 - kNu * kNu)), 1e-6);
  EXPECT_NEAR(q.g_star_Pa, kE / (4 * (2 - kNu) * (1 + kNu)), 1e-6);
  EXPECT_EQ(q.beta, 0.0);  // e = 1: no damping
}

TEST(ContactKernel, HertzForceAtGivenOverlapMatchesClosedForm) {
  const HertzMindlinParams p = FromMaterial(kE, kNu, 1.0, 0.5);
  const double e_star = kE / (2 * (1 - kNu * kNu)), r_star = 0.5e-3;
  for (double overlap : {1e-9, 1e-7, 3e-6, 2e-5}) {
    const double expected = 4.0 / 3.0 * e_star * std::sqrt(r_star) * std::pow(overlap, 1.5);
    PairGeometry g{overlap, 0.0, 0.0, r_star, 1.6e-5};
    EXPECT_NEAR(HertzNormalForce(p, g).f_n_N / expected, 1.0, 1e-13) << overlap;
    double spring = 0.0;
    EXPECT_NEAR(HertzMindlinForce(p, g, 1e-6, &spring).f_n_N / expected, 1.0, 1e-13) << overlap;
    EXPECT_NEAR(HertzElasticForce_N(e_star, r_star, overlap) / expected, 1.0, 1e-13);
  }
}

TEST(ContactKernel, DampingIsLinearInNormalVelocityAndClampedAtZero) {
  const HertzMindlinParams p = FromMaterial(kE, kNu, 0.5, 0.5, RestitutionMapping::kLinearSpring);
  const double r_star = 0.5e-3, m_star = 1.6e-5, overlap = 1e-6;
  const double s_n = 2 * p.e_star_Pa * std::sqrt(r_star * overlap);
  const double gamma_n = -2 * std::sqrt(5.0 / 6.0) * std::log(0.5) / std::sqrt(std::pow(std::log(0.5), 2) + kPi * kPi) *
                         std::sqrt(s_n * m_star);
  const double elastic = 2.0 / 3.0 * s_n * overlap;
  const PairGeometry approaching{overlap, 0.01, 0.0, r_star, m_star};
  EXPECT_NEAR(HertzNormalForce(p, approaching).f_n_N, elastic + gamma_n * 0.01, 1e-12 * elastic);
  // separating fast: the damping would pull; the force is clamped at zero (no cohesion)
  const PairGeometry separating{overlap, -100.0, 0.0, r_star, m_star};
  EXPECT_EQ(HertzNormalForce(p, separating).f_n_N, 0.0);
}

// Constant overlap, no damping (e = 1), constant tangential velocity: the spring grows as v_t t
// and F_t = −S_t v_t t until |F_t| reaches μ F_n; from then on |F_t| = μ F_n exactly and the stored
// spring holds exactly that force (S_t δ_t = −F_t, Cundall–Strack).
TEST(ContactKernel, StickToSlipTransitionAtCoulombLimit) {
  const double mu = 0.3;
  const HertzMindlinParams p = FromMaterial(kE, kNu, 1.0, mu);
  const double r_star = 0.5e-3, overlap = 2e-6, v_t = 1e-3, dt = 1e-7;
  const double s_t = 8 * p.g_star_Pa * std::sqrt(r_star * overlap);
  const double f_n = 4.0 / 3.0 * p.e_star_Pa * std::sqrt(r_star) * std::pow(overlap, 1.5);
  const PairGeometry g{overlap, 0.0, v_t, r_star, 1.6e-5};
  // number of steps before the trial force exceeds μ F_n
  const int stick_steps = static_cast<int>(std::floor(mu * f_n / (s_t * v_t * dt)));
  ASSERT_GT(stick_steps, 20);
  double spring = 0.0;
  for (int k = 1; k <= stick_steps + 20; ++k) {
    const ContactForce f = HertzMindlinForce(p, g, dt, &spring);
    if (k <= stick_steps) {
      EXPECT_FALSE(f.sliding) << k;
      EXPECT_NEAR(f.f_t_N, -s_t * v_t * dt * k, 1e-9 * mu * f_n) << k;
    } else {
      EXPECT_TRUE(f.sliding) << k;
      EXPECT_NEAR(f.f_t_N, -mu * f_n, 1e-12 * mu * f_n) << k;
      EXPECT_NEAR(s_t * spring, mu * f_n, 1e-12 * mu * f_n) << k;
    }
  }
  // Reversing the motion un-loads the spring elastically at once (no jump): one step back
  // reduces |F_t| by exactly S_t v_t dt.
  const PairGeometry back{overlap, 0.0, -v_t, r_star, 1.6e-5};
  const ContactForce f = HertzMindlinForce(p, back, dt, &spring);
  EXPECT_FALSE(f.sliding);
  EXPECT_NEAR(f.f_t_N, -mu * f_n + s_t * v_t * dt, 1e-9 * mu * f_n);
  // contact ends: spring forgotten
  const PairGeometry apart{-1e-7, 0.0, v_t, r_star, 1.6e-5};
  EXPECT_EQ(HertzMindlinForce(p, apart, dt, &spring).f_t_N, 0.0);
  EXPECT_EQ(spring, 0.0);
}

TEST(ContactKernel, HertzExactRestitutionMappingInvertsTheOde) {
  for (double e : {0.1, 0.3, 0.6, 0.9, 0.99}) {
    const double beta = HertzBetaForRestitution(e);
    EXPECT_NEAR(HertzRestitutionOfBeta(beta), e, 1e-8) << e;
    // the linear-spring formula under-damps Hertz: it rebounds with more than e
    EXPECT_GT(HertzRestitutionOfBeta(DampingBeta(e, RestitutionMapping::kLinearSpring)), e) << e;
    EXPECT_LT(beta, DampingBeta(e, RestitutionMapping::kLinearSpring)) << e;
  }
  EXPECT_EQ(HertzRestitutionOfBeta(0.0), 1.0);
  EXPECT_EQ(HertzBetaForRestitution(1.0), 0.0);
}

// Johnson (1985) §11.4: t_c = 2.9432 (15 m* / (16 E* sqrt(R*)))^{2/5} v^{-1/5}.
TEST(ContactKernel, HertzContactTimeAndTimeStepRule) {
  const HertzMindlinParams p = FromMaterial(kE, kNu, 0.9, 0.5);
  const double r = 1e-3, m = SphereMass_kg(2e-3, 7800.0), v = 1.0;
  const double e_star = kE / (2 * (1 - kNu * kNu));
  const double t_c = 2.9432 * std::pow(15 * (m / 2) / (16 * e_star * std::sqrt(r / 2)), 0.4) * std::pow(v, -0.2);
  EXPECT_NEAR(HertzContactTime_s(p, r / 2, m / 2, v) / t_c, 1.0, 1e-12);
  EXPECT_NEAR(StableTimeStep_s(p, nullptr, r, m, v, true), t_c / kStepsPerContact, 1e-18);
  // the source study's dt = 1e-6 s for its beads is inside the bound, 2e-6 s is not
  EXPECT_GT(StableTimeStep_s(p, nullptr, r, m, v, true), 1e-6);
  EXPECT_LT(StableTimeStep_s(p, nullptr, r, m, v, true), 2e-6);
}

// Registry loop: every row parses back, is documented in docs/model.md and names
// a test suite that exists in tests/sim/.
TEST(ContactModelRegistry, EveryRowIsDocumentedAndTested) {
  const std::string doc = ReadFile(test::SourceDir() + "/docs/model.md");
  ASSERT_FALSE(doc.empty()) << "docs/model.md not found under " << test::SourceDir();
  std::string sources;
  for (const char* f : {"contact_kernel_test.cpp", "collision_test.cpp"})
    sources += ReadFile(test::SourceDir() + "/tests/sim/" + f);
  ASSERT_FALSE(ContactModelRegistry().empty());
  for (const ContactModelInfo& row : ContactModelRegistry()) {
    ContactModelKind kind;
    ASSERT_TRUE(ParseContactModel(row.keyword, &kind)) << row.keyword;
    EXPECT_EQ(kind, row.kind);
    EXPECT_STREQ(ToString(kind), row.keyword);
    EXPECT_NE(doc.find(std::string("## ") + row.doc_section), std::string::npos) << row.doc_section;
    EXPECT_NE(doc.find(std::string("`") + row.keyword + "`"), std::string::npos) << row.keyword;
    EXPECT_NE(sources.find(std::string("(") + row.test_name + ","), std::string::npos) << row.test_name;
    EXPECT_NE(ContactModelNames().find(row.keyword), std::string::npos);
  }
  ContactModelKind kind;
  EXPECT_FALSE(ParseContactModel("hooke", &kind));
}

// Generic checks over every registered model.
class EveryContactModel : public ::testing::TestWithParam<ContactModelInfo> {};

TEST_P(EveryContactModel, ZeroForceAtZeroOverlapAndFiniteOutputs) {
  const ContactModelInfo& row = GetParam();
  const HertzMindlinParams p = FromMaterial(kE, kNu, 0.5, row.kind == ContactModelKind::kHertzFrictionless ? 0 : 0.5);
  std::mt19937_64 rng(test::Seed());
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 1000; ++k) {
    double spring = 1e-6 * u(rng);
    const PairGeometry touching{1e-5 * (1.0 + u(rng)) + 1e-12, 2.0 * u(rng), 2.0 * u(rng), 5e-4, 1.6e-5};
    const ContactForce f = EvaluateContactModel(row.kind, p, touching, 1e-6, &spring);
    EXPECT_TRUE(std::isfinite(f.f_n_N) && std::isfinite(f.f_t_N) && std::isfinite(spring));
    EXPECT_GE(f.f_n_N, 0.0);
    EXPECT_LE(std::fabs(f.f_t_N), p.mu * f.f_n_N * (1 + 1e-12));
    for (double overlap : {0.0, -1e-9, -1e-4}) {
      double s = 1e-6;
      const PairGeometry apart{overlap, u(rng), u(rng), 5e-4, 1.6e-5};
      const ContactForce z = EvaluateContactModel(row.kind, p, apart, 1e-6, &s);
      EXPECT_EQ(z.f_n_N, 0.0);
      EXPECT_EQ(z.f_t_N, 0.0);
    }
  }
}

// F_ij = −F_ji and τ_i / r_i = τ_j / r_j for two touching grains of different size with random
// velocities and spins, through the solver's own force loop.
TEST_P(EveryContactModel, NewtonsThirdLawInTheSolver) {
  const ContactModelInfo& row = GetParam();
  std::mt19937_64 rng(test::Seed());
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    World w;
    const double ra = 1e-3, rb = 0.7e-3, gap = (ra + rb) * (1 - 0.01 * (1 + u(rng)));
    const double angle = kPi * u(rng);
    w.particles.Add(0.0, 0.0, ra, 7800, 0.1 * u(rng), 0.1 * u(rng), 50 * u(rng));
    w.particles.Add(gap * std::cos(angle), gap * std::sin(angle), rb, 2500, 0.1 * u(rng), 0.1 * u(rng), 50 * u(rng));
    SolverOptions o;
    o.contact_model = row.keyword;
    if (row.kind == ContactModelKind::kHertzFrictionless) o.friction = o.wall_friction = 0.0;
    o.restitution = 0.5;
    o.max_overlap_fraction = 0.5;
    o.time_step_s = 1e-7;
    Solver s(std::move(w), o);
    s.Start();
    const Particles& p = s.particles();
    EXPECT_GT(std::hypot(p.fx_N[0], p.fy_N[0]), 0.0);
    EXPECT_EQ(p.fx_N[0], -p.fx_N[1]);
    EXPECT_EQ(p.fy_N[0], -p.fy_N[1]);
    EXPECT_NEAR(p.torque_N_m[0] / p.radius_m[0], p.torque_N_m[1] / p.radius_m[1],
                1e-12 * std::fabs(p.torque_N_m[0] / p.radius_m[0]) + 1e-300);
    EXPECT_TRUE(std::isfinite(p.torque_N_m[0]));
  }
}

INSTANTIATE_TEST_SUITE_P(Registry, EveryContactModel, ::testing::ValuesIn(ContactModelRegistry()),
                         [](const ::testing::TestParamInfo<ContactModelInfo>& info) {
                           return std::string(info.param.keyword);
                         });

}  // namespace
}  // namespace hopper::sim
