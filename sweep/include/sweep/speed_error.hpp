// Speed against error of the engine's settings (docs/speed-vs-error.md): a study of one scene
// built as a sweep (a reference at the scene's settings with time.step_s = "auto", the engine's
// reference step t_c/50, plus one-factor-at-a-time variations of the time step dt, the
// neighbour-list skin and Young's modulus E), each setting run with N seeds, and its analysis.
//
// Per setting (its repeats are its seeds; the per-configuration rule of sweep/tables.hpp):
//   Q ± se                 se = max(sd/√n, √(Σσ_i²)/n), grains/s
//   r = ΔQ/Q_ref = Q/Q_ref − 1,   σ_r = (Q/Q_ref) √((se/Q)² + (se_ref/Q_ref)²)
//   c = mean over repeats of CPU-s per simulated second (CPU of the whole hopper sim process,
//       filling included, over the simulated flow time), σ_c = sd/√n (NaN for n = 1); cases
//       started more than once (resumed after an interruption) are left out of c
//   c / c_ref ± (c/c_ref) √((σ_c/c)² + (σ_ref/c_ref)²)
//   verdict, tolerance τ = 1 %:  |r| + 2σ_r < τ  -> "keeps |dQ/Q| < 1 %"
//                                |r| − 2σ_r > τ  -> "dQ/Q beyond 1 %"
//                                otherwise       -> "not resolved"
// E variations keep time.step_s = "auto" (dt = t_c(E)/50 grows as E falls: that is the saving a
// softer E buys); dt above the engine's stable bound runs with --allow-unsafe-dt.
//
//   hopper::sweep::StudyOptions so;  so.scene_path = "data_samples/scenes/quick.toml";  so.repeats = 3;
//   hopper::sweep::StudyPlan sp = hopper::sweep::PlanSpeedErrorStudy(so);
//   hopper::sweep::SweepPlan plan = hopper::sweep::ParseSweep(sp.sweep_text, "out/study/study.toml");
//   ... RunLocal(plan, ...) ...
//   auto settings = hopper::sweep::StudySettings(plan);
//   auto result = hopper::sweep::AnalyseSpeedError(plan, settings, ReadCaseRows(plan, cache), ReadCaseTimings(plan, cache));
#pragma once

#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/output.hpp"
#include "core/provenance.hpp"
#include "sim/scene/scene.hpp"
#include "sweep/plan.hpp"
#include "sweep/tables.hpp"

namespace hopper::sweep {

inline constexpr double kSpeedErrorTolerance = 0.01;  // |ΔQ/Q| the verdict is about
inline constexpr char kSpeedErrorKind[] = "hopper speed-error study";

struct StudyOptions {
  std::string scene_path;
  // nullopt: the defaults (dt = 2 and 3 x the reference step; skin 0.1 and 0.5 d; E x 0.5 and
  // x 0.25 of the scene's); an empty list: that factor is not varied.
  std::optional<std::vector<double>> dt_s, skin_d, youngs_Pa;
  int repeats = 3;                    // seeds 1 .. repeats
  std::optional<double> duration_s;   // time.duration_s of every case (default: the scene's)
  bool Validate(std::string* why) const;
};

struct StudyPlan {
  std::string sweep_text;             // the sweep file of the study (TOML)
  double reference_dt_s = 0, stable_bound_s = 0;
  std::vector<std::string> skipped;   // values left out (equal to the reference's)
};
// InputError (naming the option and value) for a bad value; the scene's own errors as they are.
StudyPlan PlanSpeedErrorStudy(const StudyOptions& options);

struct StudySetting {
  int configuration = 0;              // index in SweepPlan::configurations
  std::string name;                   // "reference", "dt = 2.04e-06 s", "skin = 0.1 d", "E = 5e+07 Pa"
  std::string factor;                 // "reference", "dt", "skin", "E"
  double dt_s = 0, stable_bound_s = 0, skin_d = 0, youngs_Pa = 0;  // of the resolved scene
  double dt_over_bound() const { return dt_s / stable_bound_s; }
};
// The settings of a study's plan, from each configuration's assignments and resolved scene.
// InputError when the plan has no reference (a configuration with only time.step_s = "auto").
std::vector<StudySetting> StudySettings(const SweepPlan& plan);

struct CaseTiming {
  double cpu_s = NAN;        // CPU of the hopper sim process (exit.json), s
  double wall_s = NAN;       // wall of filling + flow (results.json), s
  double simulated_s = NAN;  // simulated flow time (results.json), s
  bool whole = true;         // one start only (runs.log): a resumed case's times are not one run's; left out of the cost
};
std::vector<CaseTiming> ReadCaseTimings(const SweepPlan& plan, const std::string& cache_dir);

struct SettingResult {
  StudySetting setting;
  ConfigurationRow q;                          // Q statistics over the repeats (grains/s)
  double dq_rel = NAN, dq_rel_se = NAN;        // ΔQ/Q_ref and its standard error (fractions)
  std::string cost_basis;                      // "cpu" or "wall" (when a case has no CPU time)
  int cost_n = 0;                              // repeats with a timing
  double cost_s_per_s = NAN, cost_se_s_per_s = NAN;  // CPU (or wall) s per simulated s
  double cost_rel = NAN, cost_rel_se = NAN;    // cost / reference cost
  std::string verdict;
};
struct StudyResult {
  std::vector<SettingResult> settings;         // settings[0] is the reference
  double tolerance = kSpeedErrorTolerance;
};
StudyResult AnalyseSpeedError(const SweepPlan& plan, const std::vector<StudySetting>& settings, const std::vector<CaseRow>& rows,
                              const std::vector<CaseTiming>& timings, double tolerance = kSpeedErrorTolerance);

// The verdict of one ΔQ/Q ± σ (the rule above); "no valid repeat" for a NaN.
std::string SpeedErrorVerdict(double dq_rel, double dq_rel_se, double tolerance);

// Outputs (docs/speed-vs-error.md "hopper study speed-error"): DIR/speed_error.csv (one row per
// setting, units in the headers), DIR/speed_error.json (every number with its error, the cases,
// the scene, machine and provenance) and DIR/table.md (the Markdown table hopper report shows).
CsvTable SpeedErrorCsv(const StudyResult& result, const Provenance& provenance);
nlohmann::json SpeedErrorJson(const SweepPlan& plan, const StudyResult& result, const std::vector<CaseRow>& rows,
                              const std::vector<CaseTiming>& timings, const Provenance& provenance);
std::string SpeedErrorMarkdown(const SweepPlan& plan, const StudyResult& result);

// What a study predicts for a run: the setting of `study` (speed_error.json) that the scene's
// settings match (dt / stable bound, skin and E / the study's E, each within 3 %), when the scene
// is near the study's (same kind; D/d, W_B/d, fill height/d, grain d, restitution, friction and
// g* each within 25 %). `applies` false with the reason otherwise.
struct ErrorPrediction {
  bool applies = false;
  std::string text;  // one line for hopper sim's summary
  double distance = INFINITY;  // max |ln ratio| of the scene descriptors (for choosing the nearest study)
};
ErrorPrediction PredictSpeedError(const sim::Scene& scene, const nlohmann::json& study);

}  // namespace hopper::sweep
