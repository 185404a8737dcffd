// Throughput of the DEM solver on one hopper scene: grains × steps per second of wall time and of
// CPU time, measured on the scene's own hopper filled on a touching hexagonal lattice (no
// settling: settling a large pile would cost more than the measurement), outlet open, with the
// flow observers of a real run (outlet counter, re-injection). `warmup_steps` untimed steps let
// the pile close its gaps and start to discharge; then `steps` timed steps. Used by `hopper bench`
// (docs/performance.md) and by `hopper sweep --dry-run` to turn grain-steps into seconds on the
// machine it runs on.
//
//   hopper::apps::Throughput t = hopper::apps::MeasureThroughput(scene, /*threads=*/1, 300, 300);
//   double cpu_s = grain_steps / t.particle_steps_per_cpu_s;
#pragma once

#include <cstdint>
#include <string>

#include "sim/scene/scene.hpp"

namespace hopper::apps {

struct Throughput {
  std::int64_t grains = 0;
  int threads = 1;
  std::int64_t steps = 0, warmup_steps = 0;
  double dt_s = 0.0;
  double wall_s = 0.0;                   // timed steps only, s
  double cpu_s = 0.0;                    // user + system CPU of the process during the timed steps, s
  double particle_steps_per_s = 0.0;     // grains × steps / wall_s
  double particle_steps_per_cpu_s = 0.0; // grains × steps / cpu_s: less sensitive to a loaded machine
  double contacts_per_grain = 0.0;       // at the end of the timed steps
  std::int64_t neighbour_rebuilds = 0;
};

// Throws NumericalError when the solver stops during the measurement (`label` names it).
Throughput MeasureThroughput(const sim::Scene& scene, int threads, std::int64_t warmup_steps, std::int64_t steps,
                             const std::string& label);

}  // namespace hopper::apps
