// Throughput of the DEM solver on one hopper scene; see throughput.hpp.
#include "throughput.hpp"

#include <fmt/format.h>

#include <chrono>
#include <utility>
#include <vector>

#include "core/error.hpp"
#include "core/machine.hpp"
#include "sim/scene/filling.hpp"
#include "sim/scene/observers.hpp"
#include "sim/scene/run.hpp"
#include "sim/solver.hpp"

namespace hopper::apps {

Throughput MeasureThroughput(const sim::Scene& scene_in, int threads, std::int64_t warmup_steps, std::int64_t steps,
                             const std::string& label) {
  sim::Scene scene = scene_in;
  // Touching hexagonal lattice (φ = 0.907): every grain has up to six contacts as soon as
  // gravity compresses the pile, i.e. at least as many as in the dense flow.
  scene.fill.lattice_gap = 0.0;
  scene.fill.jitter = 0.0;
  sim::CheckTimeStep(scene, false);
  const sim::SolverOptions options = sim::MakeSolverOptions(scene, threads, false);
  sim::FillReport fill;
  sim::World world = sim::FillHopper(scene, options, &fill, /*skip_settling=*/true);
  Throughput t;
  t.grains = static_cast<std::int64_t>(world.particles.size());
  t.threads = threads;
  t.steps = steps;
  t.warmup_steps = warmup_steps;
  t.dt_s = options.time_step_s;
  sim::Solver solver(std::move(world), options);
  sim::FlowCounter counter(scene, options.time_step_s);
  sim::Reinjector reinjector(scene, options.time_step_s);
  solver.AddObserver(&counter);
  solver.AddObserver(&reinjector);
  sim::StepStatus status = solver.Run(warmup_steps);
  if (!status.ok()) throw NumericalError(fmt::format("throughput of {}: warm-up: {}", label, status.message));
  const auto start = std::chrono::steady_clock::now();
  const double cpu_start = ProcessCpuSeconds();
  status = solver.Run(steps);
  t.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  t.cpu_s = ProcessCpuSeconds() - cpu_start;
  if (!status.ok()) throw NumericalError(fmt::format("throughput of {}: {}", label, status.message));
  const double work = static_cast<double>(t.grains) * static_cast<double>(steps);
  t.particle_steps_per_s = t.wall_s > 0 ? work / t.wall_s : 0.0;
  t.particle_steps_per_cpu_s = t.cpu_s > 0 ? work / t.cpu_s : 0.0;
  const std::vector<int> contacts = solver.ContactsPerGrain();
  double sum = 0;
  for (int k : contacts) sum += k;
  t.contacts_per_grain = contacts.empty() ? 0.0 : sum / static_cast<double>(contacts.size());
  t.neighbour_rebuilds = solver.rebuild_count();
  return t;
}

}  // namespace hopper::apps
