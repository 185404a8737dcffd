// Sweep cases as child processes of the same binary, into the content-keyed run cache
// (sweep/runner.hpp): spawn, capture, wait, record; a local pool of N at a time; signals.
#include "sweep/runner.hpp"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "core/log.hpp"
#include "core/output.hpp"

extern char** environ;

namespace hopper::sweep {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::atomic<int> g_signal{0};
extern "C" void OnSignal(int sig) { g_signal.store(sig); }

std::string UtcNow() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

std::string HostName() {
  char buf[256] = {0};
  if (gethostname(buf, sizeof buf - 1) != 0) return "unknown";
  return buf;
}

// Last non-empty line of a log (the child's error message).
std::string LastLine(const std::string& path) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line))
    if (line.find_first_not_of(" \t\r") != std::string::npos) last = line;
  return last;
}

void Sleep(double s) { std::this_thread::sleep_for(std::chrono::duration<double>(s)); }

// A started child: its pid, the case and the lock held while it runs.
struct Child {
  pid_t pid = -1;
  int index = -1;
  int lock_fd = -1;
  std::string dir;
  Clock::time_point start;
};

enum class StartResult { kStarted, kComplete, kBusy };

// Takes the case's lock (not waiting), then starts hopper sim unless the case is complete.
StartResult StartCase(const SweepCase& c, const RunnerOptions& o, Child* child) {
  const std::string dir = CaseDir(o.cache_dir, c.hash);
  fs::create_directories(dir);
  const std::string lock_path = dir + "/.lock";
  const int fd = ::open(lock_path.c_str(), O_CREAT | O_RDWR | O_CLOEXEC, 0644);
  if (fd < 0) throw InputError(fmt::format("{}: cannot create the case lock: {}", lock_path, std::strerror(errno)));
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd);
    return StartResult::kBusy;
  }
  if (CaseComplete(dir)) {
    ::close(fd);
    return StartResult::kComplete;
  }
  WriteTextAtomic(dir + "/scene.toml", c.scene_text, true);
  // A case interrupted earlier (SIGINT/SIGTERM to the sweep or to its hopper sim) left its
  // checkpoint: continue it (hopper sim --resume, bit-identical to an uninterrupted run);
  // otherwise start afresh, removing whatever a killed run left (--force).
  const bool resume = std::filesystem::exists(dir + "/checkpoint.h5");
  {
    std::ofstream runs(dir + "/runs.log", std::ios::app);
    runs << fmt::format("started {} case {} seed {} host {} pid {} by {}{}\n", UtcNow(), c.index, c.seed, HostName(), ::getpid(), o.who,
                        resume ? " (resumed from checkpoint.h5)" : "");
  }
  const std::string log = dir + "/sim.log";
  std::vector<std::string> args = {o.exe, "sim", dir + "/scene.toml", "--out", dir, "--threads", std::to_string(o.threads),
                                   "--quiet", resume ? "--resume" : "--force"};
  if (c.allow_unsafe_dt) args.push_back("--allow-unsafe-dt");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  // Own process group: a Ctrl-C on the terminal reaches the sweep only, which forwards it once.
  posix_spawnattr_setpgroup(&attr, 0);
  sigset_t none;
  sigemptyset(&none);
  posix_spawnattr_setsigmask(&attr, &none);
  sigset_t defaults;
  sigemptyset(&defaults);
  sigaddset(&defaults, SIGINT);
  sigaddset(&defaults, SIGTERM);
  posix_spawnattr_setsigdefault(&attr, &defaults);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETPGROUP | POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, o.exe.c_str(), &actions, &attr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  if (rc != 0) {
    ::close(fd);
    throw InputError(fmt::format("{}: cannot start hopper sim: {}", o.exe, std::strerror(rc)));
  }
  LogDebug("sweep: case {} started (pid {}): {}", c.index, pid, dir);
  *child = {pid, c.index, fd, dir, Clock::now()};
  return StartResult::kStarted;
}

double CpuSeconds(const struct rusage& u) {
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// Records how the child ended (exit.json: status, wall and CPU time) and releases the lock.
CaseRun FinishCase(const Child& child, int wait_status, const struct rusage& usage, bool interrupted) {
  CaseRun r;
  r.index = child.index;
  r.ran = true;
  r.interrupted = interrupted;
  r.wall_s = std::chrono::duration<double>(Clock::now() - child.start).count();
  r.cpu_s = CpuSeconds(usage);
  const std::string last = LastLine(child.dir + "/sim.log");
  if (WIFEXITED(wait_status)) {
    r.exit_status = WEXITSTATUS(wait_status);
    if (r.exit_status == 0) r.reason = "finished";
    else if (r.exit_status == 2) r.reason = "bad input: " + last;
    else if (r.exit_status == 3) r.reason = "numerical failure: " + last;
    else if (r.exit_status == 130 || r.exit_status == 143) r.reason = "interrupted: " + last;
    else r.reason = fmt::format("exit status {}: {}", r.exit_status, last);
  } else if (WIFSIGNALED(wait_status)) {
    r.term_signal = WTERMSIG(wait_status);
    r.reason = fmt::format("killed by signal {} ({})", r.term_signal, strsignal(r.term_signal));
  }
  if (interrupted) r.reason = fmt::format("interrupted by the sweep ({}); {}", strsignal(InterruptSignal()), r.reason);
  nlohmann::json j = {{"case_index", r.index},
                      {"exit_status", r.exit_status >= 0 ? nlohmann::json(r.exit_status) : nlohmann::json(nullptr)},
                      {"signal", r.term_signal ? nlohmann::json(r.term_signal) : nlohmann::json(nullptr)},
                      {"interrupted", interrupted},
                      {"reason", r.reason},
                      {"wall_s", r.wall_s},
                      {"cpu_s", r.cpu_s},
                      {"host", HostName()},
                      {"ended_utc", UtcNow()}};
  WriteJsonAtomic(child.dir + "/exit.json", j, true);
  ::close(child.lock_fd);
  LogDebug("sweep: case {} ended: {}", r.index, r.reason);
  return r;
}

// Sends the interrupt to every child and waits for them.
void StopChildren(std::vector<Child>* running, std::vector<CaseRun>* out) {
  for (const Child& c : *running) ::kill(c.pid, InterruptSignal());
  for (const Child& c : *running) {
    int st = 0;
    struct rusage usage {};
    while (::wait4(c.pid, &st, 0, &usage) < 0 && errno == EINTR) {
    }
    out->push_back(FinishCase(c, st, usage, true));
  }
  running->clear();
}

}  // namespace

bool RunnerOptions::Validate(std::string* why) const {
  if (cache_dir.empty()) return *why = "the cache directory is empty", false;
  if (jobs < 1 || jobs > 1024) return *why = fmt::format("jobs = {} violates 1 <= jobs <= 1024", jobs), false;
  if (threads < 0 || threads > 1024) return *why = fmt::format("threads = {} violates 0 <= threads <= 1024", threads), false;
  return true;
}

std::string CaseDir(const std::string& cache_dir, const std::string& hash) { return (fs::path(cache_dir) / hash).string(); }

bool CaseComplete(const std::string& case_dir) {
  std::ifstream in(case_dir + "/results.json");
  if (!in) return false;
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
  // An interrupted hopper sim writes results.json with status "interrupted" beside its
  // checkpoint: that case is not done, it is continued with --resume.
  return !j.is_discarded() && j.is_object() && j.contains("status") && j["status"].is_string() &&
         j["status"].get<std::string>() != "interrupted";
}

void InstallInterruptHandlers() {
  struct sigaction sa {};
  sa.sa_handler = OnSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

int InterruptSignal() { return g_signal.load(); }

CaseRun RunCase(const SweepCase& c, const RunnerOptions& o) {
  Child child;
  for (;;) {
    if (InterruptSignal()) return CaseRun{c.index, false, -1, 0, true, "interrupted before it started", 0};
    const StartResult s = StartCase(c, o, &child);
    if (s == StartResult::kComplete) return CaseRun{c.index, false, 0, 0, false, "complete in the cache", 0};
    if (s == StartResult::kStarted) break;
    Sleep(0.2);  // another process holds the case: wait for it
  }
  for (;;) {
    int st = 0;
    struct rusage usage {};
    const pid_t p = ::wait4(child.pid, &st, WNOHANG, &usage);
    if (p == child.pid) return FinishCase(child, st, usage, false);
    if (InterruptSignal()) {
      std::vector<Child> running = {child};
      std::vector<CaseRun> out;
      StopChildren(&running, &out);
      return out.front();
    }
    Sleep(0.05);
  }
}

std::vector<CaseRun> RunLocal(const SweepPlan& plan, const std::vector<int>& indices, const RunnerOptions& o,
                              const std::function<void(const PoolStatus&)>& status) {
  std::deque<int> queue(indices.begin(), indices.end());
  std::vector<Child> running;
  std::vector<CaseRun> out;
  PoolStatus st;
  st.total = static_cast<int>(indices.size());
  const Clock::time_point t0 = Clock::now();
  Clock::time_point last_report = t0;
  auto report = [&] {
    st.running = static_cast<int>(running.size());
    st.elapsed_s = std::chrono::duration<double>(Clock::now() - t0).count();
    if (status) status(st);
    last_report = Clock::now();
  };
  report();
  while (!queue.empty() || !running.empty()) {
    if (InterruptSignal()) {
      StopChildren(&running, &out);
      report();
      return out;
    }
    // Start cases while there are free slots; a case locked by another process goes to the back.
    std::size_t busy_in_a_row = 0;
    while (!queue.empty() && static_cast<int>(running.size()) < o.jobs && busy_in_a_row < queue.size()) {
      const int index = queue.front();
      queue.pop_front();
      Child child;
      const StartResult s = StartCase(plan.cases[index], o, &child);
      if (s == StartResult::kStarted) {
        running.push_back(child);
        busy_in_a_row = 0;
        report();
      } else if (s == StartResult::kComplete) {
        out.push_back(CaseRun{index, false, 0, 0, false, "complete in the cache", 0});
        ++st.done;
        busy_in_a_row = 0;
      } else {
        queue.push_back(index);
        ++busy_in_a_row;
      }
    }
    bool ended = false;
    for (std::size_t i = 0; i < running.size();) {
      int ws = 0;
      struct rusage usage {};
      if (::wait4(running[i].pid, &ws, WNOHANG, &usage) == running[i].pid) {
        CaseRun r = FinishCase(running[i], ws, usage, false);
        if (r.exit_status == 0 && CaseComplete(running[i].dir)) ++st.done;
        else ++st.failed;
        out.push_back(std::move(r));
        running.erase(running.begin() + static_cast<std::ptrdiff_t>(i));
        ended = true;
      } else {
        ++i;
      }
    }
    if (ended || std::chrono::duration<double>(Clock::now() - last_report).count() > 0.5) report();
    if (!ended) Sleep(0.05);
  }
  return out;
}

}  // namespace hopper::sweep
