// hopper sweep end to end on a 4-case sweep of the quick scene (W_B/d = 1, 3.5, 7.5, 15, one
// seed, 0.5 s of flow), run once locally as the reference, then:
//   - again: 0 cases run (counted from the cases' runs.log, one line per start), same table;
//   - one width changed, sharing the cache: only that case runs;
//   - SIGTERM midway: exit 143, the running child was stopped by the forwarded signal, complete
//     cases stay; the same command again runs only the rest and gives the reference table;
//   - mpirun -np 3: every case ran exactly once, by a worker rank; the reference table;
//   - --emit slurm, each array task run as Slurm would (SLURM_ARRAY_TASK_ID), --collect: the
//     reference table; --collect before any task names the missing cases, exit 3;
//   - a bad sweep key: exit 2 with file:line, nothing created;
//   - hopper fit width on the reference campaign.csv: Q0, β1, β2 with errors.
// Tables are compared cell by cell without wall_s (the wall time of a run is not a result).
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <regex>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "core/csv_read.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

namespace fs = std::filesystem;

void Write(const std::string& path, const std::string& text) {
  std::ofstream f(path);
  f << text;
}

std::string SweepText(const std::string& widths) {
  return "[sweep]\nname = \"cli\"\nscene = \"" + test::SourceDir() + "/data_samples/scenes/quick.toml\"\nseeds = [1]\n"
         "duration_s = 0.5\n[vary]\n\"geometry.baffle_length_d\" = [" + widths + "]\n";
}
const char* kWidths = "1, 3.5, 7.5, 15";

// Data rows of a table as text, without the columns in `drop`.
std::vector<std::string> Rows(const std::string& csv, const std::vector<std::string>& drop = {"wall_s"}) {
  const CsvInput t = ReadCsvInput(csv);
  std::vector<std::string> rows;
  for (const auto& r : t.rows) {
    std::string line;
    for (std::size_t c = 0; c < r.size(); ++c)
      if (std::find(drop.begin(), drop.end(), t.columns[c]) == drop.end()) line += r[c] + "|";
    rows.push_back(line);
  }
  return rows;
}

// Starts recorded in the cache: case dir name -> lines of its runs.log.
std::map<std::string, int> Starts(const std::string& cache) {
  std::map<std::string, int> n;
  if (!fs::exists(cache)) return n;
  for (const auto& e : fs::directory_iterator(cache)) {
    std::ifstream in(e.path() / "runs.log");
    std::string line;
    int k = 0;
    while (std::getline(in, line)) ++k;
    n[e.path().filename().string()] = k;
  }
  return n;
}
int Total(const std::map<std::string, int>& m) {
  int t = 0;
  for (const auto& [k, v] : m) t += v;
  return t;
}
// A case with final results: results.json whose status is not "interrupted" (an interrupted
// hopper sim writes one beside its checkpoint).
bool CaseIsDone(const std::string& case_dir) {
  std::ifstream in(case_dir + "/results.json");
  if (!in) return false;
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
  return j.is_object() && j.value("status", std::string()) != "interrupted";
}

int Complete(const std::string& cache) {
  int n = 0;
  if (fs::exists(cache))
    for (const auto& e : fs::directory_iterator(cache)) n += CaseIsDone(e.path().string());
  return n;
}

class SweepCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scratch_ = std::make_unique<test::ScratchDir>("sweep_cli");
    Write(*scratch_ / "cli.toml", SweepText(kWidths));
    const test::CommandResult r = test::RunHopper("sweep " + (*scratch_ / "cli.toml") + " --out " + Ref() + " --jobs 2 --threads 1");
    ref_status_ = r.status;
    ref_log_ = r.out + r.err;
  }
  static void TearDownTestSuite() { scratch_.reset(); }
  static std::string Dir(const std::string& name) { return *scratch_ / name; }
  static std::string Ref() { return *scratch_ / "ref"; }
  void SetUp() override { ASSERT_EQ(ref_status_, 0) << ref_log_; }

  static std::unique_ptr<test::ScratchDir> scratch_;
  static int ref_status_;
  static std::string ref_log_;
};
std::unique_ptr<test::ScratchDir> SweepCli::scratch_;
int SweepCli::ref_status_ = -1;
std::string SweepCli::ref_log_;

TEST_F(SweepCli, ReferenceRunHasEveryCaseOnceAndTheLabColumns) {
  EXPECT_EQ(Total(Starts(Ref() + "/cases")), 4);
  EXPECT_EQ(Complete(Ref() + "/cases"), 4);
  const CsvInput campaign = ReadCsvInput(Ref() + "/campaign.csv");
  for (const char* c : {"geometry.baffle_length_d", "D_mm", "W_B_mm", "W_mm", "d_mm", "n_repeats", "n_used", "Q_grains_per_s",
                        "Q_se_grains_per_s", "Q_sd_grains_per_s", "Q_ci95_low_grains_per_s", "Q_ci95_high_grains_per_s", "Q_g_per_s",
                        "Q_se_g_per_s", "flags"})
    EXPECT_TRUE(campaign.HasColumn(c)) << c;
  ASSERT_EQ(campaign.rows.size(), 4u);
  // W_B = value × d (2 mm), W = D + 2 W_B; Q of each single-seed row is that run's Q from its results.json.
  const double wb[] = {2, 7, 15, 30};
  const CsvInput cases = ReadCsvInput(Ref() + "/cases.csv");
  for (int i = 0; i < 4; ++i) {
    EXPECT_DOUBLE_EQ(campaign.Number(i, campaign.Column("W_B_mm")), wb[i]);
    EXPECT_DOUBLE_EQ(campaign.Number(i, campaign.Column("W_mm")), 10 + 2 * wb[i]);
    std::ifstream in(Ref() + "/cases/" + cases.rows[i][cases.Column("case_hash")] + "/results.json");
    const nlohmann::json j = nlohmann::json::parse(in);
    EXPECT_EQ(cases.rows[i][cases.Column("status")], j["status"].get<std::string>());
    if (j["status"] == "steady")
      EXPECT_NEAR(campaign.Number(i, campaign.Column("Q_grains_per_s")), j["Q_grains_per_s"].get<double>(),
                  1e-8 * j["Q_grains_per_s"].get<double>());
  }
  const nlohmann::json sweep = nlohmann::json::parse(std::ifstream(Ref() + "/sweep.json"));
  EXPECT_EQ(sweep["cases"].size(), 4u);
  EXPECT_TRUE(sweep["provenance"].contains("git_commit"));
  EXPECT_TRUE(fs::exists(Ref() + "/campaign.h5"));
}

TEST_F(SweepCli, SecondRunTakesEverythingFromTheCache) {
  const auto before = Starts(Ref() + "/cases");
  const test::CommandResult r = test::RunHopper("sweep " + Dir("cli.toml") + " --out " + Ref());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("4 from the cache, 0 run now"), std::string::npos) << r.out;
  EXPECT_EQ(Starts(Ref() + "/cases"), before) << "a cached case was started again";
  const test::CommandResult dry = test::RunHopper("sweep " + Dir("cli.toml") + " --out " + Ref() + " --dry-run");
  EXPECT_NE(dry.out.find("to run: 0 of 4 cases"), std::string::npos) << dry.out;
}

TEST_F(SweepCli, DryRunOnAnEmptyCacheTimesTheLargestCaseHere) {
  const test::CommandResult dry = test::RunHopper("sweep " + Dir("cli.toml") + " --out " + Dir("dry") + " --dry-run");
  ASSERT_EQ(dry.status, 0) << dry.err;
  EXPECT_NE(dry.out.find("to run: 4 of 4 cases"), std::string::npos) << dry.out;
  // The largest of the four is the widest hopper, the last case.
  EXPECT_NE(dry.out.find("measured now: 300 steps of case 3"), std::string::npos) << dry.out;
  const std::size_t at = dry.out.find("estimated: ");
  ASSERT_NE(at, std::string::npos) << dry.out;
  EXPECT_GT(std::stod(dry.out.substr(at + 11)), 0.0) << dry.out;
  EXPECT_FALSE(fs::exists(Dir("dry") + "/cases")) << "a dry run runs no case";
}

TEST_F(SweepCli, ChangedKeyRunsOnlyTheChangedCase) {
  Write(Dir("changed.toml"), SweepText("1, 3.5, 7.5, 12"));
  const auto before = Starts(Ref() + "/cases");
  // The dry run learns the time per grain-step from the three finished cases it shares.
  const test::CommandResult dry =
      test::RunHopper("sweep " + Dir("changed.toml") + " --out " + Dir("changed") + " --cache " + Ref() + "/cases --dry-run");
  ASSERT_EQ(dry.status, 0) << dry.err;
  EXPECT_NE(dry.out.find("to run: 1 of 4 cases"), std::string::npos) << dry.out;
  EXPECT_NE(dry.out.find("median of the 3 finished case(s) in the cache"), std::string::npos) << dry.out;
  EXPECT_EQ(Starts(Ref() + "/cases"), before) << "the dry run started a case";
  const test::CommandResult r =
      test::RunHopper("sweep " + Dir("changed.toml") + " --out " + Dir("changed") + " --cache " + Ref() + "/cases");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("3 from the cache, 1 run now"), std::string::npos) << r.out;
  const auto after = Starts(Ref() + "/cases");
  EXPECT_EQ(Total(after), Total(before) + 1);
  for (const auto& [hash, n] : before) EXPECT_EQ(after.at(hash), n) << hash;
  // The three shared rows are the reference's rows.
  const auto ref = Rows(Ref() + "/cases.csv"), changed = Rows(Dir("changed") + "/cases.csv");
  for (int i = 0; i < 3; ++i) EXPECT_EQ(changed[i], ref[i]);
  EXPECT_NE(changed[3], ref[3]);
}

TEST_F(SweepCli, SigtermMidwayThenRestartGivesTheSameTable) {
  const std::string out = Dir("term"), cache = out + "/cases";
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const int fd = ::open((Dir("term.log")).c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1), ::dup2(fd, 2);
    ::execl(test::HopperExe().c_str(), "hopper", "sweep", Dir("cli.toml").c_str(), "--out", out.c_str(), "--jobs", "1", "--threads",
            "1", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // Wait until the first case is complete and the second has started, then stop the sweep.
  const auto t0 = std::chrono::steady_clock::now();
  while ((Complete(cache) < 1 || Total(Starts(cache)) < 2) && std::chrono::steady_clock::now() - t0 < std::chrono::minutes(10))
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  // ... and that running case is in its flow phase (its trajectory is being written under a
  // temporary name): its hopper sim has its signal handlers and will checkpoint when stopped.
  const auto in_flow = [&] {
    for (const auto& e : fs::directory_iterator(cache)) {
      if (CaseIsDone(e.path().string())) continue;
      for (const auto& f : fs::directory_iterator(e.path()))
        if (f.path().filename().string().find(".tmp-") != std::string::npos) return true;
    }
    return false;
  };
  while (!in_flow() && std::chrono::steady_clock::now() - t0 < std::chrono::minutes(10))
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ::kill(pid, SIGTERM);
  int st = 0;
  ::waitpid(pid, &st, 0);
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 143);
  const int done = Complete(cache);
  const auto starts = Starts(cache);
  std::vector<std::string> complete_at_stop;
  for (const auto& [hash, n] : starts)
    if (CaseIsDone(cache + "/" + hash)) complete_at_stop.push_back(hash);
  EXPECT_GE(done, 1);
  EXPECT_LT(done, 4) << "the sweep was not stopped midway";
  // The case that was running got the forwarded signal (its exit.json says so) and has no results.
  int interrupted = 0;
  for (const auto& e : fs::directory_iterator(cache)) {
    if (CaseIsDone(e.path().string()) || !fs::exists(e.path() / "exit.json")) continue;
    const nlohmann::json j = nlohmann::json::parse(std::ifstream(e.path() / "exit.json"));
    EXPECT_TRUE(j.value("interrupted", false)) << j;
    EXPECT_TRUE(j["signal"] == 15 || j["exit_status"] == 143) << j;
    ++interrupted;
  }
  EXPECT_EQ(interrupted, 1) << "exactly one case was running (--jobs 1) and it was stopped";
  EXPECT_EQ(Total(starts), done + 1);
  EXPECT_FALSE(fs::exists(out + "/campaign.csv") && Rows(out + "/campaign.csv") == Rows(Ref() + "/campaign.csv"));

  const test::CommandResult r = test::RunHopper("sweep " + Dir("cli.toml") + " --out " + out + " --jobs 1 --threads 1");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto after = Starts(cache);
  EXPECT_EQ(Total(after), Total(starts) + (4 - done)) << "only the unfinished cases run again";
  // The case stopped midway continued from its checkpoint (hopper sim --resume), not from scratch.
  int resumed = 0;
  for (const auto& e : fs::directory_iterator(cache)) {
    std::ifstream runs(e.path() / "runs.log");
    for (std::string line; std::getline(runs, line);) resumed += line.find("(resumed from checkpoint.h5)") != std::string::npos;
  }
  EXPECT_EQ(resumed, 1) << "the interrupted case was not resumed from its checkpoint";
  for (const std::string& hash : complete_at_stop) EXPECT_EQ(after.at(hash), 1) << "a complete case ran again: " << hash;
  EXPECT_EQ(Rows(out + "/campaign.csv"), Rows(Ref() + "/campaign.csv"));
  EXPECT_EQ(Rows(out + "/cases.csv"), Rows(Ref() + "/cases.csv"));
}

TEST_F(SweepCli, MpirunThreeRanksRunsEachCaseOnceAndGivesTheLocalTable) {
  if (std::system("command -v mpirun >/dev/null 2>&1") != 0) GTEST_SKIP() << "mpirun not found (Debian package openmpi-bin)";
  const std::string out = Dir("mpi");
  const test::CommandResult r = test::RunCommand(
      "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 mpirun -np 3 --oversubscribe "
      "--allow-run-as-root " + test::HopperExe() + " sweep " + Dir("cli.toml") + " --out " + out + " --threads 1");
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  const auto starts = Starts(out + "/cases");
  ASSERT_EQ(starts.size(), 4u);
  for (const auto& [hash, n] : starts) {
    EXPECT_EQ(n, 1) << hash;
    std::ifstream in(out + "/cases/" + hash + "/runs.log");
    std::string line;
    std::getline(in, line);
    EXPECT_TRUE(std::regex_search(line, std::regex("by mpi rank [12]$"))) << line;
  }
  EXPECT_EQ(Rows(out + "/campaign.csv"), Rows(Ref() + "/campaign.csv"));
  EXPECT_EQ(Rows(out + "/cases.csv"), Rows(Ref() + "/cases.csv"));
}

TEST_F(SweepCli, SlurmArrayTasksThenCollectGiveTheLocalTable) {
  const std::string out = Dir("slurm");
  ASSERT_EQ(test::RunHopper("sweep " + Dir("cli.toml") + " --out " + out + " --emit slurm").status, 0);
  std::ifstream in(out + "/sweep.slurm");
  const std::string script((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(script.find("#SBATCH --array=0,1,2,3\n"), std::string::npos) << script;
  EXPECT_NE(script.find("--case-index \"$SLURM_ARRAY_TASK_ID\""), std::string::npos) << script;
  EXPECT_TRUE(fs::exists(out + "/cases.txt"));

  const test::CommandResult early = test::RunHopper("sweep " + Dir("cli.toml") + " --out " + out + " --collect");
  EXPECT_EQ(early.status, 3);
  EXPECT_NE(early.out.find("4 missing"), std::string::npos) << early.out;
  EXPECT_NE(early.err.find("case 0"), std::string::npos) << early.err;

  for (int i = 0; i < 4; ++i) {
    const test::CommandResult task = test::RunCommand("SLURM_ARRAY_TASK_ID=" + std::to_string(i) + " SLURM_CPUS_PER_TASK=1 bash " + out + "/sweep.slurm");
    ASSERT_EQ(task.status, 0) << task.out << task.err;
  }
  const test::CommandResult collect = test::RunHopper("sweep " + Dir("cli.toml") + " --out " + out + " --collect");
  ASSERT_EQ(collect.status, 0) << collect.err;
  EXPECT_EQ(Total(Starts(out + "/cases")), 4);
  EXPECT_EQ(Rows(out + "/campaign.csv"), Rows(Ref() + "/campaign.csv"));
  EXPECT_EQ(Rows(out + "/cases.csv"), Rows(Ref() + "/cases.csv"));
}

TEST_F(SweepCli, BadKeyExitsTwoWithFileAndLineBeforeAnyCase) {
  Write(Dir("bad.toml"), SweepText(kWidths) + "\"geometry.outlet_mm\" = [10, -1]\n");
  const test::CommandResult r = test::RunHopper("sweep " + Dir("bad.toml") + " --out " + Dir("bad"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("bad.toml:8: vary.\"geometry.outlet_mm\" = -1: geometry.outlet_mm = -1 violates outlet_mm > 0"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(Dir("bad"))) << "something was written for a bad sweep";
}

TEST_F(SweepCli, FitWidthOnTheSweepTable) {
  // The sweep's campaign.csv is read as a lab campaign: every row, y and sigma from the Q columns,
  // d from d_mm; the three parameters come back with their errors.
  const test::CommandResult r =
      test::RunHopper("fit width --data " + Ref() + "/campaign.csv --out " + Dir("fit.json") + " --force");
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("(4 points; x = W_B_mm, y = Q_grains_per_s [grains/s], sigma = Q_se_grains_per_s, d from column d_mm"),
            std::string::npos)
      << r.out;
  const nlohmann::json fit = nlohmann::json::parse(std::ifstream(Dir("fit.json")));
  std::vector<std::string> names;
  for (const auto& p : fit["parameters"]) {
    names.push_back(p["name"].get<std::string>());
    EXPECT_TRUE(p["value"].is_number()) << p;
    EXPECT_TRUE(p.contains("sigma")) << p;
  }
  EXPECT_EQ(names, (std::vector<std::string>{"Q0", "beta1", "beta2"}));
}

}  // namespace
}  // namespace hopper
