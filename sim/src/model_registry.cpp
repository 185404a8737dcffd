// The registry of contact models: keyword → law, documentation section and test suite, all
// taken from the laws registered in ContactLaws (model_registry.hpp).
#include "sim/contact/model_registry.hpp"

namespace hopper::sim {

namespace {

template <std::size_t... I>
std::vector<ContactModelInfo> MakeRegistry(std::index_sequence<I...>) {
  return {ContactModelInfo{static_cast<ContactModelKind>(I), std::tuple_element_t<I, ContactLaws>::kKeyword,
                           std::tuple_element_t<I, ContactLaws>::kDescription,
                           std::tuple_element_t<I, ContactLaws>::kDocSection,
                           std::tuple_element_t<I, ContactLaws>::kTestName}...};
}

}  // namespace

const std::vector<ContactModelInfo>& ContactModelRegistry() {
  static const std::vector<ContactModelInfo> kRegistry =
      MakeRegistry(std::make_index_sequence<std::tuple_size_v<ContactLaws>>{});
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

ContactModelKind EffectiveContactModel(ContactModelKind requested, double friction, double wall_friction) {
  return friction == 0.0 && wall_friction == 0.0 ? ContactModelKind::kHertzFrictionless : requested;
}

ContactForce EvaluateContactModel(ContactModelKind kind, const HertzMindlinParams& p, const PairGeometry& g,
                                  double dt_s, double* spring_m) {
  return VisitContactLaw(kind, [&](auto law) { return decltype(law)::Evaluate(p, g, dt_s, spring_m); });
}

}  // namespace hopper::sim
