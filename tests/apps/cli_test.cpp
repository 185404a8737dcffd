// The hopper command as a user runs it: version, help, usage errors and exit statuses.
#include <gtest/gtest.h>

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

}  // namespace
}  // namespace hopper
