// Sweep cases across MPI ranks (sweep/mpi.hpp): rank 0 is the dispatcher, ranks 1..K-1 workers.
// Messages: tag kWork rank 0 -> worker, one int (case index, -1 = no more work); tag kDone
// worker -> rank 0, four ints (case index, 1 if a child ran, exit status, signal). Receives poll
// (MPI_Irecv + MPI_Test + 50 ms sleep) so waiting ranks take no CPU from the simulations and a
// signal is seen at once.
#include "sweep/mpi.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cstdlib>
#include <deque>
#include <thread>

#include "core/error.hpp"
#include "core/log.hpp"

#ifdef HOPPER_HAVE_MPI
#define OMPI_SKIP_MPICXX 1  // the C interface only (no C++ bindings to link)
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>
#endif

namespace hopper::sweep {

bool StartedByMpirun() { return std::getenv("OMPI_COMM_WORLD_SIZE") != nullptr || std::getenv("PMIX_RANK") != nullptr; }

#ifdef HOPPER_HAVE_MPI

namespace {
constexpr int kWork = 1, kDone = 2;

// Receives `n` ints from `source` (MPI_ANY_SOURCE allowed), polling; false when interrupted.
bool RecvPolling(int* data, int n, int source, int tag, int* from) {
  MPI_Request req;
  MPI_Irecv(data, n, MPI_INT, source, tag, MPI_COMM_WORLD, &req);
  for (;;) {
    int flag = 0;
    MPI_Status st;
    MPI_Test(&req, &flag, &st);
    if (flag) {
      if (from) *from = st.MPI_SOURCE;
      return true;
    }
    if (InterruptSignal()) {
      MPI_Cancel(&req);
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}
}  // namespace

bool MpiBuiltIn() { return true; }

MpiSession::MpiSession() {
  MPI_Init(nullptr, nullptr);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
}

MpiSession::~MpiSession() {
  if (!InterruptSignal()) MPI_Finalize();  // interrupted: the other ranks may be gone; exit without it
}

std::vector<CaseRun> MpiSession::Run(const SweepPlan& plan, const std::vector<int>& indices, RunnerOptions options,
                                     const std::function<void(const PoolStatus&)>& status) {
  if (size_ == 1) return RunLocal(plan, indices, options, status);
  std::vector<CaseRun> out;
  if (rank_ != 0) {
    options.who = fmt::format("mpi rank {}", rank_);
    for (;;) {
      int index = -1;
      if (!RecvPolling(&index, 1, 0, kWork, nullptr) || index < 0) return out;
      const CaseRun r = RunCase(plan.cases.at(index), options);
      out.push_back(r);
      if (r.interrupted || InterruptSignal()) return out;
      int msg[4] = {index, r.ran ? 1 : 0, r.exit_status, r.term_signal};
      MPI_Send(msg, 4, MPI_INT, 0, kDone, MPI_COMM_WORLD);
    }
  }
  std::deque<int> queue(indices.begin(), indices.end());
  PoolStatus st;
  st.total = static_cast<int>(indices.size());
  const auto t0 = std::chrono::steady_clock::now();
  auto report = [&] {
    st.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (status) status(st);
  };
  int busy = 0;
  for (int w = 1; w < size_; ++w) {
    int index = -1;
    if (!queue.empty()) index = queue.front(), queue.pop_front(), ++busy;
    MPI_Send(&index, 1, MPI_INT, w, kWork, MPI_COMM_WORLD);
  }
  st.running = busy;
  report();
  while (busy > 0) {
    int msg[4] = {0, 0, 0, 0}, from = -1;
    if (!RecvPolling(msg, 4, MPI_ANY_SOURCE, kDone, &from)) return out;
    --busy;
    CaseRun r;
    r.index = msg[0], r.ran = msg[1] != 0, r.exit_status = msg[2], r.term_signal = msg[3];
    if (r.exit_status == 0 && r.term_signal == 0) ++st.done;
    else ++st.failed;
    LogDebug("sweep: case {} done on rank {} (exit {}, signal {})", r.index, from, r.exit_status, r.term_signal);
    out.push_back(r);
    int next = -1;
    if (!queue.empty()) next = queue.front(), queue.pop_front(), ++busy;
    MPI_Send(&next, 1, MPI_INT, from, kWork, MPI_COMM_WORLD);
    st.running = busy;
    report();
  }
  return out;
}

#else

bool MpiBuiltIn() { return false; }
MpiSession::MpiSession() {
  throw InputError("this hopper was built without MPI (find_package(MPI) found none): install libopenmpi-dev and rebuild, or run "
                   "hopper sweep without mpirun");
}
MpiSession::~MpiSession() = default;
std::vector<CaseRun> MpiSession::Run(const SweepPlan&, const std::vector<int>&, RunnerOptions, const std::function<void(const PoolStatus&)>&) {
  return {};
}

#endif

}  // namespace hopper::sweep
