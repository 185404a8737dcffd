// The hopper command as a user runs it: version, help, usage errors and exit statuses.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include "core/provenance.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

TEST(Cli, VersionPrintsVersionAndCommit) {
  const test::CommandResult r = test::RunHopper("--version");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find(HopperVersion()), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("commit"), std::string::npos) << r.out;
}

TEST(Cli, HelpListsSubcommands) {
  const test::CommandResult r = test::RunHopper("--help");
  EXPECT_EQ(r.status, 0);
  for (const char* sub : {"sim", "rate", "fit", "track", "synth", "bench"})
    EXPECT_NE(r.out.find(sub), std::string::npos) << sub << "\n" << r.out;
}

TEST(Cli, NoSubcommandIsUsageError) {
  const test::CommandResult r = test::RunHopper("");
  EXPECT_EQ(r.status, 2);
  EXPECT_FALSE(r.err.empty());
}

TEST(Cli, UnknownOptionIsUsageError) {
  const test::CommandResult r = test::RunHopper("rate --no-such-flag");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("no-such-flag"), std::string::npos) << r.err;
}

// The provenance lines among the '#' lines a CSV file opens with: from "# hopperflow" on.
std::vector<std::string> Preamble(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line) && line.rfind("# ", 0) == 0;)
    if (!lines.empty() || line.rfind("# hopperflow ", 0) == 0) lines.push_back(line);
  return lines;
}

// Every command writes the same provenance preamble (apps/command_provenance.hpp): version and
// commit, created_utc, the command line as run, the configuration (when there is one) and the
// seed — here a generator with a seed and no input file, and hopper rate on the manifest it wrote.
TEST(Cli, OutputsOpenWithOneProvenancePreamble) {
  test::ScratchDir dir("cli_provenance");
  const std::string synth = "synth loadcell --out " + (dir / "log.csv") + " --q-g-s 30 --seed 17";
  const test::CommandResult s = test::RunHopper(synth);
  ASSERT_EQ(s.status, 0) << s.err;
  const std::vector<std::string> log = Preamble(dir / "log.csv");
  ASSERT_GE(log.size(), 4u);
  // The commit is the hopper binary's (this test may have been built at another commit).
  EXPECT_EQ(log[0].rfind(std::string("# hopperflow ") + HopperVersion() + " (commit ", 0), 0u) << log[0];
  EXPECT_EQ(log[1].rfind("# created_utc: 20", 0), 0u) << log[1];
  EXPECT_EQ(log[2], "# command: " + test::HopperExe() + " " + synth);
  EXPECT_EQ(log[3], "# seed: 17") << "no input file, so no config line";

  const std::string campaign = dir / "campaign";
  ASSERT_EQ(test::RunHopper("synth loadcell --campaign " + campaign +
                            " --outlet-mm 18 --wb-over-d 0.5,2 --repeats 2 --q0-grains-s 477 --beta1 0.29 --beta2 1.3 --seed 5")
                .status,
            0);
  const std::string rate = "rate --manifest " + campaign + "/manifest.toml --out " + (dir / "rated");
  const test::CommandResult r = test::RunHopper(rate);
  ASSERT_EQ(r.status, 0) << r.err;
  const std::vector<std::string> table = Preamble(dir / "rated/campaign.csv");
  ASSERT_GE(table.size(), 5u);
  EXPECT_EQ(table[0], log[0]);
  EXPECT_EQ(table[2], "# command: " + test::HopperExe() + " " + rate);
  EXPECT_EQ(table[3], "# config: " + campaign + "/manifest.toml");
  EXPECT_EQ(table[4], "# seed: 0") << "hopper rate has no seed";
}

}  // namespace
}  // namespace hopper
