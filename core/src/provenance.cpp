#include "core/provenance.hpp"

#include <fmt/format.h>
#include <hdf5.h>

#include <chrono>
#include <ctime>

#include "hopper_git_info.h"

namespace hopper {
namespace {
std::string g_command_line;
}

const char* HopperVersion() { return HOPPER_VERSION; }
const char* HopperGitCommit() { return HOPPER_GIT_COMMIT; }

Provenance MakeProvenance() {
  Provenance p;
  p.version = HOPPER_VERSION;
  p.git_commit = HOPPER_GIT_COMMIT;
  p.command = g_command_line;
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  p.created_utc = buf;
  // Versions known at build time, passed by core/CMakeLists.txt.
  p.libraries = {
      {"hdf5", fmt::format("{}.{}.{}", H5_VERS_MAJOR, H5_VERS_MINOR, H5_VERS_RELEASE)},
      {"eigen", HOPPER_EIGEN_VERSION},
      {"opencv", HOPPER_OPENCV_VERSION},
      {"ceres", HOPPER_CERES_VERSION},
      {"gsl", HOPPER_GSL_VERSION},
      {"fmt", fmt::format("{}", FMT_VERSION)},
      {"compiler", fmt::format("gcc {}.{}.{}", __GNUC__, __GNUC_MINOR__, __GNUC_PATCHLEVEL__)},
  };
  return p;
}

std::string VersionText() {
  const Provenance p = MakeProvenance();
  std::string text = fmt::format("hopperflow {} (commit {})\n", p.version, p.git_commit);
  for (const auto& [name, version] : p.libraries) text += fmt::format("  {} {}\n", name, version);
  return text;
}

nlohmann::json ToJson(const Provenance& p) {
  return nlohmann::json{{"tool", p.tool},           {"version", p.version},         {"git_commit", p.git_commit},
                        {"command", p.command},     {"config_path", p.config_path}, {"config", p.config_text},
                        {"seed", p.seed},           {"created_utc", p.created_utc}, {"libraries", p.libraries}};
}

std::vector<std::string> ToCsvComments(const Provenance& p) {
  std::vector<std::string> lines = {
      fmt::format("{} {} (commit {})", p.tool, p.version, p.git_commit),
      fmt::format("created_utc: {}", p.created_utc),
      fmt::format("command: {}", p.command),
  };
  if (!p.config_path.empty()) lines.push_back(fmt::format("config: {}", p.config_path));
  lines.push_back(fmt::format("seed: {}", p.seed));
  return lines;
}

void SetCommandLine(int argc, char** argv) {
  g_command_line.clear();
  for (int i = 0; i < argc; ++i) {
    if (i) g_command_line += ' ';
    g_command_line += argv[i];
  }
}
const std::string& CommandLine() { return g_command_line; }

}  // namespace hopper
