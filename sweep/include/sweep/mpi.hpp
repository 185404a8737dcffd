// A sweep across machines with Open MPI: `mpirun -np K hopper sweep FILE --out DIR`. Rank 0
// hands out case indices one at a time (MPI_Send), each worker rank runs its case as a child
// process into the shared cache (sweep/runner.hpp RunCase) and reports back (MPI_Send of
// index, exit status, signal); rank 0 then writes the tables from the cache. With one rank the
// cases run locally (RunLocal). MPI is initialised only when the process was started by mpirun
// (OMPI_COMM_WORLD_SIZE or PMIX_RANK in the environment), so plain use never touches MPI; a
// build without MPI (find_package(MPI) failed) reports StartedByMpirun() but cannot serve it.
//
//   if (hopper::sweep::StartedByMpirun()) {
//     hopper::sweep::MpiSession mpi;                       // MPI_Init ... MPI_Finalize
//     auto runs = mpi.Run(plan, indices, options, nullptr); // rank 0: all outcomes; workers: theirs
//     if (mpi.rank() == 0) WriteTables(...);
//   }
#pragma once

#include <functional>
#include <vector>

#include "sweep/runner.hpp"

namespace hopper::sweep {

bool MpiBuiltIn();        // this binary was linked with MPI
bool StartedByMpirun();   // the environment of an mpirun rank

class MpiSession {
 public:
  MpiSession();   // MPI_Init (InputError when the binary has no MPI)
  ~MpiSession();  // MPI_Finalize
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;
  int rank() const { return rank_; }
  int size() const { return size_; }
  // Rank 0 distributes `indices` and returns every outcome; a worker returns the runs it did.
  // `status` is called on rank 0 only.
  std::vector<CaseRun> Run(const SweepPlan& plan, const std::vector<int>& indices, RunnerOptions options,
                           const std::function<void(const PoolStatus&)>& status);

 private:
  int rank_ = 0, size_ = 1;
};

}  // namespace hopper::sweep
