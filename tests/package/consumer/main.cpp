// Uses sim/, sweep/, exp/ and fit/ through the installed package: parses a scene (its derived
// width and time step), expands a sweep over it (its cases and their content hashes), recovers a
// synthetic load-cell flow rate, evaluates the Beverloo law. Prints
// "consumer ok" and exits 0 when each answer is right, else names what is wrong and exits 1.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>

#include "exp/loadcell/flow_rate.hpp"
#include "exp/loadcell/synthetic.hpp"
#include "fit/laws.hpp"
#include "sim/scene/scene.hpp"
#include "sweep/plan.hpp"

int main() {
  using namespace hopper;
  int failures = 0;
  // W = D + 2 W_B: 10 mm + 2 x 5 x 2 mm = 30 mm.
  const sim::Scene scene = sim::ParseScene(
      "[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10.0\nbaffle_length_d = 5.0\n", "consumer.toml");
  if (std::abs(scene.geometry.width_m - 0.030) > 1e-12) {
    std::printf("scene width %.9g m, expected 0.030 m\n", scene.geometry.width_m);
    ++failures;
  }
  if (!(scene.time.step_s > 0)) {
    std::printf("scene time step %.3g s, expected > 0\n", scene.time.step_s);
    ++failures;
  }
  // A sweep of two outlets and two seeds over a scene file: 4 cases, outlet-major, each with its
  // own content hash, the hash of its scene.
  const std::filesystem::path base = std::filesystem::temp_directory_path() / "hopperflow_consumer_base.toml";
  std::ofstream(base) << "[scene]\nkind = \"hopper\"\n[geometry]\noutlet_mm = 10.0\nbaffle_length_d = 5.0\n";
  const sweep::SweepPlan plan = sweep::ParseSweep("[sweep]\nname = \"consumer\"\nscene = \"" + base.string() +
                                                      "\"\nseeds = [1, 2]\n[vary]\n\"geometry.outlet_mm\" = [10, 12]\n",
                                                  "consumer_sweep.toml");
  std::filesystem::remove(base);
  std::set<std::string> hashes;
  for (const sweep::SweepCase& c : plan.cases) {
    hashes.insert(c.hash);
    if (c.hash != sweep::CaseHash(c.scene)) {
      std::printf("sweep case %d: hash %s is not the hash of its scene\n", c.index, c.hash.c_str());
      ++failures;
    }
  }
  if (plan.cases.size() != 4 || hashes.size() != 4 || std::abs(plan.cases[2].scene.geometry.outlet_m - 0.012) > 1e-12) {
    std::printf("sweep: %zu cases with %zu distinct hashes, expected 4 and 4 (the third with a 12 mm outlet)\n",
                plan.cases.size(), hashes.size());
    ++failures;
  }
  // A synthetic log of known slope: the estimate must lie within 4 standard errors of it.
  loadcell::SyntheticLoadcellOptions o;
  o.q_kg_s = 15.6e-3;
  o.seed = 3;
  loadcell::SyntheticLoadcellTruth truth;
  const loadcell::LoadcellLog log = loadcell::GenerateSyntheticLog(o, &truth);
  const loadcell::FlowRateResult r = loadcell::EstimateFlowRate(log, loadcell::FlowRateOptions{});
  if (!(std::abs(r.q_kg_s - o.q_kg_s) < 4 * r.q_se_kg_s)) {
    std::printf("flow rate %.6g +- %.2g kg/s, true %.6g kg/s\n", r.q_kg_s, r.q_se_kg_s, o.q_kg_s);
    ++failures;
  }
  // Beverloo: Q = C sqrt(g*) (D - k d)^n (lab units: D, d in mm, g* in m/s^2); C = 10, k = 1.5, n = 3/2.
  double q = 0;
  const bool ok = fit::EvaluateLaw(fit::Law::kBeverloo, {10.0, 1.5, 1.5}, 18.0, 2.0, 2.536, &q);
  const double expected = 10.0 * std::sqrt(2.536) * std::pow(18.0 - 1.5 * 2.0, 1.5);
  if (!ok || std::abs(q - expected) > 1e-9 * expected) {
    std::printf("Beverloo %.9g grains/s, expected %.9g\n", q, expected);
    ++failures;
  }
  if (failures == 0) std::printf("consumer ok\n");
  return failures == 0 ? 0 : 1;
}
