// The one registry of contact models (like LAMMPS gran_sub_mod_register.cpp): it maps the
// configuration keyword to the law, its documentation and the test that checks it.
//
// Adding a law: define it once in hertz_mindlin_kernel.hpp (a struct with its keyword,
// description, doc section, test suite, kTangential and a templated Evaluate; see the two there),
// then register it here: one enumerator in ContactModelKind and the struct at the same position
// in ContactLaws. The keyword table, the parser, the solver's force passes (scalar and SIMD) and
// EvaluateContactModel all follow from that list; document it under its doc section in
// docs/model.md and add its analytic test (docs/model.md "Adding a contact law").
//
//   hopper::sim::ContactModelKind kind;
//   if (!hopper::sim::ParseContactModel("hertz_mindlin", &kind)) ... // error lists ContactModelNames()
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <tuple>
#include <utility>
#include <vector>

#include "sim/contact/hertz_mindlin_kernel.hpp"

namespace hopper::sim {

enum class ContactModelKind {
  kHertzMindlin,        // Hertz + damping normal, Mindlin spring + Cundall–Strack history + Coulomb
  kHertzFrictionless,   // Hertz + damping normal only (μ = 0: no tangential force, no rotation)
};
// The law of each ContactModelKind, in the same order.
using ContactLaws = std::tuple<HertzMindlinLaw, HertzFrictionlessLaw>;

struct ContactModelInfo {
  ContactModelKind kind;
  const char* keyword;      // configuration spelling
  const char* description;  // one line
  const char* doc_section;  // heading in docs/model.md
  const char* test_name;    // the GoogleTest suite that checks it against closed forms
};

const std::vector<ContactModelInfo>& ContactModelRegistry();
const char* ToString(ContactModelKind kind);
bool ParseContactModel(std::string_view keyword, ContactModelKind* kind);
// "hertz_mindlin, hertz_frictionless" for error messages.
std::string ContactModelNames();

// The law a run evaluates: the requested one, except that a run without any friction
// (friction = wall_friction = 0) evaluates hertz_frictionless (the same forces without the
// tangential work: no tangential force, no rotation, no history). The one place that decides it.
ContactModelKind EffectiveContactModel(ContactModelKind requested, double friction, double wall_friction);

// Calls f(Law{}) with the law registered for `kind` and returns its result.
template <typename F, std::size_t I = 0>
decltype(auto) VisitContactLaw(ContactModelKind kind, F&& f) {
  if constexpr (I + 1 < std::tuple_size_v<ContactLaws>) {
    if (static_cast<std::size_t>(kind) != I) return VisitContactLaw<F, I + 1>(kind, std::forward<F>(f));
  }
  return f(std::tuple_element_t<I, ContactLaws>{});
}

// One contact through the model's law (a non-hot helper for tests and tools; the solver
// instantiates its passes per law instead).
ContactForce EvaluateContactModel(ContactModelKind kind, const HertzMindlinParams& p, const PairGeometry& g,
                                  double dt_s, double* spring_m);

}  // namespace hopper::sim
