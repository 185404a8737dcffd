// Provenance recorded in every output (HDF5 root attributes, a "provenance" object in JSON,
// comment lines in CSV): toolkit version, git commit, the command line, the full input
// configuration text, the seed and the versions of the libraries linked in.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <map>
#include <string>

namespace hopper {

struct Provenance {
  std::string tool = "hopperflow";
  std::string version;      // project version, e.g. "0.1.0"
  std::string git_commit;   // short hash, "-dirty" when the tree had changes at build time
  std::string command;      // the command line as run
  std::string config_text;  // full text of the input configuration (TOML), or "" if none
  std::string config_path;
  std::uint64_t seed = 0;
  std::string created_utc;  // ISO 8601
  std::map<std::string, std::string> libraries;  // name -> version
};

// Fills version, commit, time and library versions; the caller adds command, config and seed.
Provenance MakeProvenance();
const char* HopperVersion();
const char* HopperGitCommit();
// "hopperflow 0.1.0 (commit abc123)" and the library versions, for `hopper --version`.
std::string VersionText();

nlohmann::json ToJson(const Provenance& p);
// "# key: value" lines for CSV headers (the config text is not repeated there, only its path).
std::vector<std::string> ToCsvComments(const Provenance& p);

// The command line as one string, recorded by apps in Provenance::command.
void SetCommandLine(int argc, char** argv);
const std::string& CommandLine();

}  // namespace hopper
