// Running the cases of a sweep: each case is a child process `hopper sim` of the same binary
// (`EXE sim CASE/scene.toml --out CASE --threads T --quiet`), its stdout and stderr captured to
// CASE/sim.log, into the run cache CACHE/<case hash>/ (docs/sweeps.md "Cache").
//
// A case is complete when CASE/results.json exists and holds a status (hopper sim writes it last,
// atomically); complete cases are never run again. Every start appends a line to CASE/runs.log;
// every end writes CASE/exit.json (exit status or signal, the reason, wall and CPU time), so a failed case
// is recorded and the sweep goes on. A lock file CASE/.lock (flock) keeps two sweeps sharing a
// cache from running the same case at once.
//
// SIGINT/SIGTERM (InstallInterruptHandlers): running children get the same signal, are waited
// for, and RunLocal/RunCase return with InterruptSignal() != 0; complete cases stay in the cache.
//
//   hopper::sweep::InstallInterruptHandlers();
//   hopper::sweep::RunnerOptions opt;  opt.cache_dir = "out/sweep/cases";  opt.jobs = 2;
//   std::vector<hopper::sweep::CaseRun> runs = hopper::sweep::RunLocal(plan, plan_indices, opt, nullptr);
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "sweep/plan.hpp"

namespace hopper::sweep {

struct RunnerOptions {
  std::string exe = "/proc/self/exe";  // the hopper binary the children run
  std::string cache_dir;               // CACHE: cases go to CACHE/<hash>/
  int jobs = 1;                        // cases at once (RunLocal)
  int threads = 1;                     // --threads of each hopper sim
  std::string who = "local";           // recorded in runs.log (e.g. "rank 2", "slurm task 5")
  bool Validate(std::string* why) const;
};

std::string CaseDir(const std::string& cache_dir, const std::string& hash);
// results.json exists, is JSON and has a "status".
bool CaseComplete(const std::string& case_dir);

struct CaseRun {
  int index = -1;          // SweepCase::index
  bool ran = false;        // a child was started (false: found complete after taking the lock)
  int exit_status = -1;    // exit status of hopper sim, -1 when killed by a signal
  int term_signal = 0;     // the signal that ended it, 0 if it exited
  bool interrupted = false;  // ended because the sweep was interrupted
  std::string reason;      // "finished", "bad input: ...", "numerical failure: ...", "killed by signal 11 (Segmentation fault)"
  double wall_s = 0;
  double cpu_s = 0;        // user + system CPU time of the child (wait4), s; in exit.json as cpu_s
};

// Runs one case and waits for it (MPI workers, --case-index). Never throws for a failing case.
CaseRun RunCase(const SweepCase& c, const RunnerOptions& options);

struct PoolStatus {
  int done = 0, running = 0, failed = 0, total = 0;
  double elapsed_s = 0;
};
// Runs the cases `indices` of `plan`, options.jobs at a time; `status` (may be null) is called
// whenever a case starts or ends and about twice a second.
std::vector<CaseRun> RunLocal(const SweepPlan& plan, const std::vector<int>& indices, const RunnerOptions& options,
                              const std::function<void(const PoolStatus&)>& status);

// SIGINT and SIGTERM set a flag (no SA_RESTART) that the runners poll.
void InstallInterruptHandlers();
int InterruptSignal();  // 0, SIGINT or SIGTERM

}  // namespace hopper::sweep
