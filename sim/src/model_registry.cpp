// The registry of contact models: keyword → model, documentation section and test suite.
#include "sim/contact/model_registry.hpp"

namespace hopper::sim {

const std::vector<ContactModelInfo>& ContactModelRegistry() {
  static const std::vector<ContactModelInfo> kRegistry = {
      {ContactModelKind::kHertzMindlin, "hertz_mindlin",
       "Hertz normal + viscous damping from e; Mindlin tangential spring with Cundall-Strack history, Coulomb cap",
       "Contact law", "ContactKernel"},
      {ContactModelKind::kHertzFrictionless, "hertz_frictionless",
       "Hertz normal + viscous damping from e; no tangential force (mu = 0), no rotation", "Contact law",
       "ContactKernel"},
  };
  return kRegistry;
}

const char* ToString(ContactModelKind kind) {
  for (const auto& row : ContactModelRegistry())
    if (row.kind == kind) return row.keyword;
  return "unknown";
}

bool ParseContactModel(std::string_view keyword, ContactModelKind* kind) {
  for (const auto& row : ContactModelRegistry())
    if (keyword == row.keyword) {
      *kind = row.kind;
      return true;
    }
  return false;
}

std::string ContactModelNames() {
  std::string s;
  for (const auto& row : ContactModelRegistry()) {
    if (!s.empty()) s += ", ";
    s += row.keyword;
  }
  return s;
}

ContactForce EvaluateContactModel(ContactModelKind kind, const HertzMindlinParams& p, const PairGeometry& g,
                                  double dt_s, double* spring_m) {
  switch (kind) {
    case ContactModelKind::kHertzMindlin: return HertzMindlinForce(p, g, dt_s, spring_m);
    case ContactModelKind::kHertzFrictionless: return HertzNormalForce(p, g);
  }
  return {};
}

}  // namespace hopper::sim
