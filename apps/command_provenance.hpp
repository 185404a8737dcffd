// The provenance of what one hopper command writes (core/provenance.hpp): the toolkit version,
// git commit, creation time, library versions and the command line (MakeProvenance), with the
// input configuration the command ran on and its seed. Every subcommand makes the preamble of its
// outputs from it — the "# hopperflow VERSION (commit C)", created_utc, command, config and seed
// lines of a CSV file (ToCsvComments), the "provenance" object of a JSON file (ToJson), the root
// attributes of an HDF5 file (WriteProvenance) — so they read alike whichever command wrote them.
//
//   const Provenance p = CommandProvenance(scene.path, scene.text, scene.seed);
//   const Provenance q = CommandProvenance(o.seed);   // a generator without an input file
#pragma once

#include <cstdint>
#include <string>

#include "core/provenance.hpp"

namespace hopper::apps {

inline Provenance CommandProvenance(const std::string& config_path, const std::string& config_text, std::uint64_t seed = 0) {
  Provenance p = MakeProvenance();
  p.command = CommandLine();
  p.config_path = config_path;
  p.config_text = config_text;
  p.seed = seed;
  return p;
}

inline Provenance CommandProvenance(std::uint64_t seed) { return CommandProvenance("", "", seed); }

}  // namespace hopper::apps
