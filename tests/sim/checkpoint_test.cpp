// Long `hopper sim` runs survive interruption (docs/scene.md "Checkpoints, interruption and
// resume"), tested on the built binary with the quick scene plus a [fields] table:
//   - a run stopped after k chunks (--stop-after-s) and resumed gives results bit-identical to an
//     uninterrupted run (Q, σ_Q, crossings, time series, fields, final state, trajectory frames);
//   - SIGTERM once the flow phase has started: exit 143, status "interrupted", a checkpoint, no
//     temporary files, no final results; --resume then gives the uninterrupted result;
//   - a checkpoint of another scene is refused (exit 2, both SHA-256 named), and an interrupted
//     run is not overwritten without --resume or --force; --resume removes the temporary files
//     of dead processes only;
//   - the output location is checked before the filling: a file, an unwritable directory (a
//     read-only tmpfs), too little free space (a 64 kB tmpfs), each exit 2 naming the path;
//   - a scene file of more than 100 kB is kept whole in the provenance of every HDF5 output;
//   - a disk that fills up during the run (a tmpfs filled once the flow started) gives exit 2 and
//     a message, no crash, no temporary files;
//   - --force removes the outputs of an earlier run that the new one does not write.
// The mounts need root; without it those tests are skipped (and say so).
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "core/h5.hpp"
#include "core/hash.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

namespace fs = std::filesystem;

constexpr const char* kDuration = "0.45";  // s of flow: steady with the quick scene's 0.2 s warm-up

std::string Slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

void Write(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
}

nlohmann::json ReadJson(const std::string& path) { return nlohmann::json::parse(Slurp(path)); }

std::string QuickText() {
  const std::string text = Slurp(test::SourceDir() + "/data_samples/scenes/quick.toml");
  EXPECT_NE(text.find("name = \"quick\""), std::string::npos) << "quick.toml not found: HOPPER_SOURCE_DIR?";
  return text;
}

// The quick scene with coarse-grained fields (so that their accumulators are checkpointed too).
std::string FieldsScene() { return QuickText() + "\n[fields]\ninterval_s = 0.005\nstart_s = 0.05\nblock_snapshots = 4\n"; }

// A cheap variant for the tests that need no flow physics: short settling.
std::string CheapScene(const std::string& text) {
  std::string s = text;
  const std::string from = "settle_max_s = 0.3";
  const std::size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos);
  if (at != std::string::npos) s.replace(at, from.size(), "settle_max_s = 0.02");
  return s;
}

std::vector<std::string> TempFiles(const std::string& dir) {
  std::vector<std::string> found;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.path().filename().string().find(".tmp-") != std::string::npos) found.push_back(e.path().string());
  return found;
}

bool SameBits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

// Everything but timings must be equal, bit for bit.
void ExpectSameResults(const std::string& a, const std::string& b) {
  nlohmann::json ja = ReadJson(a + "/results.json"), jb = ReadJson(b + "/results.json");
  ASSERT_EQ(ja["status"], "steady");
  for (nlohmann::json* j : {&ja, &jb}) {
    j->erase("provenance"), j->erase("wall_s"), j->erase("particle_steps_per_s");
    (*j)["fill"].erase("wall_s");
    if (j->contains("order")) (*j)["order"].erase("wall_s");  // the ψ6 sampler's own timing
  }
  EXPECT_EQ(ja["Q_grains_per_s"], jb["Q_grains_per_s"]);
  EXPECT_EQ(ja["Q_se_grains_per_s"], jb["Q_se_grains_per_s"]);
  EXPECT_EQ(ja["net_crossings"], jb["net_crossings"]);
  EXPECT_EQ(ja["fields"], jb["fields"]);
  EXPECT_EQ(ja, jb);  // every other number too
  H5File fa = H5File::OpenRead(a + "/results.h5"), fb = H5File::OpenRead(b + "/results.h5");
  for (const char* name : {"/final/position_m", "/final/velocity_m_s", "/crossings/time_s", "/series/time_s",
                           "/series/cumulative_crossings", "/series/kinetic_energy_J", "/fields/packing_fraction",
                           "/fields/contact_stress_yy_N_m"})
    EXPECT_TRUE(SameBits(H5ReadDoubles(fa.id(), name), H5ReadDoubles(fb.id(), name))) << name;
  EXPECT_EQ(H5ReadInts(fa.id(), "/crossings/sign"), H5ReadInts(fb.id(), "/crossings/sign"));
  H5File ta = H5File::OpenRead(a + "/trajectory.h5"), tb = H5File::OpenRead(b + "/trajectory.h5");
  EXPECT_EQ(H5ReadInts(ta.id(), "/particles/all/position/step"), H5ReadInts(tb.id(), "/particles/all/position/step"));
  for (const char* name : {"/particles/all/position/value", "/particles/all/velocity/value", "/particles/all/angular_velocity/value"})
    EXPECT_TRUE(SameBits(H5ReadDoubles(ta.id(), name), H5ReadDoubles(tb.id(), name))) << name;
  EXPECT_EQ(Slurp(a + "/trajectory.xdmf"), Slurp(b + "/trajectory.xdmf"));
}

// Waits until the child's stderr shows the flow phase (true), or the child has exited (false,
// its wait status in *raw).
bool WaitForFlowPhase(pid_t pid, const std::string& err, int* raw) {
  for (;;) {
    if (Slurp(err).find("flow phase") != std::string::npos) return true;
    if (waitpid(pid, raw, WNOHANG) == pid) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

// The uninterrupted run, once for the whole test program.
class Checkpoint : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::ScratchDir("checkpoint_cli");
    Write(*dir_ / "scene.toml", FieldsScene());
    const test::CommandResult r =
        test::RunHopper(fmt::format("sim {} --out {} --duration-s {} --threads 1 -q", *dir_ / "scene.toml", *dir_ / "reference", kDuration));
    ASSERT_EQ(r.status, 0) << r.err;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static std::string Scene() { return *dir_ / "scene.toml"; }
  static std::string Reference() { return *dir_ / "reference"; }
  static std::string Dir(const std::string& name) { return *dir_ / name; }
  static test::ScratchDir* dir_;
};
test::ScratchDir* Checkpoint::dir_ = nullptr;

TEST_F(Checkpoint, StoppedAndResumedRunIsBitIdentical) {
  const std::string out = Dir("stopped");
  const std::string run = fmt::format("sim {} --out {} --duration-s {} --threads 1 -q", Scene(), out, kDuration);
  const test::CommandResult stop = test::RunHopper(run + " --stop-after-s 0.15");
  ASSERT_EQ(stop.status, 143) << stop.err;
  const nlohmann::json j = ReadJson(out + "/results.json");
  EXPECT_EQ(j["status"], "interrupted");
  EXPECT_TRUE(j["Q_grains_per_s"].is_null());
  EXPECT_GE(j["simulated_s"].get<double>(), 0.15);
  EXPECT_LT(j["simulated_s"].get<double>(), 0.16);  // the first chunk boundary after 0.15 s
  EXPECT_TRUE(fs::exists(out + "/checkpoint.h5"));
  EXPECT_TRUE(fs::exists(out + "/checkpoint_trajectory.h5"));
  for (const char* final_output : {"results.h5", "series.csv", "trajectory.h5", "trajectory.xdmf"})
    EXPECT_FALSE(fs::exists(out + "/" + final_output)) << final_output << " written by an interrupted run";
  EXPECT_TRUE(TempFiles(out).empty());
  EXPECT_NE(stop.err.find("--resume"), std::string::npos) << stop.err;

  // Not overwritten without --resume; not resumed with another scene.
  const test::CommandResult again = test::RunHopper(run);
  EXPECT_EQ(again.status, 2);
  EXPECT_NE(again.err.find("an interrupted run is there"), std::string::npos) << again.err;
  std::string other = FieldsScene();
  other.replace(other.find("seed = 7"), 8, "seed = 8");
  Write(Dir("other.toml"), other);
  const test::CommandResult wrong = test::RunHopper(
      fmt::format("sim {} --out {} --duration-s {} --threads 1 -q --resume", Dir("other.toml"), out, kDuration));
  EXPECT_EQ(wrong.status, 2);
  EXPECT_NE(wrong.err.find(Sha256Hex(FieldsScene())), std::string::npos) << wrong.err;
  EXPECT_NE(wrong.err.find(Sha256Hex(other)), std::string::npos) << wrong.err;

  // A temporary file of a killed process (no such pid) goes; one of a live process stays.
  const std::string dead = out + "/.trajectory.h5.tmp-999999999", alive = out + fmt::format("/.series.csv.tmp-{}", getpid());
  Write(dead, "x");
  Write(alive, "x");
  const test::CommandResult resumed = test::RunHopper(run + " --resume");
  ASSERT_EQ(resumed.status, 0) << resumed.err;
  ExpectSameResults(Reference(), out);
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists(alive));
  fs::remove(alive);
  EXPECT_FALSE(fs::exists(out + "/checkpoint.h5")) << "the checkpoint of a finished run is removed";
  EXPECT_FALSE(fs::exists(out + "/checkpoint_trajectory.h5"));
}

TEST_F(Checkpoint, SigtermFinishesTheChunkCheckpointsAndResumes) {
  const std::string out = Dir("sigterm");
  const std::string err = Dir("sigterm.err");
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string exe = test::HopperExe(), scene = Scene();
    FILE* f = std::freopen(err.c_str(), "w", stderr);
    (void)f;
    std::freopen("/dev/null", "w", stdout);
    execl(exe.c_str(), exe.c_str(), "sim", scene.c_str(), "--out", out.c_str(), "--duration-s", kDuration, "--threads", "1",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  // Wait for the flow phase (the log line), then SIGTERM.
  int raw = 0;
  ASSERT_TRUE(WaitForFlowPhase(pid, err, &raw)) << Slurp(err);
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  ASSERT_EQ(waitpid(pid, &raw, 0), pid);
  ASSERT_TRUE(WIFEXITED(raw)) << "killed by signal " << (WIFSIGNALED(raw) ? WTERMSIG(raw) : 0);
  EXPECT_EQ(WEXITSTATUS(raw), 143) << Slurp(err);
  const nlohmann::json j = ReadJson(out + "/results.json");
  EXPECT_EQ(j["status"], "interrupted");
  EXPECT_NE(j["message"].get<std::string>().find("SIGTERM"), std::string::npos);
  EXPECT_TRUE(fs::exists(out + "/checkpoint.h5"));
  EXPECT_FALSE(fs::exists(out + "/results.h5"));
  EXPECT_TRUE(TempFiles(out).empty());
  const test::CommandResult resumed =
      test::RunHopper(fmt::format("sim {} --out {} --duration-s {} --threads 1 -q --resume", Scene(), out, kDuration));
  ASSERT_EQ(resumed.status, 0) << resumed.err;
  ExpectSameResults(Reference(), out);
}

TEST_F(Checkpoint, ResumeWithoutACheckpointStartsAfresh) {
  const std::string out = Dir("fresh");
  const test::CommandResult r = test::RunHopper(
      fmt::format("sim {} --out {} --duration-s {} --threads 1 -q --resume", Scene(), out, kDuration));
  ASSERT_EQ(r.status, 0) << r.err;
  ExpectSameResults(Reference(), out);
}

// Mounts a tmpfs (root only): "" on success, else why not.
std::string MountTmpfs(const std::string& dir, const std::string& options) {
  fs::create_directories(dir);
  const int rc = std::system(fmt::format("mount -t tmpfs -o {} tmpfs {} 2>/dev/null", options, dir).c_str());
  return rc == 0 ? "" : "mount -t tmpfs not permitted here (needs root)";
}
void Unmount(const std::string& dir) { std::system(fmt::format("umount {} 2>/dev/null", dir).c_str()); }

TEST(CheckpointOutput, LocationIsCheckedBeforeTheFilling) {
  test::ScratchDir dir("checkpoint_location");
  Write(dir / "scene.toml", QuickText());
  Write(dir / "a_file", "x");
  const auto run = [&](const std::string& out) { return test::RunHopper(fmt::format("sim {} --out {}", dir / "scene.toml", out)); };
  const test::CommandResult file = run(dir / "a_file");
  EXPECT_EQ(file.status, 2);
  EXPECT_NE(file.err.find(dir / "a_file" + ": exists and is not a directory"), std::string::npos) << file.err;
  EXPECT_EQ(file.err.find("flow phase"), std::string::npos);
  EXPECT_EQ(file.err.find("hopper scene, dt"), std::string::npos) << "work started";

  const std::string ro = dir / "read_only";
  const std::string why = MountTmpfs(ro, "ro,size=1m");
  if (why.empty()) {
    const test::CommandResult r = run(ro);
    Unmount(ro);
    EXPECT_EQ(r.status, 2);
    EXPECT_NE(r.err.find(ro + ": not writable: Read-only file system"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("hopper scene, dt"), std::string::npos) << "work started";
  }
  const std::string small = dir / "small";
  if (why.empty() && MountTmpfs(small, "size=64k").empty()) {
    const test::CommandResult r = run(small);
    const bool left = fs::exists(small + "/results.json");
    Unmount(small);
    EXPECT_EQ(r.status, 2);
    EXPECT_NE(r.err.find(small + ": 0.07 MB free, the outputs need about"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("274 grains, 21 trajectory frames"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("hopper scene, dt"), std::string::npos) << "work started";
    EXPECT_FALSE(left);
  }
  if (!why.empty()) GTEST_SKIP() << why << ": the read-only and the small file system were not tried";
}

TEST(CheckpointOutput, SceneTextOfMoreThan100kBIsKeptInTheProvenance) {
  test::ScratchDir dir("checkpoint_large_scene");
  std::string text = CheapScene(QuickText());
  for (int k = 0; text.size() < 110 * 1024; ++k) text += fmt::format("# padding line {} of a large scene file ................................\n", k);
  Write(dir / "large.toml", text);
  const std::string out = dir / "run";
  const std::string run = fmt::format("sim {} --out {} --duration-s 0.01 --threads 1 -q", dir / "large.toml", out);
  const test::CommandResult stop = test::RunHopper(run + " --stop-after-s 0");  // interrupted before the first chunk
  ASSERT_EQ(stop.status, 143) << stop.err;
  {
    H5File c = H5File::OpenRead(out + "/checkpoint.h5");
    EXPECT_EQ(ReadProvenanceConfig(c.id()), text);
  }
  const test::CommandResult r = test::RunHopper(run + " --resume");
  ASSERT_EQ(r.status, 0) << r.err;
  for (const char* name : {"results.h5", "trajectory.h5"}) {
    H5File f = H5File::OpenRead(out + "/" + name);
    EXPECT_EQ(ReadProvenanceConfig(f.id()), text) << name;
    EXPECT_EQ(H5GetStringAttribute(f.id(), "/", "config"), fmt::format("{} bytes in the dataset /provenance/config", text.size()));
  }
  EXPECT_EQ(ReadJson(out + "/results.json")["provenance"]["config"], text);
}

TEST(CheckpointOutput, FullDiskIsAClearErrorNotACrash) {
  test::ScratchDir dir("checkpoint_full_disk");
  Write(dir / "scene.toml", CheapScene(QuickText()));
  const std::string disk = dir / "disk";
  const std::string why = MountTmpfs(disk, "size=4m");
  if (!why.empty()) GTEST_SKIP() << why;
  const std::string out = disk + "/run", err = dir / "err";
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string exe = test::HopperExe(), scene = dir / "scene.toml";
    std::freopen(err.c_str(), "w", stderr);
    std::freopen("/dev/null", "w", stdout);
    execl(exe.c_str(), exe.c_str(), "sim", scene.c_str(), "--out", out.c_str(), "--duration-s", "0.2", "--threads", "1",
          "--checkpoint-interval-s", "0", static_cast<char*>(nullptr));
    _exit(127);
  }
  int raw = 0;
  const bool flowing = WaitForFlowPhase(pid, err, &raw);
  // Fill the disk while the run goes on.
  if (flowing) {
    std::ofstream filler(disk + "/filler", std::ios::binary);
    const std::string block(4096, 'x');
    while (filler.write(block.data(), block.size())) {
    }
  }
  if (flowing) waitpid(pid, &raw, 0);
  const std::vector<std::string> temps = TempFiles(out);
  Unmount(disk);
  ASSERT_TRUE(flowing) << Slurp(err);
  ASSERT_TRUE(WIFEXITED(raw)) << "killed by signal " << (WIFSIGNALED(raw) ? WTERMSIG(raw) : 0) << "\n" << Slurp(err);
  EXPECT_EQ(WEXITSTATUS(raw), 2) << Slurp(err);
  EXPECT_NE(Slurp(err).find("hopper: error: "), std::string::npos) << Slurp(err);
  EXPECT_NE(Slurp(err).find(out), std::string::npos) << "the message names the file: " << Slurp(err);
  EXPECT_TRUE(temps.empty()) << temps.front();
}

TEST(CheckpointOutput, ForceRemovesTheOutputsOfAnEarlierRun) {
  test::ScratchDir dir("checkpoint_force");
  std::string text = CheapScene(QuickText());
  text.replace(text.find("trajectory_interval_s = 0.05"), 28, "trajectory_interval_s = 0.0");
  Write(dir / "scene.toml", text);
  const std::string out = dir / "run";
  fs::create_directories(out);
  for (const char* stale : {"results.json", "trajectory.h5", "trajectory.xdmf", "checkpoint.h5", "checkpoint_trajectory.h5",
                            ".results.h5.tmp-999999"})
    Write(out + "/" + stale, "{\"status\": \"steady\"}");
  const std::string run = fmt::format("sim {} --out {} --duration-s 0.01 --threads 1 -q", dir / "scene.toml", out);
  const test::CommandResult refused = test::RunHopper(run);
  EXPECT_EQ(refused.status, 2);
  EXPECT_NE(refused.err.find("use --force"), std::string::npos) << refused.err;
  const test::CommandResult forced = test::RunHopper(run + " --force");
  ASSERT_EQ(forced.status, 0) << forced.err;
  for (const char* stale : {"trajectory.h5", "trajectory.xdmf", "checkpoint.h5", "checkpoint_trajectory.h5", ".results.h5.tmp-999999"})
    EXPECT_FALSE(fs::exists(out + "/" + stale)) << stale << " of the earlier run is still there";
  const nlohmann::json j = ReadJson(out + "/results.json");  // the new run's
  EXPECT_EQ(j["steps"].get<long long>(), std::llround(0.01 / j["dt_s"].get<double>()));
  EXPECT_TRUE(fs::exists(out + "/results.h5"));
}

}  // namespace
}  // namespace hopper
