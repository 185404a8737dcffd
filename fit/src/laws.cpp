// Names, units and plain-double evaluation of the flow laws (equations in fit/laws.hpp).
#include "fit/laws.hpp"

#include "core/error.hpp"

namespace hopper::fit {

namespace {
const LawInfo kLawInfos[] = {
    {Law::kBeverloo, "Q = C sqrt(g*) (D - k d)^n", {"C", "k", "n"},
     {"grains s^-1 (m s^-2)^-1/2 mm^-n", "1", "1"}, "D_mm", "D_mm", "Q_grains_per_s", "Q_se_grains_per_s",
     "grains/s"},
    {Law::kJanda, "Q = C' sqrt(g*) (1 - alpha1 exp(-R/alpha2)) R^(3/2), R = D/2", {"C'", "alpha1", "alpha2"},
     {"grains s^-1 (m s^-2)^-1/2 mm^-3/2", "1", "mm"}, "D_mm", "D_mm", "Q_grains_per_s", "Q_se_grains_per_s",
     "grains/s"},
    {Law::kWidth, "Q = Q0 (1 + beta1 exp(-W_B/(beta2 d)))", {"Q0", "beta1", "beta2"}, {"y", "1", "1"}, "W_B_mm",
     "W_B_mm", "Q_grains_per_s", "Q_se_grains_per_s", "grains/s"},
    {Law::kVelocity, "v_c = v0 (1 + gamma1 exp(-W_B/(gamma2 d)))", {"v0", "gamma1", "gamma2"}, {"y", "1", "1"},
     "W_B_mm", "W_B_mm", "v_c_mm_per_s", "v_c_se_mm_per_s", "mm/s"},
    {Law::kHeight, "H_Tr = H0 (1 + lambda1 exp(-W_B/(lambda2 d)))", {"H0", "lambda1", "lambda2"},
     {"y", "1", "1"}, "W_B_mm", "W_B_mm", "H_Tr_mm", "H_Tr_se_mm", "mm"},
};
}  // namespace

const char* ToString(Law law) {
  switch (law) {
    case Law::kBeverloo: return "beverloo";
    case Law::kJanda: return "janda";
    case Law::kWidth: return "width";
    case Law::kVelocity: return "velocity";
    case Law::kHeight: return "height";
  }
  return "unknown";
}

bool ParseLaw(std::string_view text, Law* law) {
  for (const LawInfo& info : kLawInfos) {
    if (text == ToString(info.law)) {
      *law = info.law;
      return true;
    }
  }
  return false;
}

const char* LawSpellings() { return "beverloo|janda|width|velocity|height"; }

const LawInfo& GetLawInfo(Law law) {
  for (const LawInfo& info : kLawInfos)
    if (info.law == law) return info;
  HOPPER_CHECK(false) << "unknown law " << static_cast<int>(law);
  return kLawInfos[0];
}

bool EvaluateLaw(Law law, const std::array<double, 3>& p, double x, double grain_mm, double g_star_m_s2, double* y) {
  switch (law) {
    case Law::kBeverloo: return BeverlooResidual::Model(p[0], p[1], p[2], x, grain_mm, g_star_m_s2, y);
    case Law::kJanda: return JandaResidual::Model(p[0], p[1], p[2], x, g_star_m_s2, y);
    case Law::kWidth:
    case Law::kVelocity:
    case Law::kHeight: return SaturatingResidual::Model(p[0], p[1], p[2], x, grain_mm, y);
  }
  return false;
}

ceres::CostFunction* MakeCostFunction(Law law, double x, double grain_mm, double g_star_m_s2, double y, double sigma) {
  switch (law) {
    case Law::kBeverloo:
      return new ceres::AutoDiffCostFunction<BeverlooResidual, 1, 1, 1, 1>(
          new BeverlooResidual(x, grain_mm, g_star_m_s2, y, sigma));
    case Law::kJanda:
      return new ceres::AutoDiffCostFunction<JandaResidual, 1, 1, 1, 1>(new JandaResidual(x, g_star_m_s2, y, sigma));
    case Law::kWidth:
    case Law::kVelocity:
    case Law::kHeight:
      return new ceres::AutoDiffCostFunction<SaturatingResidual, 1, 1, 1, 1>(
          new SaturatingResidual(x, grain_mm, y, sigma));
  }
  return nullptr;
}

}  // namespace hopper::fit
