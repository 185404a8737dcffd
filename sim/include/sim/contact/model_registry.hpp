// The one registry of contact models (like LAMMPS gran_sub_mod_register.cpp): it
// maps the configuration keyword to the model, its documentation and the test that checks it.
// Adding a model means one kernel (hertz_mindlin_kernel.hpp), one row here and one analytic test.
//
//   hopper::sim::ContactModelKind kind;
//   if (!hopper::sim::ParseContactModel("hertz_mindlin", &kind)) ... // error lists ContactModelNames()
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "sim/contact/hertz_mindlin_kernel.hpp"

namespace hopper::sim {

enum class ContactModelKind {
  kHertzMindlin,        // Hertz + damping normal, Mindlin spring + Cundall–Strack history + Coulomb
  kHertzFrictionless,   // Hertz + damping normal only (μ = 0: no tangential force, no rotation)
};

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
// One contact through the model's kernel (a non-hot helper for tests and tools; the solver
// instantiates its loop per model instead).
ContactForce EvaluateContactModel(ContactModelKind kind, const HertzMindlinParams& p, const PairGeometry& g,
                                  double dt_s, double* spring_m);

}  // namespace hopper::sim
