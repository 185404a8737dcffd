// Helpers shared by the test suites: the seed, paths to the source tree and a scratch
// directory, a log capture, running the hopper binary, the message of an InputError, the bits
// of doubles for exact comparisons, and whether the build has AddressSanitizer.
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/log.hpp"

namespace hopper::test {

// The seed of this test run (printed by the test main; HOPPER_TEST_SEED overrides it).
std::uint64_t Seed();

inline std::string SourceDir() {
  const char* s = std::getenv("HOPPER_SOURCE_DIR");
  return s ? s : ".";
}
inline std::string BinaryDir() {
  const char* s = std::getenv("HOPPER_BINARY_DIR");
  return s ? s : ".";
}
// Path of the hopper executable in the build tree.
inline std::string HopperExe() { return BinaryDir() + "/apps/hopper"; }

// A fresh, empty scratch directory under the build tree, removed when the object dies.
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& name) {
    path_ = std::filesystem::path(BinaryDir()) / "test_scratch" / name;
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string operator/(const std::string& file) const { return (path_ / file).string(); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// Captures log messages while alive (restores the previous sink afterwards).
class LogCapture {
 public:
  LogCapture() {
    previous_ = SetLogSink([this](LogLevel level, std::string_view m) { messages.emplace_back(level, std::string(m)); });
  }
  ~LogCapture() { SetLogSink(previous_); }
  bool Contains(const std::string& text) const {
    for (const auto& [l, m] : messages)
      if (m.find(text) != std::string::npos) return true;
    return false;
  }
  std::vector<std::pair<LogLevel, std::string>> messages;

 private:
  LogSink previous_;
};

// Result of running a command: exit status and what it wrote to stdout and stderr.
struct CommandResult {
  int status = -1;
  std::string out, err;
};

// Runs `args` (a shell command line, already quoted) with stdout/stderr captured to files.
inline CommandResult RunCommand(const std::string& args) {
  static int counter = 0;
  const std::string base = BinaryDir() + "/test_scratch/cmd" + std::to_string(::getpid()) + "_" + std::to_string(counter++);
  std::filesystem::create_directories(BinaryDir() + "/test_scratch");
  const std::string command = args + " >" + base + ".out 2>" + base + ".err";
  const int raw = std::system(command.c_str());
  CommandResult r;
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  auto slurp = [](const std::string& p) {
    std::string s;
    if (FILE* f = std::fopen(p.c_str(), "rb")) {
      char buf[4096];
      std::size_t n;
      while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) s.append(buf, n);
      std::fclose(f);
    }
    return s;
  };
  r.out = slurp(base + ".out");
  r.err = slurp(base + ".err");
  std::remove((base + ".out").c_str());
  std::remove((base + ".err").c_str());
  return r;
}
// Runs the hopper binary with the given arguments.
inline CommandResult RunHopper(const std::string& args) { return RunCommand(HopperExe() + " " + args); }

// A hopper scene text that names its kind (every scene must): `text` with [scene] kind =
// "hopper" appended when it has no [scene] table (appended, so the line numbers of the
// messages stay those of `text`).
inline std::string WithHopperKind(const std::string& text) {
  return text.find("[scene]") == std::string::npos ? text + "\n[scene]\nkind = \"hopper\"\n" : text;
}

// The message of the InputError that `f` throws, or "(no error)".
inline std::string InputErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

// The bits of a double, so that a comparison is exact (and -0 differs from +0, NaN equals itself).
inline std::uint64_t DoubleBits(double v) {
  std::uint64_t b;
  std::memcpy(&b, &v, sizeof b);
  return b;
}
inline void AppendBits(std::vector<std::uint64_t>* out, const std::vector<double>& v) {
  for (double x : v) out->push_back(DoubleBits(x));
}

// True in a build with AddressSanitizer (scripts/test's check stage), where the long statistical
// tests (many repeated calibrations or logs) take ~10 times longer: they run fewer repetitions
// there, or are skipped, and the Release build runs them in full.
inline bool UnderAddressSanitizer() {
#if defined(__SANITIZE_ADDRESS__)
  return true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
  return true;
#endif
#endif
  return false;
}

}  // namespace hopper::test
