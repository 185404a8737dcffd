// A sweep: one base scene, the scene keys to vary, the seeds, and the cases that result — read
// from a sweep file (TOML, docs/sweeps.md), validated against the scene parser before any run,
// each case identified by a content hash of its effective, resolved scene.
//
// Sweep file:
//   [sweep]  name, scene (path relative to the sweep file), combine = "cross" | "zip",
//            seeds = [..] or repeats = N (seeds 1..N), duration_s (overrides time.duration_s),
//            allow_unsafe_dt = true (cases may step above the engine's stable bound: each
//            hopper sim gets --allow-unsafe-dt)
//   [vary]   "table.key" = [values]  or  = { start, stop, num }  (linear, both ends included)
//   [[case]] "table.key" = value ...   explicit configurations; crossed with [vary] when both exist
// Configurations: the [vary] combinations (cross: Cartesian product, the first key varying
// slowest; zip: the i-th value of every list together), each crossed with every [[case]];
// cases: every configuration once per seed, in the order configuration-major, seed-minor.
//
// Effective scene of a case: the base scene's TOML with the dotted keys assigned, run.seed set
// to the case's seed and time.duration_s to [sweep] duration_s (when given); parsed with
// sim::ParseScene. Case hash = SHA-256 of the scene's canonical TOML (sim::SceneToToml: every
// key after defaults and derived values, exact; not the scene name, paths, comments, thread count
// or checkpoint interval) plus kEngineVersion: baffle_length_d = 5 and baffle_length_mm = 10 with
// d = 2 mm are the same case.
//
//   hopper::sweep::SweepPlan plan = hopper::sweep::LoadSweep("data_samples/sweeps/quick_width.toml");
//   for (const hopper::sweep::SweepCase& c : plan.cases) use(c.hash, c.scene_text, c.seed);
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "sim/scene/scene.hpp"

namespace hopper::sweep {

// Version of the DEM engine's physics as far as results are concerned. Bump it whenever a change
// to sim/ changes the results of a run with the same scene and seed (contact law, integrator,
// filling, flow counting, Q ± σ_Q): every cached case is then recomputed. Not the git commit,
// which changes with every commit, physics or not. History: dem-2 (2026-12-17) sums each grain's
// force in an order fixed by blocks of grains instead of threads, so results no longer depend
// on the thread count (which is, rightly, not part of the case hash) and differ from dem-1 in
// the last bits, hence in the realisation of a run.
inline constexpr char kEngineVersion[] = "hopperflow-dem-2";

// One assignment of a scene key: "geometry.baffle_length_d" = 5 (value as TOML text).
struct Assignment {
  std::string key;
  std::string value_text;  // as written in TOML (5, 0.12, "auto", true)
  std::string where;       // "sweep.toml:LINE" of the value
};

struct SweepCase {
  int index = 0;                    // position in SweepPlan::cases
  int configuration = 0;            // index in SweepPlan::configurations
  std::vector<Assignment> assignments;
  std::uint64_t seed = 0;
  std::string scene_text;           // effective scene (TOML), written to the case's scene.toml
  sim::Scene scene;                 // parsed and resolved
  std::string hash;                 // 64 hex characters
  bool allow_unsafe_dt = false;     // [sweep] allow_unsafe_dt: run with --allow-unsafe-dt
};

struct SweepPlan {
  std::string path, text;           // the sweep file
  std::string name;                 // [sweep] name (default: file stem)
  std::string scene_path;           // base scene (absolute or relative to the working directory)
  std::string combine;              // "cross" or "zip"
  std::vector<std::uint64_t> seeds;
  std::optional<double> duration_s;
  bool allow_unsafe_dt = false;     // [sweep] allow_unsafe_dt (not part of the case hash: it changes no result)
  std::vector<std::string> keys;    // every key some configuration assigns, in file order (table columns)
  std::vector<std::vector<Assignment>> configurations;
  std::vector<SweepCase> cases;
};

// Reads, expands and validates a sweep file. InputError for any bad sweep key or value, naming
// the sweep file and line: `sweep.toml:LINE: vary."geometry.outlet_mm" = -1: <the scene's message>`.
SweepPlan LoadSweep(const std::string& path);
SweepPlan ParseSweep(const std::string& text, const std::string& path);

// The base scene text with `assignments` applied (dotted keys, tables created as needed), run.seed
// and (when given) time.duration_s set, as TOML text. InputError naming `where` when a key runs
// through a value that is not a table.
std::string EffectiveSceneText(const std::string& base_text, const std::string& base_path,
                               const std::vector<Assignment>& assignments, std::uint64_t seed,
                               std::optional<double> duration_s);

// The scene as far as the results of its run are concerned: the scene without what changes no
// result (its name, the thread count, the checkpoint interval; path, text and locations are not
// serialised anyway) and with the time step as resolved ("auto" and the same dt given as a number
// are one run). Every other scene field, present and future, is part of the key.
sim::Scene CaseKeyScene(const sim::Scene& scene);
// SHA-256 over sim::SceneToToml(CaseKeyScene(scene)) (the seed is in it) and kEngineVersion.
std::string CaseHash(const sim::Scene& scene);

// Cost estimate of a case: grains × steps, steps = (settle_max_s + duration_s) / dt (an upper
// bound: settling usually ends earlier).
struct CaseCost {
  std::int64_t grains = 0;
  std::int64_t steps = 0;
  double particle_steps = 0;
};
CaseCost EstimateCost(const sim::Scene& scene);

}  // namespace hopper::sweep
