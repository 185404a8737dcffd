// The scene: everything a simulation run needs, parsed from one TOML file in one place
// (sim/src/scene/scene.cpp) and converted to SI right there. Every key, its unit, default and
// rule is listed in docs/scene.md.
//
// Two kinds of scene:
//   kind = "hopper"  the quasi-2D hopper of the source study (docs/scene.md): side walls at x = 0 and x = W, two
//                    horizontal baffles at y = H_b of length W_B leaving a central outlet D
//                    (W = D + 2 W_B), filled to a pile height, with periodic re-injection;
//   kind = "grains"  explicit grains (inline [[grain]] tables or a CSV file) in free space or
//                    against explicit wall segments ([[wall]]), to check the contact law on two
//                    or three grains.
//
// Coordinates: x horizontal (0 at the left side wall), y up the inclined plane (0 at the bottom
// of the box); gravity points to −y with magnitude g* = 9.8 sin(inclination) m/s² unless
// gravity_m_s2 is given.
//
//   hopper::sim::Scene scene = hopper::sim::LoadScene("data_samples/scenes/quick.toml");
//   double dt_s = scene.time.step_s;   // resolved ("auto" -> rule of ResolveTimeStep)
//
// Units: SI everywhere in these structs (m, s, kg, Pa, m/s, rad/s).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "cg/coarse_graining.hpp"
#include "core/config.hpp"
#include "core/units.hpp"

namespace hopper::sim {

enum class SceneKind { kHopper, kGrains };

// Upper bound of the simulated time of a run, s (time.duration_s and hopper sim --duration-s).
inline constexpr double kMaxDuration_s = 1e4;
const char* ToString(SceneKind kind);

struct HopperGeometry {
  double outlet_m = 0.018;         // D
  double baffle_length_m = 0.030;  // W_B
  double width_m = 0.078;          // W = D + 2 W_B
  double height_m = 0.450;         // H, height of the side walls
  double baffle_height_m = 0.025;  // H_b, the outlet line is y = H_b
  double fill_height_m = 0.400;    // H_p, target height of the pile top above y = 0
  // Centre and edges of the outlet.
  double OutletLeft_m() const { return baffle_length_m; }
  double OutletRight_m() const { return baffle_length_m + outlet_m; }
  bool operator==(const HopperGeometry&) const = default;
};

struct GrainMaterial {
  double diameter_m = 0.002;         // mean diameter d
  double size_spread = 0.0;          // diameters uniform in d (1 ± size_spread)
  double density_kg_m3 = 7800.0;
  double youngs_modulus_Pa = 1.0e9;
  double poisson_ratio = 0.3;
  double MinDiameter_m() const { return diameter_m * (1.0 - size_spread); }
  double MaxDiameter_m() const { return diameter_m * (1.0 + size_spread); }
  bool operator==(const GrainMaterial&) const = default;
};

struct ContactParams {
  double friction = 0.5;        // μ grain–grain
  double wall_friction = 0.5;   // μ_w grain–wall and grain–baffle
  double restitution = 0.9;     // e (normal, grain–grain and grain–wall)
  double plate_friction = 0.0;  // μ_p against the lower glass plate (0 = off)
  // Regularisation of the plate friction near v = 0: period of the engine's anchor spring in time
  // steps (sim/solver.hpp PlateFriction::spring_period_steps; docs/model.md "Plate friction").
  double plate_spring_period_steps = 50.0;
  bool operator==(const ContactParams&) const = default;
};

struct TimeParams {
  bool step_auto = true;
  double step_s = 0.0;               // resolved time step
  double auto_steps_per_contact = 50;  // "auto": dt = t_c(impact_speed) / auto_steps_per_contact
  double impact_speed_m_s = 1.0;     // expected impact speed of the time-step rule
  double duration_s = 5.0;           // simulated time after filling
  double warmup_min_s = 0.5;         // earliest start of the steady window
  double sample_interval_s = 0.01;   // time series of the cumulative count (bin width)
  double trajectory_interval_s = 0.0;  // 0 = no trajectory file
  double stable_bound_s = 0.0;       // the engine's bound StableTimeStep_s (filled by ResolveTimeStep)
  std::string step_where;            // "file:line" of time.step_s, for messages
  bool operator==(const TimeParams&) const = default;
};

// How the pile is built with the outlet closed (docs/scene.md "[fill]", filling.hpp):
//   kDeposit  (default) fast geometric random sequential deposition (each grain dropped at a
//             random x to its lowest stable resting place on the pile), then settled under the
//             contact law: the disordered poured pile of the source study, cheaply;
//   kPour     grains created at random non-overlapping positions in a band at the top of the
//             box, poured in batches under gravity, then settled (the study's pouring, dynamically);
//   kLattice  a jittered hexagonal lattice, then settled (tests, reproducible old numbers).
enum class FillMethod { kPour, kDeposit, kLattice };
const char* ToString(FillMethod method);

struct FillParams {
  FillMethod method = FillMethod::kDeposit;
  double pour_speed_m_s = 1.0;  // downward speed of a poured grain when it is created
  double pour_band_d = 25.0;    // height of the insertion band below the top of the box, in d
  double pour_fraction = 0.35;  // area fraction of a batch in the insertion band
  double lattice_gap = 0.05;   // gap between lattice sites, as a fraction of the largest d
  double jitter = 0.02;        // random shift of each site, as a fraction of the largest d
  double packing_fraction = 0.82;  // area fraction assumed for the settled pile (sets N)
  double settle_max_s = 1.0;   // upper bound of the settling time with the outlet closed
  double settle_speed_m_s = 0.01;  // settled when the rms grain speed is below this
  std::int64_t grains = 0;     // explicit N (0 = from fill height and packing fraction)
  std::string grains_where;    // "file:line: key" of the key that sets N (fill.grains or
                               // geometry.fill_height_mm), for the messages of the filling
  bool operator==(const FillParams&) const = default;
};

// Where a grain that left re-enters (docs/scene.md "[reinject]", observers.hpp Reinjector):
//   kPeriodic     at the top of the box with its x and velocity (the source study's procedure);
//   kPileSurface  at a random x on the pile surface, with a small downward speed.
enum class ReinjectMode { kPeriodic, kPileSurface };
const char* ToString(ReinjectMode mode);

struct ReinjectParams {
  ReinjectMode mode = ReinjectMode::kPeriodic;
  double below_m = 0.0;             // grains with y < below_m are re-injected
  double speed_m_s = 0.05;          // downward speed given to a re-injected grain
  double interval_s = 1e-3;         // how often the observer looks for grains to re-inject
  bool operator==(const ReinjectParams&) const = default;
};

struct ClogParams {
  double no_flow_s = 1.0;  // no crossing for this long while grains sit above the outlet -> clogged
  bool stop_on_clog = true;
  bool operator==(const ClogParams&) const = default;
};

struct NeighbourParams {
  double skin_d = 0.2;  // neighbour-list skin as a fraction of the largest d
  bool operator==(const NeighbourParams&) const = default;
};

// Coarse-grained fields, outlet profiles and the transition height (docs/coarse_graining.md; [fields] in
// the scene, docs/scene.md), sampled by the FieldSampler observer (fields.hpp). Off unless the
// scene has a [fields] table: then no observer is registered and the run pays nothing.
struct FieldsParams {
  bool enabled = false;
  double interval_s = 0.01;        // time between snapshots
  double start_s = 0.0;            // first snapshot (default: time.warmup_min_s)
  double cell_m = 0.002;           // square cells of the full grid /fields
  cg::KernelType kernel = cg::KernelType::kLucy;
  double width_m = 0.004;          // kernel width (Lucy cutoff c, Gauss w) of /fields
  int block_snapshots = 10;        // snapshots per block for the standard errors
  bool contacts = true;            // contact stress and force in /fields (contacts recorded at snapshots)
  double outlet_band_m = 0.002;    // height of the band above the outlet line (outlet profile)
  double outlet_cell_m = 0.0005;   // cell width along x of the outlet profile
  double outlet_width_m = 0.002;   // 1D kernel width of the outlet profile
  double transition_cell_m = 0.005;  // square cells of the H_Tr grid (5 mm in the source study)
  double transition_fraction = 0.05;  // H_Tr threshold: dV < fraction * max dV
  bool operator==(const FieldsParams&) const = default;
};

// Hexagonal order ψ6 ([order] in the scene, observers.hpp OrderSampler): sampled every
// interval_s while the outlet is open (and once at opening); interval_s = 0 turns it off.
struct OrderParams {
  double interval_s = 0.01;       // default: time.sample_interval_s
  double neighbour_factor = 1.2;  // neighbours: centre distance < factor (r_i + r_j)
  double ordered_above = 0.8;     // a grain is ordered when |ψ6| > this
  bool operator==(const OrderParams&) const = default;
};

struct ExplicitGrain {
  double x_m = 0, y_m = 0, vx_m_s = 0, vy_m_s = 0, omega_rad_s = 0, diameter_m = 0;
  bool operator==(const ExplicitGrain&) const = default;
};
struct WallSegment {
  double x0_m = 0, y0_m = 0, x1_m = 0, y1_m = 0;
  bool operator==(const WallSegment&) const = default;
};

struct Scene {
  std::string path;         // file the scene came from
  std::string text;         // its full text (provenance)
  std::string name;         // [scene] name, for outputs
  SceneKind kind = SceneKind::kHopper;
  HopperGeometry geometry;
  GrainMaterial grains;
  ContactParams contact;
  double inclination_deg = kHopperInclination_deg;
  double gravity_m_s2 = 0.0;  // in-plane gravity g* (from the inclination unless given)
  TimeParams time;
  FillParams fill;
  ReinjectParams reinject;
  ClogParams clog;
  NeighbourParams neighbour;
  FieldsParams fields;
  OrderParams order;
  std::uint64_t seed = 1;
  int threads = 0;  // 0 = OpenMP default
  double checkpoint_interval_s = 600;  // wall seconds between checkpoints of hopper sim (0 = none)
  // kind = "grains" only:
  std::vector<ExplicitGrain> explicit_grains;
  std::vector<WallSegment> walls;
  bool operator==(const Scene&) const = default;
};

// Parses and validates a scene file (InputError "file:line: key = value violates rule").
Scene LoadScene(const std::string& path);
// Same from TOML text; `name` is used in messages.
Scene ParseScene(const std::string& text, const std::string& name);
// Same from a ConfigFile the caller keeps (e.g. to list the keys the parser asked for).
Scene ParseScene(const ConfigFile& file);

// The effective scene as canonical TOML text: every key of docs/scene.md with its value after
// defaults and derived values, in one fixed order of tables and keys, each number in the shortest
// text that the parser reads back to the same double (lengths in the file's mm; W_B in the
// shortest exact one of baffle_length_mm, baffle_length_d and width_mm; g* as
// inclination_deg where that gives it exactly, else as gravity_m_s2; explicit grains, also those
// of a grains_file, as [[grain]] tables; [fields] only when enabled). ParseScene of the text gives
// the same Scene again, bit for bit, but for path, text and the "file:line" locations
// (tests/sim/scene_toml_test.cpp); only the grains of an HDF5 grains_file (in m, not mm) may
// come back an ulp off.
// Same text <=> same scene: the sweep's case key hashes it (sweep/plan.hpp CaseHash).
//   std::string canonical = hopper::sim::SceneToToml(hopper::sim::LoadScene("data_samples/scenes/quick.toml"));
std::string SceneToToml(const Scene& scene);

// Time-step rule. The engine refuses dt above its bound StableTimeStep_s (sim/material.hpp):
// t_c(v)/40, t_c the Hertz contact duration of the two smallest grains meeting at the impact
// speed v, or, for heavy damping (small e), half the damped oscillator's stability limit.
// "auto" takes 40/auto_steps_per_contact of that bound (default 50, i.e. 0.8 of it, t_c/50:
// 1.0e-6 s for the 2 mm steel beads of the source study at v = 1 m/s).
// Sets time.stable_bound_s and, for "auto", time.step_s. Called by ParseScene.
void ResolveTimeStep(Scene* scene);

}  // namespace hopper::sim
